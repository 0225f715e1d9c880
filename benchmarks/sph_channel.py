"""SPH performance on the paper's channel, and the peers side by side (docs/sph.md).

    .venv/bin/python benchmarks/sph_channel.py [--quick] [--peers lammps,liggghts,pysph]
                                               [--out FILE]
    .venv/bin/python benchmarks/sph_channel.py --cells [--rounds 20] [--nres 100]

The case is the peers' deck (docs/peers.md): channel 250 um x 50 um, periodic in x, 100
particles per width (500 x 100 = 50,000 fluid particles, dx = 0.5 um), rho0 = 1000, c0 = 3 m/s,
Tait gamma = 7, continuity density, mu = 1e-3 Pa s, body force 400 m/s^2, dt = 5e-8 s. Our walls
are the force fields of eq. 7-8 (included in our time); the peers use 3 layers of wall
particles. Ours is timed at h = 1.3 dx (the peers' support, 2.6 dx) and at our default
h = 1.5 dx.

Measured: fluid particle-steps per second on 1 and 2 threads (median of 5 blocks of steps,
after a warm-up); the cost per particle-step at 12.5k, 50k and 200k particles; memory per
particle (the solver's arrays, and the peak resident size); numba compile time with a cold
and a warm cache (fresh processes). Peers (``--peers``) are installed on demand into
``~/.cache/fsic-peers`` (``pip install "lammps[mpi]"``, ``pip install pysph``; LIGGGHTS from
the Debian package ``liggghts``) and run with their own loop timers.

``--cells``: ours only, one thread, at h = 1.3 and 1.5 dx with the cell list's 1 and 2 cells
per support (``sph_client.integrator.CELL_SPLIT``), the four models in one process, blocks of 10
steps taken in turn; CPU time of the process per particle-step, and the ratios round by
round (neighbouring blocks share the machine's load).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PEERS = ROOT / "benchmarks" / "peers"  # the peers' input decks (docs/peers.md)
PY = sys.executable


def channel_map(
    nres: int = 100, h_over_dx: float = 1.5, threads: int | None = None, scheme: str = "paper"
) -> dict:
    b, length = 50e-6, 250e-6
    # scheme paper: the plain WCSPH step with force-field walls, as timed against the peers;
    # "accurate" (the default scheme): dummy-particle walls and the transport velocity
    fm = {
        "model": "sph",
        "scheme": scheme,
        "dx": b / nres,
        "rho0": 1000.0,
        "mu": 1e-3,
        "c0": 3.0,
        "h_over_dx": h_over_dx,
        "gravity": [400.0, 0.0],
        "domain": {"lo": [0.0, 0.0], "hi": [length, b], "periodic": [True, False]},
        "walls": [
            {"name": "bottom", "points": [[0.0, 0.0], [length, 0.0]]},
            {"name": "top", "points": [[0.0, b], [length, b]]},
        ],
    }
    if nres == 100:
        fm["dt"] = 5e-8  # the peers' step (ours is stable with it); else the stable step
    if threads:
        fm["threads"] = threads
    return fm


def cpu_busy(seconds: float = 1.0) -> float:
    """Fraction of all CPUs busy over ``seconds`` (from /proc/stat; 0 where unavailable)."""

    def snap():
        with open("/proc/stat") as fh:
            v = [int(x) for x in fh.readline().split()[1:]]
        return sum(v), v[3] + v[4]  # total, idle + iowait

    try:
        t0, i0 = snap()
        time.sleep(seconds)
        t1, i1 = snap()
    except OSError:
        return 0.0
    return 1.0 - (i1 - i0) / max(t1 - t0, 1)


def wait_quiet(limit: float = 0.1, max_wait: float = 180.0) -> float:
    """Wait (up to ``max_wait`` s) until other processes use less than ``limit`` of the
    machine; return the busy fraction last seen (the benchmark reports the worst)."""
    t_end = time.monotonic() + max_wait
    busy = cpu_busy()
    while busy > limit and time.monotonic() < t_end:
        time.sleep(2.0)
        busy = cpu_busy()
    return busy


# -- ours, in a child process (so that thread counts and caches are clean) ----------------------

CHILD = r"""
import json, sys, time, resource
import numpy as np
t0 = time.perf_counter()
from sph_client import config
from sph_client.model import FluidModel
fm = json.loads(sys.argv[1]); warm, block, blocks = map(int, sys.argv[2:5])
m = FluidModel(config.parse(fm)); it = m.integrator
t_build = time.perf_counter() - t0
t1 = time.perf_counter(); it.step(); t_first = time.perf_counter() - t1
for _ in range(warm): it.step()
ts = []
for _ in range(blocks):
    t1 = time.perf_counter()
    for _ in range(block): it.step()
    ts.append((time.perf_counter() - t1) / block)
arrays = [it.x, it.v, it.rho, it.m, it.ids, it.a, it.drho, it._x2, it._v2, it._rho2, it._m2,
          it._ids2, it.vp, it.rhop, it.irhop, it.pr2, it.fw, it.cells.cell, it.cells.perm,
          it.cells.cell_sorted, it.cells.count, it.cells.start]
nbytes = sum(a.nbytes for a in arrays)
print(json.dumps({"n": it.n, "threads": m.threads, "layer": m.info()["threading_layer"],
                  "step_s": sorted(ts)[len(ts) // 2], "best_s": min(ts),
                  "build_s": t_build, "first_step_s": t_first, "array_bytes": nbytes,
                  "maxrss_kib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss}))
"""

BASELINE = r"""
import json, resource
import numpy, numba, h5py
from sph_client import config, model
print(json.dumps({"maxrss_kib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss}))
"""


CELLS = r"""
import json, sys, time
import numpy as np
import sph_client.integrator as integ
from sph_client import config
from sph_client.model import FluidModel
maps, rounds = json.loads(sys.argv[1]), int(sys.argv[2])
models = {}
for key, fm in maps.items():
    integ.CELL_SPLIT = int(key.split()[1])
    it = FluidModel(config.parse(fm)).integrator
    assert it.cells.split == integ.CELL_SPLIT
    for _ in range(5):
        it.step()
    models[key] = it
keys = list(models)
ts = {k: [] for k in keys}
for r in range(rounds):
    for k in keys[r % len(keys):] + keys[:r % len(keys)]:
        it = models[k]
        c0 = time.process_time()
        for _ in range(10):
            it.step()
        ts[k].append((time.process_time() - c0) / 10 / it.n)
print(json.dumps({"n": {k: models[k].n for k in keys}, "t": ts}))
"""


def cells(nres: int = 100, rounds: int = 20) -> str:
    """h = 1.3 and 1.5 dx, 1 and 2 cells per support, one thread: a markdown table."""
    import numpy as np

    maps = {f"{h} {s}": channel_map(nres, h, 1) for h in (1.3, 1.5) for s in (1, 2)}
    e = dict(os.environ, NUMBA_NUM_THREADS="1")
    r = subprocess.run(
        [PY, "-c", CELLS, json.dumps(maps), str(rounds)],
        capture_output=True,
        text=True,
        env=e,
        cwd=ROOT,
        timeout=3600,
    )
    if r.returncode:
        raise RuntimeError(r.stderr)
    res = json.loads(r.stdout.strip().splitlines()[-1])
    t = {k: np.array(v) for k, v in res["t"].items()}
    out = [
        f"`.venv/bin/python benchmarks/sph_channel.py --cells --rounds {rounds} --nres {nres}`"
        f" on {time.strftime('%Y-%m-%d %H:%M')} ({platform.machine()}, {os.cpu_count()} "
        f"CPUs; load average before the run {os.getloadavg()[0]:.2f}): one thread, "
        f"{rounds} rounds of 10 steps of each, CPU time per particle-step.\n",
        "| h | cells per support | particles | ns per particle-step (median) | fastest block |"
        " against 2 cells per support, per round (median, range) |",
        "|---|---|---|---|---|---|",
    ]
    for k in t:
        h, s = k.split()
        q = t[k] / t[f"{h} 2"]
        out.append(
            f"| {h} dx | {s} | {res['n'][k]} | {1e9 * np.median(t[k]):.0f} | "
            f"{1e9 * t[k].min():.0f} | {np.median(q):.3f} ({q.min():.3f}-{q.max():.3f}) |"
        )
    for s in ("1", "2"):
        q = t[f"1.3 {s}"] / t[f"1.5 {s}"]
        out.append(
            f"\n{s} cell{'s' if s == '2' else ''} per support: h = 1.3 dx over 1.5 dx per "
            f"particle-step, per round: median {np.median(q):.3f} "
            f"({q.min():.3f}-{q.max():.3f})."
        )
    return "\n".join(out) + "\n"


def ours(fm: dict, warm=20, block=40, blocks=5, env=None) -> dict:
    e = dict(os.environ, **(env or {}))
    r = subprocess.run(
        [PY, "-c", CHILD, json.dumps(fm), str(warm), str(block), str(blocks)],
        capture_output=True,
        text=True,
        env=e,
        cwd=ROOT,
        timeout=3600,
    )
    if r.returncode:
        raise RuntimeError(r.stderr)
    return json.loads(r.stdout.strip().splitlines()[-1])


def baseline_rss() -> int:
    r = subprocess.run([PY, "-c", BASELINE], capture_output=True, text=True, cwd=ROOT)
    return json.loads(r.stdout)["maxrss_kib"]


# -- peers --------------------------------------------------------------------------------------

CACHE = Path.home() / ".cache" / "fsic-peers"


def _venv(name: str, pkg: str) -> Path:
    d = CACHE / name
    py = d / "bin" / "python"
    if not py.exists():
        subprocess.run([sys.executable, "-m", "venv", str(d)], check=True)
        subprocess.run([str(py), "-m", "pip", "install", "--quiet", pkg], check=True)
    return d


def _root_flag(mpi: str) -> list[str]:
    """Open MPI refuses to run as root without a flag; MPICH (the lammps wheel's) has none."""
    r = subprocess.run([mpi, "--version"], capture_output=True, text=True)
    is_openmpi = "Open MPI" in r.stdout + r.stderr or "OpenRTE" in r.stdout + r.stderr
    return ["--allow-run-as-root"] if is_openmpi and os.geteuid() == 0 else []


def peer_lammps(nsteps: int, ranks: int) -> dict:
    d = _venv("lammps", "lammps[mpi]")
    lmp = shutil.which("lmp", path=str(d / "bin")) or str(d / "bin" / "lmp")
    cmd = [lmp, "-in", str(PEERS / "lammps.in.channel2d"), "-var", "nsteps", str(nsteps)]
    if ranks > 1:
        mpi = shutil.which("mpiexec", path=str(d / "bin")) or "mpiexec"
        cmd = [mpi, *_root_flag(mpi), "-n", str(ranks), *cmd]
    with tempfile.TemporaryDirectory() as tmp:
        r = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp, timeout=3600)
    loops = re.findall(r"Loop time of ([\d.e+-]+) on (\d+) procs for (\d+) steps", r.stdout)
    if not loops:
        raise RuntimeError(f"no LAMMPS loop time: {r.stdout[-500:]} {r.stderr[-500:]}")
    t, _, steps = loops[-1]
    return {"step_s": float(t) / int(steps), "n_fluid": 50_000}


def peer_liggghts(nsteps: int, ranks: int) -> dict:
    exe = shutil.which("liggghts") or shutil.which("lmp_auto")
    if exe is None:
        subprocess.run(
            ["apt-get", "install", "-y", "-q", "liggghts"], check=True, capture_output=True
        )
        exe = shutil.which("liggghts") or shutil.which("lmp_auto")
    cmd = [exe, "-in", str(PEERS / "liggghts.in.channel2d"), "-var", "nsteps", str(nsteps)]
    if ranks > 1:
        mpi = shutil.which("mpirun") or "mpirun"
        cmd = [mpi, *_root_flag(mpi), "-np", str(ranks), *cmd]
    with tempfile.TemporaryDirectory() as tmp:
        r = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp, timeout=3600)
    loops = re.findall(r"Loop time of ([\d.e+-]+) on (\d+) procs for (\d+) steps", r.stdout)
    if not loops:
        raise RuntimeError(f"no LIGGGHTS loop time: {r.stdout[-500:]} {r.stderr[-500:]}")
    t, _, steps = loops[-1]
    return {"step_s": float(t) / int(steps), "n_fluid": 50_000}


def peer_pysph(nsteps: int, threads: int) -> dict:
    d = _venv("pysph", "pysph")
    cmd = [
        str(d / "bin" / "python"),
        str(PEERS / "pysph_channel2d.py"),
        "--disable-output",
        "--max-steps",
        str(nsteps),
    ]
    env = dict(os.environ)
    if threads > 1:
        cmd.append("--openmp")
        env["OMP_NUM_THREADS"] = str(threads)
    with tempfile.TemporaryDirectory() as tmp:
        r = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp, env=env, timeout=7200)
    line = [ln for ln in r.stdout.splitlines() if ln.startswith("RESULT ")]
    if not line:
        raise RuntimeError(f"no PySPH timing: {r.stdout[-500:]} {r.stderr[-500:]}")
    j = json.loads(line[-1][len("RESULT ") :])
    return {"step_s": 50_000 / j["fluid_particle_steps_per_s"], "n_fluid": 50_000}


# -- report -------------------------------------------------------------------------------------


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer, shorter blocks")
    ap.add_argument("--peers", default="", help="comma list: lammps,liggghts,pysph")
    ap.add_argument("--out", default=None, help="write the markdown here")
    ap.add_argument("--repeat", type=int, default=3, help="interleaved repetitions (best kept)")
    ap.add_argument(
        "--cells",
        action="store_true",
        help="only: h = 1.3 and 1.5 dx with 1 and 2 cells per support, one thread",
    )
    ap.add_argument("--rounds", type=int, default=20, help="--cells: blocks of each")
    ap.add_argument("--nres", type=int, default=100, help="--cells: particles per width")
    a = ap.parse_args(argv)
    if a.cells:
        text = cells(a.nres, a.rounds)
        if a.out:
            Path(a.out).write_text(text)
        print(text)
        return
    blocks = 3 if a.quick else 5
    block = 20 if a.quick else 40
    out = [
        f"Made by `.venv/bin/python benchmarks/sph_channel.py{' --quick' if a.quick else ''}"
        f"{' --peers ' + a.peers if a.peers else ''}"
        f"{f' --repeat {a.repeat}' if a.repeat != 3 else ''}` on "
        f"{time.strftime('%Y-%m-%d %H:%M')}"
        f" ({platform.machine()}, {os.cpu_count()} CPUs, Python "
        f"{platform.python_version()}; load average before the run "
        f"{os.getloadavg()[0]:.2f}). On a shared machine a busy core stalls every parallel "
        f"region of a 2-thread run: compare only figures of one quiet run.\n"
    ]
    rows = []
    res = {}
    # every configuration a.repeat times, interleaved, best kept: a transient load on the
    # shared machine then spoils one sample, not the figure
    best: dict = {}
    busy_max = 0.0
    for _ in range(a.repeat):
        for hdx in (1.3, 1.5):
            for th in (1, 2):
                busy_max = max(busy_max, wait_quiet())
                r = ours(channel_map(100, hdx, th), block=block, blocks=blocks)
                key = ("ours", hdx, th)
                if key not in best or r["step_s"] < best[key]["step_s"]:
                    best[key] = r
        for th in (1, 2):  # the default scheme, its walls included
            busy_max = max(busy_max, wait_quiet())
            r = ours(channel_map(100, 1.5, th, scheme="accurate"), block=block, blocks=blocks)
            key = ("accurate", 1.5, th)
            if key not in best or r["step_s"] < best[key]["step_s"]:
                best[key] = r
        for peer in [p for p in a.peers.split(",") if p]:
            if peer == "pysph" and ("pysph", 0, 2) in best:
                continue  # one sample: its code generation makes a run long
            for par in (1, 2):
                key = (peer, 0, par)
                busy_max = max(busy_max, wait_quiet())
                try:
                    if peer == "lammps":
                        r = peer_lammps(300, par)
                    elif peer == "liggghts":
                        r = peer_liggghts(900, par)
                    elif peer == "pysph":
                        r = peer_pysph(300, par)
                    else:
                        raise ValueError(peer)
                except Exception as exc:  # a peer that cannot be installed or run here
                    r = {"error": str(exc)[:80]}
                old = best.get(key)
                if old is None or "error" in old or ("step_s" in r and r["step_s"] < old["step_s"]):
                    best[key] = r
    for (code, hdx, th), r in best.items():
        if code in ("ours", "accurate"):
            if code == "ours":
                res[(hdx, th)] = r
            what = (
                "paper scheme (force-field walls)"
                if code == "ours"
                else "accurate scheme (dummy walls, transport velocity)"
            )
            rows.append(
                f"| fsi-cosim SPH, {what}, h = {hdx} dx | {th} "
                f"thread{'s' if th > 1 else ''} ({r['layer']}) | "
                f"{r['n'] / r['step_s']:.3g} | {1e9 * r['step_s'] / r['n']:.0f} |"
            )
        elif "error" in r:
            rows.append(f"| {code} | {th} | failed: {r['error']} | |")
        else:
            unit = "threads" if code == "pysph" else "ranks"
            rows.append(
                f"| {code} | {th} {unit} | {r['n_fluid'] / r['step_s']:.3g} | "
                f"{1e9 * r['step_s'] / r['n_fluid']:.0f} |"
            )
    out.append("### Fluid particle-steps per second, 50,000 particles (100 per width)\n")
    out.append(
        f"Best of {a.repeat} interleaved runs (ours: median of {blocks} blocks of {block} "
        "steps in each run, after 20 warm-up steps; peers: their own loop timers, "
        "after a 10-step warm-up; LAMMPS and PySPH 300 steps, LIGGGHTS 900). Each "
        "sample waits until the machine is quiet; the busiest second seen before a "
        f"sample had {100 * busy_max:.0f} % of the CPUs taken by other processes.\n"
    )
    out.append("| code | parallel | fluid particle-steps/s | ns per particle-step |")
    out.append("|---|---|---|---|")
    out += rows
    out.append("\n### Cost per particle-step against N (h = 1.5 dx, 2 threads)\n")
    out.append("| per width | particles | ns per particle-step | particle-steps/s |")
    out.append("|---|---|---|---|")
    for nres in (50, 100, 200):
        if nres == 100:
            r = res[(1.5, 2)]
        else:
            runs = [
                ours(
                    channel_map(nres, 1.5, 2), block=max(5, block * 100 // nres // 2), blocks=blocks
                )
                for _ in range(a.repeat)
            ]
            r = min(runs, key=lambda q: q["step_s"])
        out.append(
            f"| {nres} | {r['n']} | {1e9 * r['step_s'] / r['n']:.1f} | {r['n'] / r['step_s']:.3g} |"
        )
        if nres == 200:
            big = r
    base = baseline_rss()
    out.append("\n### Memory (h = 1.5 dx, 200 per width)\n")
    out.append(
        f"Solver arrays: {big['array_bytes'] / big['n']:.0f} B per particle; peak "
        f"resident size above an interpreter with numpy, numba, h5py and the package "
        f"imported: {1024 * (big['maxrss_kib'] - base) / big['n']:.0f} B per particle "
        f"({big['n']} particles)."
    )
    with tempfile.TemporaryDirectory() as cache:
        env = {"NUMBA_CACHE_DIR": cache}
        cold = ours(channel_map(20, 1.5, 2), warm=1, block=1, blocks=1, env=env)
        warm = ours(channel_map(20, 1.5, 2), warm=1, block=1, blocks=1, env=env)
    out.append(
        "\n### numba compilation (fresh process, 1,000 particles: build the model and "
        "take the first step)\n"
    )
    out.append("| cache | model build (s) | first step (s) |")
    out.append("|---|---|---|")
    for name, r in (("cold", cold), ("warm", warm)):
        out.append(f"| {name} | {r['build_s']:.2f} | {r['first_step_s']:.3f} |")
    text = "\n".join(out) + "\n"
    if a.out:
        Path(a.out).write_text(text)
    print(text)


if __name__ == "__main__":
    main()
