"""A run's result against the reference its case names (the case's ``reference`` section):
the steady fluid force and torque on one body, their errors, and how steady they are.

The steady value is the mean over the run's second half; its drift is the difference of the
means of that window's two halves, relative to the reference (docs/validation.md uses the
same window). ``mbs-server run`` prints the table at the end of a run, ``mbs-server plot``
prints it again and writes it beside the figures.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .output import open_results

#: reference key -> (label, unit)
QUANTITIES = {"fx": ("drag fx", "N/m"), "fy": ("lift fy", "N/m"), "torque": ("torque", "N m/m")}


def case_reference(path: str | Path) -> dict | None:
    """The ``reference`` section of the case stored in a results file, or None."""
    with open_results(path) as f:
        text = str(f.attrs.get("case", ""))
    from .case_yaml import parse_yaml
    from .schema import CaseError

    try:
        data = parse_yaml(text, str(path)) if text else None
    except CaseError:
        return None
    ref = data.get("reference") if isinstance(data, dict) else None
    return ref if isinstance(ref, dict) else None


def steady_values(path: str | Path, body: str) -> dict:
    """{quantity: (mean, drift)} over the second half of the run for ``body``: mean in SI
    units, drift = mean of the window's last half minus its first half."""
    with open_results(path) as f:
        t = f["time"][:]
        g = f[f"bodies/{body}"]
        series = {
            "fx": g["fsi_force"][:, 0],
            "fy": g["fsi_force"][:, 1],
            "torque": g["fsi_torque"][:],
        }
    if len(t) < 4:
        raise ValueError(f"{path}: too few records ({len(t)}) for a steady value")
    w = t >= 0.5 * t[-1]
    tm = 0.5 * (t[w][0] + t[w][-1])
    out = {}
    for k, y in series.items():
        yw, tw = y[w], t[w]
        out[k] = (float(yw.mean()), float(yw[tw >= tm].mean() - yw[tw < tm].mean()))
    return out


def comparison(path: str | Path, ref: dict | None = None) -> list[dict]:
    """One row per quantity of the reference: name, value, reference, error and drift
    (fractions of the reference)."""
    ref = ref if ref is not None else case_reference(path)
    if not ref:
        return []
    vals = steady_values(path, ref["body"])
    rows = []
    for k, (label, unit) in QUANTITIES.items():
        if k not in ref:
            continue
        r = float(ref[k])
        mean, drift = vals[k]
        rows.append(
            {
                "quantity": k,
                "label": label,
                "unit": unit,
                "value": mean,
                "reference": r,
                "error": mean / r - 1.0 if r else float("nan"),
                "drift": drift / abs(r) if r else float("nan"),
            }
        )
    return rows


def table(path: str | Path, ref: dict | None = None) -> str:
    """The comparison as a short text table ('' without a reference)."""
    ref = ref if ref is not None else case_reference(path)
    rows = comparison(path, ref)
    if not rows:
        return ""
    lines = [
        f"{ref['body']}: steady values (mean over the second half) against {ref['source']}",
        f"  {'':9s} {'this run':>12s} {'reference':>12s} {'error':>8s} {'drift':>8s}",
    ]
    for r in rows:
        lines.append(
            f"  {r['label']:9s} {r['value']:12.4e} {r['reference']:12.4e} "
            f"{100 * r['error']:+7.1f}% {100 * r['drift']:+7.1f}%  ({r['unit']})"
        )
    lines.append(
        "  drift: the change between the halves of the averaging window, relative to the reference"
    )
    return "\n".join(lines)


def max_hole(
    x: np.ndarray, centre, radius: float, dx: float, width: float, lo=None, hi=None
) -> float:
    """Diameter (m) of the largest particle-free hole in the fluid near a circular body: the
    largest distance from a point of the ring ``radius + dx < r < radius + width`` (inside
    the box [lo, hi], at least dx from its sides) to the nearest particle, doubled. A regular
    lattice gives sqrt(2) dx; a void or a cavity in the wake gives more. ``x`` (n, 2)."""
    from scipy.spatial import cKDTree

    c = np.asarray(centre, float)
    h = 0.25 * dx
    g = np.arange(-radius - width, radius + width + h, h)
    gx, gy = np.meshgrid(c[0] + g, c[1] + g)
    q = np.column_stack([gx.ravel(), gy.ravel()])
    r = np.hypot(q[:, 0] - c[0], q[:, 1] - c[1])
    keep = (r > radius + dx) & (r < radius + width)
    if lo is not None:
        keep &= np.all(q >= np.asarray(lo) + dx, axis=1)
    if hi is not None:
        keep &= np.all(q <= np.asarray(hi) - dx, axis=1)
    d, _ = cKDTree(np.asarray(x, float)).query(q[keep])
    return 2.0 * float(d.max())
