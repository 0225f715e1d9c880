"""Particle-free holes and tension in a coupled SPH run, snapshot by snapshot.

For each fluid snapshot of a results file: the mean and lowest particle pressure, and the
particle-free area: the points of a grid of spacing dx/2 over the box that are farther than
``--hole`` dx (default 1.5; a square lattice leaves at most 0.71 dx) from every particle,
leaving out the points inside a body (its outline at the snapshot's time, rebuilt from the
results file as ``mbs-server plot`` draws it), within 1 dx of a body's surface (the fluid's
stand-off) and within 1 dx of a non-periodic side of the box (the walls). A cavity shows as
a growing area; an evenly filled fluid has none.

    python benchmarks/fluid_holes.py results/fibres_obstacle.h5 [--hole 1.5] [--every 4]

docs/fibres.md quotes its output for cases/fibres_obstacle.yaml.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import h5py
import numpy as np
from scipy.spatial import cKDTree

if str(Path(__file__).resolve().parents[1]) not in sys.path:  # run as a script
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from mbs_server.case_yaml import parse_yaml  # noqa: E402
from mbs_server.output import open_results  # noqa: E402
from mbs_server.scene import Scene  # noqa: E402
from sph_client.model import inside_edges  # noqa: E402


def _snapshots(results: Path):
    """(t, x (n, 2), p (n,)) of every snapshot the results file lists, in time order."""
    with open_results(results) as f:
        files = [b.decode() for b in f["fluid/snapshot_file"][:]]
    seen = []
    for entry in files:
        for name in entry.split(";"):
            if name.endswith(".h5") and name not in seen and Path(name).exists():
                seen.append(name)
    out = []
    for name in seen:
        with h5py.File(name, "r") as f:
            for k in sorted(f.get("snapshots", {})):
                g = f["snapshots"][k]
                out.append((float(g.attrs["t"]), g["x"][:], g["p"][:]))
    out.sort(key=lambda s: s[0])
    return out


def holes(x, nodes, segments, lo, hi, periodic, dx, hole=1.5):
    """(particle-free area in dx^2, the largest distance to a particle in dx) of one
    snapshot; the rules of the module docstring."""
    lo = np.asarray(lo, float)
    hi = np.asarray(hi, float)
    g = [np.arange(lo[k] + 0.25 * dx, hi[k], 0.5 * dx) for k in range(2)]
    gx, gy = np.meshgrid(*g)
    q = np.column_stack([gx.ravel(), gy.ravel()])
    keep = np.ones(len(q), bool)
    for k in range(2):
        if not periodic[k]:
            keep &= (q[:, k] > lo[k] + dx) & (q[:, k] < hi[k] - dx)
    if len(segments):
        a, b = nodes[segments[:, 0]], nodes[segments[:, 1]]
        keep &= ~inside_edges(q, a, b)
        # within 1 dx of a surface: sample the segments densely and query
        t = np.linspace(0.0, 1.0, 9)[:, None, None]
        surf = (a[None] + t * (b - a)[None]).reshape(-1, 2)
        near, _ = cKDTree(surf).query(q, distance_upper_bound=1.0 * dx)
        keep &= ~np.isfinite(near)
    box = [hi[k] - lo[k] if periodic[k] else 0.0 for k in range(2)]
    if any(box):
        shift = lo.copy()
        size = np.array([box[k] if periodic[k] else 1e3 * (hi[k] - lo[k]) for k in range(2)])
        xs = np.mod(np.asarray(x) - shift, size)
        qs = np.mod(q[keep] - shift, size)
        tree = cKDTree(xs, boxsize=size)
        d, _ = tree.query(qs)
    else:
        d, _ = cKDTree(np.asarray(x)).query(q[keep])
    area = float(np.sum(d > hole * dx)) * 0.25
    return area, float(d.max() / dx) if len(d) else 0.0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("results", type=Path)
    ap.add_argument("--hole", type=float, default=1.5, help="hole threshold in dx")
    ap.add_argument("--every", type=int, default=1, help="every n-th snapshot")
    args = ap.parse_args(argv)
    scene = Scene.load(args.results)
    if scene is None:
        raise SystemExit(f"{args.results}: no case or no records to rebuild the bodies from")
    with open_results(args.results) as f:
        fluid = parse_yaml(str(f.attrs["case"]), str(args.results))["fluid"]
    dx = float(fluid["dx"])
    dom = fluid["domain"]
    lo, hi = dom["lo"], dom["hi"]
    periodic = dom.get("periodic", [False, False])
    s = scene.system
    segs = np.asarray(s.surface_segments(), np.int64).reshape(-1, 2)
    print(f"{args.results}: dx = {dx:g} m, hole = {args.hole:g} dx")
    print("| t (ms) | mean p (Pa) | lowest p (Pa) | particle-free area (dx^2) | farthest (dx) |")
    print("|---|---|---|---|---|")
    for k, (t, x, p) in enumerate(_snapshots(args.results)):
        if k % args.every:
            continue
        nodes = s.surface_nodes(scene.q[scene.record(t)])
        area, far = holes(x, nodes, segs, lo, hi, periodic, dx, args.hole)
        print(f"| {1e3 * t:.3f} | {p.mean():.1f} | {p.min():.0f} | {area:.2f} | {far:.2f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
