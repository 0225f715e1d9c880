"""The runs of the Table 1 benchmark: one coupled ``mbs-server run`` per variant, case and
resolution, and the summary (``summary.json``) that records them.

Each run's case text is kept in the summary; an existing complete run of the same text is
reused. Runs made elsewhere (benchmarks/lbm_validation.py) are registered by :func:`adopt`.
"""

from __future__ import annotations

import datetime
import subprocess
import sys
import time
from pathlib import Path

import yaml

from mbs_server import table1
from mbs_server.output import open_results

SUMMARY = "summary.json"


def completed(summary) -> dict:
    """The runs that completed."""
    return {k: e for k, e in summary.items() if not e.get("failed")}


def run_one(
    variant: str, d: dict, case: int, ppw: int, outdir: Path, rerun: bool, summary: dict
) -> dict | None:
    """Run the case dictionary ``d`` of ``variant``, case ``case`` at ``ppw`` per width into
    ``outdir`` (unless a complete run of the same case text is there and not ``rerun``);
    record it in ``summary``. Returns the summary entry, or None when the run failed."""
    key = f"{variant}_case{case}_{ppw}"
    text = yaml.safe_dump(d, sort_keys=True)
    yml = outdir / f"{key}.yaml"
    h5 = outdir / f"{key}.h5"
    old = summary.get(key)
    if not rerun and old and old.get("case_text") == text and h5.exists() and is_complete(h5):
        return old
    yml.write_text(text)
    print(f"[{datetime.datetime.now():%H:%M:%S}] {key}: running", flush=True)
    t0 = time.perf_counter()
    r = subprocess.run(
        [sys.executable, "-m", "mbs_server", "run", str(yml), "-o", str(h5), "-q"],
        capture_output=True,
        text=True,
    )
    wall = time.perf_counter() - t0
    if r.returncode != 0:
        print(f"{key}: failed (exit {r.returncode}):\n{r.stderr[-2000:]}", file=sys.stderr)
        lines = [ln for ln in r.stderr.splitlines() if ln.startswith("mbs-server: error")]
        summary[key] = {
            "variant": variant,
            "case": case,
            "ppw": ppw,
            "wall_s": wall,
            "case_text": text,
            "h5": str(h5),
            "failed": (lines or r.stderr.strip().splitlines() or ["?"])[-1],
        }
        return None
    res = table1.forces(h5)
    entry = {
        "variant": variant,
        "case": case,
        "ppw": ppw,
        "wall_s": wall,
        "n_particles": int(res["attrs"].get("n_particles", 0)),
        "steps": int(len(res["t"]) and round(res["t"][-1] / res["attrs"]["dt"])),
        "dt": float(res["attrs"]["dt"]),
        "case_text": text,
        "h5": str(h5),
    }
    summary[key] = entry
    print(
        f"  done in {wall:.0f} s ({entry['n_particles']} particles, {entry['steps']} steps)",
        flush=True,
    )
    return entry


def adopt(directory: Path, variant: str, summary: dict) -> None:
    """Register complete runs ``case<k>_<ppw>.h5`` made elsewhere (e.g. by
    benchmarks/lbm_validation.py, which also runs ``mbs-server run``) as ``variant``."""
    import re

    for h5 in sorted(directory.glob("case*_*.h5")):
        m = re.fullmatch(r"case(\d)_(\d+)\.h5", h5.name)
        if not m or not is_complete(h5):
            continue
        case, ppw = int(m.group(1)), int(m.group(2))
        res = table1.forces(h5)
        with open_results(h5) as f:
            text = str(f.attrs.get("case", ""))
        summary[f"{variant}_case{case}_{ppw}"] = {
            "variant": variant,
            "case": case,
            "ppw": ppw,
            "wall_s": None,
            "n_particles": int(res["attrs"].get("n_particles", 0) or 0),
            "steps": int(round(res["t"][-1] / res["attrs"]["dt"])),
            "dt": float(res["attrs"]["dt"]),
            "case_text": text,
            "h5": str(h5),
            "made_by": str(directory),
        }


def is_complete(h5: Path) -> bool:
    """Whether the results file ``h5`` exists and its run reached its end."""
    try:
        with open_results(h5) as f:
            return bool(f.attrs.get("complete", False))
    except OSError:
        return False
