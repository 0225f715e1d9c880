"""Checks of a coupled run's results file: whether a faulted run left it intact
(:func:`intact`), and how two runs' files differ dataset by dataset (:func:`differences`,
max abs difference; wall times and file names excepted). Used by the fault and restart
benchmarks (benchmarks/fault_resume.py, fault_detection.py --resume) and by the restart tests
(tests/test_resume.py, tests/test_fault_resume.py), which assert a difference of 0.
"""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np

#: datasets that legitimately differ between an interrupted-and-resumed run and an
#: uninterrupted one: wall-clock timings and the names of the files written
NOT_COMPARED = ("timing/", "checkpoints/file", "fluid/snapshot_file")


def intact(path: Path, at_least: int) -> str | None:
    """None when a faulted run's results file reads, holds ``at_least`` records or more,
    finite and increasing in time, and is marked incomplete; else what is wrong."""
    from mbs_server.output import open_results

    try:
        with open_results(path) as f:
            t = f["time"][:]
            qs = [f[f"bodies/{b}/q"][:] for b in f["bodies"]]
            complete = bool(f.attrs.get("complete", False))
    except (OSError, KeyError) as exc:
        return f"{path} does not read: {exc}"
    if len(t) < at_least:
        return f"{len(t)} records, fewer than the {at_least} flushed before the fault"
    if not (np.all(np.diff(t) > 0) and all(np.all(np.isfinite(q)) for q in qs)):
        return "records not increasing or not finite"
    return "marked complete" if complete else None


def differences(a: Path, b: Path) -> tuple[int, float, list[str]]:
    """Every dataset of results files ``a`` and ``b`` but :data:`NOT_COMPARED`: (how many,
    the max abs difference over all numbers, the names that differ in shape or bits, and
    "not complete" where one of the files is not marked complete)."""
    n, worst, bad = 0, 0.0, []
    with h5py.File(a, "r") as fa, h5py.File(b, "r") as fb:

        def visit(name, obj):
            nonlocal n, worst
            if not isinstance(obj, h5py.Dataset) or name.startswith(NOT_COMPARED):
                return
            n += 1
            if name not in fb:
                bad.append(f"{name} (missing)")
                return
            x, y = obj[()], fb[name][()]
            if np.shape(x) != np.shape(y):
                bad.append(f"{name} ({np.shape(x)} != {np.shape(y)})")
                return
            if np.asarray(x).dtype.kind in "fiu" and np.size(x):
                with np.errstate(invalid="ignore"):
                    d = np.abs(np.asarray(x, np.float64) - np.asarray(y, np.float64))
                if np.any(np.isfinite(d)):
                    worst = max(worst, float(np.nanmax(d)))
            if not np.array_equal(x, y, equal_nan=np.asarray(x).dtype.kind == "f"):
                bad.append(name)

        fa.visititems(visit)
        if not (fa.attrs.get("complete") and fb.attrs.get("complete")):
            bad.append("not complete")
    return n, worst, bad
