"""Standalone fluid-only runs: ``sph-worker run case.yaml`` (validation and benchmarks).

The YAML file is the fluid map of :mod:`sph_client.config` plus a ``run`` section:

    run:
      t_end: 1.0e-3        # s, simulated time (or steps: N)
      steps: null          # number of fluid steps (overrides t_end)
      snapshot_every: 0    # steps between snapshots (0: first and last only)
      log_every: 0         # steps between progress lines (0: none)

Outputs in the output folder: ``sph_fields.h5`` / ``.xdmf`` (the snapshots) and
``run.json`` (the model summary and the timing: wall time, fluid particle-steps per second).

Free surfaces (:class:`FreeSurfaceTerms`): the standalone runs add the density diffusion of
``delta_sph`` to each step and give the particles of a hydrostatic start the masses rho dx^2
(docs/sph.md, "Free surfaces"); at every output they count the particles and check that none
has left the box through a wall (:func:`escaped`).
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Mapping

import numpy as np

from protocol.errors import SetupError

from . import config
from .free_surface import FreeSurfaceTerms
from .model import FluidModel
from .snapshot import SnapshotWriter

RUN_KEYS = ("t_end", "steps", "snapshot_every", "log_every")


def parse_run(run: Mapping | None) -> dict:
    """Validate the ``run`` section."""
    run = dict(run or {})
    unknown = sorted(set(run) - set(RUN_KEYS))
    if unknown:
        raise SetupError(
            f"run key {unknown[0]!r} is not known (known: {', '.join(RUN_KEYS)})", field=unknown[0]
        )
    out = {"t_end": None, "steps": None, "snapshot_every": 0, "log_every": 0}
    t_end = run.get("t_end")
    if t_end is not None:
        if not isinstance(t_end, int | float) or isinstance(t_end, bool) or t_end <= 0:
            raise SetupError(f"run 't_end' is {t_end!r}, expected a number > 0 (s)", field="t_end")
        out["t_end"] = float(t_end)
    for k in ("steps", "snapshot_every", "log_every"):
        v = run.get(k)
        if v is None:
            continue
        if not isinstance(v, int) or isinstance(v, bool) or v < (1 if k == "steps" else 0):
            raise SetupError(
                f"run '{k}' is {v!r}, expected an integer >= {1 if k == 'steps' else 0}", field=k
            )
        out[k] = v
    if out["steps"] is None and out["t_end"] is None:
        raise SetupError("run needs 't_end' (s) or 'steps'", field="t_end")
    return out


def load_case(path: str) -> tuple[config.FluidConfig, dict]:
    """Read a standalone case file: (fluid config, run settings)."""
    import yaml

    with open(path) as fh:
        doc = yaml.safe_load(fh)
    if not isinstance(doc, Mapping):
        raise SetupError(f"{path}: expected a YAML map (the fluid map plus 'run')")
    doc = dict(doc)
    run = parse_run(doc.pop("run", None))
    return config.parse(doc), run


def escaped(cfg: config.FluidConfig, x: np.ndarray, t: float) -> str | None:
    """Why the particles ``x`` (N, 2) are not all in the fluid: a particle with a non-finite
    position, or one beyond a wall that lies on a side of the box (it leaked through the
    wall), named with the wall, the particle and where; None when all is well. A particle
    beyond an open side of the box (no wall there, as above a free surface) is not lost."""
    bad = ~np.isfinite(x).all(axis=1)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        return f"t = {t:.6g} s: particle {i} has a non-finite position {x[i].tolist()}"
    tol = config._tol(cfg)
    for w in cfg.walls:
        pts = list(w.points) + ([w.points[0]] if w.closed else [])
        for a, b in zip(pts[:-1], pts[1:], strict=True):
            for k in range(2):
                if cfg.periodic[k]:
                    continue
                j = 1 - k
                for e, sign in ((cfg.lo[k], -1.0), (cfg.hi[k], 1.0)):
                    if abs(a[k] - e) > tol or abs(b[k] - e) > tol:
                        continue
                    s0, s1 = min(a[j], b[j]), max(a[j], b[j])
                    out = (sign * (x[:, k] - e) > 0.0) & (x[:, j] >= s0) & (x[:, j] <= s1)
                    if out.any():
                        i = int(np.flatnonzero(out)[0])
                        return (
                            f"t = {t:.6g} s: {int(out.sum())} particle(s) left the box through "
                            f"wall {w.name!r} ({'xy'[k]} = {e:g} m), particle {i} at "
                            f"({x[i, 0]:.6g}, {x[i, 1]:.6g}) m"
                        )
    return None


def snapshotter(cfg: config.FluidConfig, it, writer: SnapshotWriter | None, counts: list):
    """A function taking one snapshot of the integrator ``it``: the finite particles counted
    into ``counts``, a particle that left the box refused (:func:`escaped`), the fields written
    by ``writer`` (None: not written; on MPI ranks other than 0)."""
    idx = 0

    def snap() -> None:
        nonlocal idx
        state = it.ordered()
        counts.append(int(np.isfinite(state["x"]).all(axis=1).sum()))
        why = escaped(cfg, state["x"], it.t)
        if why is not None:
            raise FloatingPointError(f"particle lost: {why}")
        if writer is not None:
            writer.write(idx, it.steps, it.t, state)
            idx += 1

    return snap


def run_case(cfg: config.FluidConfig, run: dict, outdir: str | None, echo=print) -> dict:
    """Run a fluid-only case; return the summary (also written to ``outdir/run.json``)."""
    t0 = time.perf_counter()
    model = FluidModel(cfg)
    terms = FreeSurfaceTerms(model)
    t_build = time.perf_counter() - t0
    it = model.integrator
    counts = []
    steps = (
        run["steps"] if run["steps"] is not None else math.ceil(run["t_end"] / it.dt * (1 - 1e-12))
    )
    writer = SnapshotWriter(outdir) if outdir else None
    every = run["snapshot_every"]

    snap = snapshotter(cfg, it, writer, counts)

    snap()
    echo(f"sph: {it.n} particles, dt {it.dt:.4g} s, {steps} steps, {model.threads} threads")
    t_loop = 0.0
    step_s = np.zeros(steps)
    for s in range(1, steps + 1):
        t1 = time.perf_counter()
        terms.step()
        step_s[s - 1] = time.perf_counter() - t1
        t_loop += step_s[s - 1]
        if every and s % every == 0 and s != steps:
            snap()
        if run["log_every"] and s % run["log_every"] == 0:
            echo(
                f"  step {s}  t {it.t:.6g} s  |v|max {math.sqrt(it.v2max):.4g} m/s  "
                f"{it.n * s / t_loop:.3g} particle-steps/s"
            )
    snap()
    summary = {
        "info": model.info(),
        "steps": steps,
        "t": it.t,
        "build_s": t_build,
        "loop_s": t_loop,
        "step_median_s": float(np.median(step_s)) if steps else 0.0,
        "particle_steps_per_s": it.n * steps / t_loop if t_loop > 0 else None,
        "v_max": float(np.sqrt(it.v2max)),
        "particle_counts": counts,
    }
    if outdir:
        os.makedirs(outdir, exist_ok=True)
        with open(os.path.join(outdir, "run.json"), "w") as fh:
            json.dump(summary, fh, indent=1)
    echo(f"sph: done, t = {it.t:.6g} s, {summary['particle_steps_per_s']:.3g} particle-steps/s")
    return summary
