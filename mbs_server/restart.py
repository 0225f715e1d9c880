"""Coupled checkpoints, the server's half: what the server must keep to continue a run from
a worker's checkpoint as if it had not stopped, one HDF5 file per checkpoint, and the checks
that refuse a file that does not belong to the run.

A checkpoint of step n holds the integrator's state at t_n (coordinates q, velocities v, the
accelerations q'' and the generalized-alpha variable a, the multipliers), the fluid load the
next MBS step uses (the nodal forces of FORCES n and their linearisation), the worker's
``ref`` of the same step (CHECKPOINT_DONE), the schedule of snapshots and checkpoints, and the
case text of the run. With both halves a restarted run repeats the uninterrupted one bit for
bit: the server's arithmetic is the same from the same state, and the worker restores its
own (``mbs-server run --resume``; docs/reliability.md, "Restart").

Layout of ``<results stem>_checkpoints/mbs_<index:05d>.h5`` (SI units)::

    attrs: format ("fsic-mbs-checkpoint"), version [major, minor], index, step, t (s), dt (s),
           n_steps, fitted, worker_ref, worker_name, case (YAML text), next_snap (s), n_snap,
           next_ck (s), n_ck, newton_iterations
    q, v, qdd, a (n_q,), lam (n_c,)          the integrator's state at t
    f (N, 2) N/m                             the last nodal forces
    v_ref (N, 2) m/s, dfdv_rows, dfdv_cols (K,), dfdv (K, 2, 2)   their linearisation (if any)

The version follows the protocol's rules: a reader opens its own major version and every
minor version up to its own; a newer minor may add datasets it ignores.

While a run with checkpoints writes its results, its server holds an exclusive lock on
``<stem>_checkpoints/writer.lock`` (:func:`hold`; the kernel's ``flock``, so that it ends
with the process however it ends, a SIGKILL too). :func:`latest` refuses to resume a run
whose server still lives: a stopped one (SIGSTOP) would otherwise go on, once continued,
writing the same checkpoint and field files as the resumed run.
"""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

FORMAT = "fsic-mbs-checkpoint"
VERSION = (1, 0)
#: the file in a run's checkpoint folder its server holds locked while it runs
LOCK_NAME = "writer.lock"

if sys.platform != "win32":
    import fcntl
else:  # pragma: no cover - no flock: no guard against a live writer
    fcntl = None


class RestartError(ValueError):
    """A checkpoint that cannot continue this run; the message says what differs."""


@dataclass
class Checkpoint:
    """The server's state at the end of step ``step`` (module docstring)."""

    index: int
    step: int
    t: float
    dt: float
    n_steps: int
    fitted: bool
    worker_ref: str
    worker_name: str
    case_text: str
    q: np.ndarray
    v: np.ndarray
    qdd: np.ndarray
    a: np.ndarray
    lam: np.ndarray
    f: np.ndarray
    lin: dict | None  # v_ref, dfdv_rows, dfdv_cols, dfdv
    schedule: dict  # next_snap, n_snap, next_ck, n_ck
    newton_iterations: int = 0
    path: Path | None = None


def checkpoint_dir(results: str | Path) -> Path:
    """Where the server's checkpoints of a results file go: ``<stem>_checkpoints/``."""
    results = Path(results)
    return results.parent / f"{results.stem}_checkpoints"


def hold(results: str | Path) -> int | None:
    """Mark ``results`` as being written by this process until it closes the returned
    descriptor or ends (:func:`release`): an exclusive lock on its checkpoint folder's
    :data:`LOCK_NAME`, which holds the pid. :class:`RestartError` where a live process holds
    it already."""
    if fcntl is None:
        return None
    d = checkpoint_dir(results)
    d.mkdir(parents=True, exist_ok=True)
    fd = os.open(d / LOCK_NAME, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise RestartError(_busy(results, writer_pid(results))) from None
    os.ftruncate(fd, 0)
    os.write(fd, f"{os.getpid()}\n".encode())
    return fd


def release(fd: int | None) -> None:
    """End :func:`hold` (closing the descriptor drops the lock)."""
    if fd is not None:
        os.close(fd)


def writer_pid(results: str | Path) -> int | None:
    """The pid of the live process that holds ``results`` (:func:`hold`), or None: nobody
    (a server that ended, however, leaves the file unlocked)."""
    path = checkpoint_dir(results) / LOCK_NAME
    if fcntl is None or not path.exists():
        return None
    fd = os.open(path, os.O_RDONLY)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            text = os.read(fd, 32).decode(errors="replace").strip()
            return int(text) if text.isdigit() else -1
        return None
    finally:
        os.close(fd)


def _busy(results, pid: int | None) -> str:
    who = "another process" if pid in (None, -1) else f"process {pid}"
    return (
        f"{results}: its run is still going ({who} writes it; a stopped server goes on "
        "when continued): end it first"
    )


def save(path: str | Path, ck: Checkpoint) -> Path:
    """Write ``ck`` to ``path`` atomically (a crash while writing leaves the old file)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    with h5py.File(tmp, "w") as f:
        a = f.attrs
        a["format"] = FORMAT
        a["version"] = np.array(VERSION, np.int64)
        for k in ("index", "step", "n_steps", "newton_iterations"):
            a[k] = int(getattr(ck, k))
        a["t"], a["dt"], a["fitted"] = float(ck.t), float(ck.dt), bool(ck.fitted)
        a["worker_ref"], a["worker_name"], a["case"] = ck.worker_ref, ck.worker_name, ck.case_text
        for k, v in ck.schedule.items():
            a[k] = v
        for k in ("q", "v", "qdd", "a", "lam", "f"):
            f.create_dataset(k, data=np.asarray(getattr(ck, k), np.float64))
        for k, v in (ck.lin or {}).items():
            f.create_dataset(k, data=np.asarray(v))
        f.flush()
    os.replace(tmp, path)
    return path


def load(path: str | Path) -> Checkpoint:
    """Read a checkpoint file; :class:`RestartError` naming what is wrong."""
    path = Path(path)
    try:
        f = h5py.File(path, "r")
    except OSError as exc:
        raise RestartError(f"{path}: not a readable checkpoint ({exc})") from None
    with f:
        a = f.attrs
        if a.get("format") != FORMAT:
            raise RestartError(f"{path}: not a server checkpoint (format {a.get('format')!r})")
        ver = tuple(int(x) for x in a.get("version", (0, 0)))
        if ver[0] != VERSION[0] or ver[1] > VERSION[1]:
            raise RestartError(
                f"{path}: checkpoint version {ver[0]}.{ver[1]}; this server reads "
                f"{VERSION[0]}.0 to {VERSION[0]}.{VERSION[1]}"
            )
        try:
            lin = None
            if "dfdv" in f:
                lin = {k: f[k][:] for k in ("v_ref", "dfdv_rows", "dfdv_cols", "dfdv")}
            return Checkpoint(
                index=int(a["index"]),
                step=int(a["step"]),
                t=float(a["t"]),
                dt=float(a["dt"]),
                n_steps=int(a["n_steps"]),
                fitted=bool(a["fitted"]),
                worker_ref=str(a["worker_ref"]),
                worker_name=str(a["worker_name"]),
                case_text=str(a["case"]),
                q=f["q"][:],
                v=f["v"][:],
                qdd=f["qdd"][:],
                a=f["a"][:],
                lam=f["lam"][:],
                f=f["f"][:],
                lin=lin,
                schedule={k: a[k] for k in ("next_snap", "n_snap", "next_ck", "n_ck")},
                newton_iterations=int(a.get("newton_iterations", 0)),
                path=path,
            )
        except KeyError as exc:
            raise RestartError(f"{path}: checkpoint incomplete: {exc} is missing") from None


def check_matches(ck: Checkpoint, case_text: str, system) -> None:
    """Refuse a checkpoint of another case or another system (:class:`RestartError` naming
    the first difference)."""
    if ck.case_text != case_text:
        old, new = ck.case_text.splitlines(), case_text.splitlines()
        line = next(
            (i for i, (x, y) in enumerate(zip(old, new, strict=False)) if x != y),
            min(len(old), len(new)),
        )
        raise RestartError(
            f"{ck.path}: written for another case: the case texts differ at line {line + 1}"
            f" ({_quote(old, line)} in the checkpoint, {_quote(new, line)} in the run)"
        )
    for name, have, want in (
        ("coordinates", len(ck.q), system.n_q),
        ("constraint equations", len(ck.lam), system.n_c),
        ("surface nodes", len(ck.f), system.n_nodes),
    ):
        if have != want:
            raise RestartError(f"{ck.path}: {have} {name}; the case has {want}")


def _quote(lines: list[str], i: int) -> str:
    return repr(lines[i].strip()) if i < len(lines) else "the end of the text"


def latest(results: str | Path) -> Checkpoint:
    """The last checkpoint listed in a results file whose server file exists; refused
    while the server that writes the file still lives (:func:`writer_pid`)."""
    from .output import open_results

    pid = writer_pid(results)
    if pid is not None:
        raise RestartError(_busy(results, pid))

    try:
        with open_results(results) as f:
            if "checkpoints/file" not in f or not len(f["checkpoints/file"]):
                raise RestartError(
                    f"{results}: the run wrote no checkpoint (set output.checkpoint_interval)"
                )
            files = [b.decode() for b in f["checkpoints/file"][:]]
    except OSError as exc:
        raise RestartError(f"{results}: not a readable results file ({exc})") from None
    for p in reversed(files):
        if Path(p).exists():
            return load(p)
    raise RestartError(f"{results}: none of its {len(files)} checkpoint files exists here")
