"""Centre, rotation and shape of flexible bodies, from their coordinates or a results file.

For a plane-stress body (:meth:`~mbs_server.plane_stress.PlaneStress2D.measures`): the
centroid, the rotation theta and the Taylor deformation parameter D = (l1 - l2)/(l1 + l2)
of the polar decomposition Fbar = R(theta) U of the area-averaged deformation gradient, the
inclination of the major axis, the mean shear strain 2 E12 in the body frame, and det Fbar.
For an ANCF beam: the positions of both ends and the mean slope angle.

``python -m mbs_server.measures results.h5 [body]`` prints a table.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from .mesh import Mesh
from .output import open_results
from .plane_stress import PlaneStress2D


def body_from_results(group) -> PlaneStress2D:
    """Rebuild the plane-stress body stored in /bodies/<name> of a results file."""
    a = group.attrs
    if a.get("kind") != "plane_stress":
        raise ValueError(f"{group.name}: not a plane-stress body (kind {a.get('kind')!r})")
    m = Mesh(group["reference_nodes"][:], group["elements"][:], kind=str(a["mesh"]))
    return PlaneStress2D(
        group.name.split("/")[-1],
        m,
        float(a["E"]),
        float(a["nu"]),
        float(a["density"]),
        float(a["thickness"]),
    )


def plane_stress_history(path: str | Path, body: str | None = None) -> dict:
    """Time series (arrays) t, x, y (m), theta (rad, unwrapped), taylor, inclination (rad),
    shear, area_ratio of a plane-stress body in a results file (the first one if ``body``
    is None)."""
    with open_results(path) as f:
        names = [n for n in f["bodies"] if f["bodies"][n].attrs.get("kind") == "plane_stress"]
        if not names:
            raise ValueError(f"{path}: no plane-stress body")
        if body is not None and body not in names:
            raise ValueError(f"no plane-stress body {body!r} (there are: {', '.join(names)})")
        name = body or names[0]
        g = f["bodies"][name]
        b = body_from_results(g)
        q = g["q"][:]
        t = f["time"][:]
    rows = [b.measures(qi) for qi in q]
    out = {"t": t, "body": name}
    for k in rows[0] if rows else ():
        out[k] = np.array([r[k] for r in rows])
    if rows:
        out["theta"] = np.unwrap(out["theta"])
    return out


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    usage = "usage: python -m mbs_server.measures RESULTS.h5 [BODY]\n"
    if not argv or argv[0] in ("-h", "--help"):
        (sys.stdout if argv else sys.stderr).write(usage)
        return 0 if argv else 2
    try:
        h = plane_stress_history(argv[0], argv[1] if len(argv) > 1 else None)
    except (OSError, KeyError, ValueError) as exc:
        sys.stderr.write(f"mbs_server.measures: error: {argv[0]}: {exc}\n")
        return 1
    keys = ["t", "x", "y", "theta", "taylor", "inclination", "shear"]
    print(" ".join(f"{k:>13s}" for k in keys))
    for i in range(len(h["t"])):
        print(" ".join(f"{h[k][i]:13.6e}" for k in keys))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
