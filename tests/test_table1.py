"""Reduced Table 1 runs (the paper's section 3.1) through the real two processes.

The full-resolution table is made by ``benchmarks/validate_table1.py`` (docs/validation.md);
these are the same cases, coupled end to end by ``mbs-server run``, at coarse resolution.
Bounds come from the runs recorded in docs/validation.md at the same resolution (seen values
in each test's docstring); a missing traction correction, a wrong sign or a broken coupling
fails them.
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from fsi_common.table1_reference import CASE_KEYS, QUANTITIES, REFERENCE
from mbs_server import table1

pytestmark = [pytest.mark.e2e]

CASES = Path(__file__).resolve().parents[1] / "cases"
#: shipped case files that must carry the converged reference of a Table 1 case
WITH_REFERENCE = {
    "paper_case1_rotating_cell.yaml": 1,
    "paper_case2_fixed_cell.yaml": 2,
    "demo_cell_channel.yaml": 2,
}


def _table1_case(path: Path, ref: dict) -> int | None:
    """The Table 1 case a case file's ``reference`` section names ("Table 1 case k" in its
    source), or the one the file is known to be."""
    m = re.search(r"Table 1 case (\d)", str(ref.get("source", "")))
    return int(m.group(1)) if m else WITH_REFERENCE.get(path.name)


def test_shipped_case_references_equal_the_module():
    """The ``reference:`` section of every shipped case file that has one (a copy, so that a
    case carries its own reference) equals fsi_common.table1_reference.REFERENCE."""
    seen = {}
    for path in sorted(CASES.glob("*.yaml")):
        ref = (yaml.safe_load(path.read_text()) or {}).get("reference")
        if not ref:
            assert path.name not in WITH_REFERENCE, f"{path.name}: no reference section"
            continue
        case = _table1_case(path, ref)
        assert case in REFERENCE, f"{path.name}: which Table 1 case is its reference?"
        for k, q in enumerate(QUANTITIES):
            assert float(ref[CASE_KEYS[q]]) == REFERENCE[case][k], (path.name, q)
        seen[path.name] = case
    assert set(WITH_REFERENCE) <= set(seen), seen


def _run(tmp_path, case, ppw, fluid):
    d = table1.case_variant(case, ppw, fluid)
    yml = tmp_path / f"case{case}.yaml"
    yml.write_text(yaml.safe_dump(d))
    out = tmp_path / f"case{case}.h5"
    r = subprocess.run(
        [sys.executable, "-m", "mbs_server", "run", str(yml), "-o", str(out), "-q"],
        capture_output=True,
        text=True,
        timeout=1800,
    )
    assert r.returncode == 0, r.stderr
    vals = table1.table_values(out)
    return {q: vals[q].rel(REFERENCE[case][k]) for k, q in enumerate(QUANTITIES)}


DUMMY = {"solid_model": "dummy", "traction_correction": True}


@pytest.mark.slow
def test_case1_turning_cell_at_50_per_width(tmp_path):
    """Seen (docs/validation.md, sph-dummy, 50 per width): fx -6.2 %, fy -33 %, m -4.5 %.
    Without the traction correction the torque is 48 % low."""
    e = _run(tmp_path, 1, 50, DUMMY)
    assert abs(e["fx"]) < 0.10, e
    assert abs(e["m"]) < 0.08, e
    assert -0.50 < e["fy"] < 0.0, e  # lift towards -y, as the reference (-7.64e-4 N/m)


@pytest.mark.slow
def test_case2_fixed_cell_at_25_per_width(tmp_path):
    """Seen (sph-dummy, 25 per width): fx -17 %, fy -7 %, m -40 %."""
    e = _run(tmp_path, 2, 25, DUMMY)
    assert abs(e["fx"]) < 0.25, e
    assert abs(e["fy"]) < 0.25, e
    assert abs(e["m"]) < 0.55, e


BEST = {
    "solid_model": "dummy",
    "wall_model": "dummy",
    "traction_correction": True,
    "midpoint_torque": True,
    "p_transport": 4000.0,
}


@pytest.mark.slow
def test_case2_fixed_cell_at_25_per_width_best_variant(tmp_path):
    """The most accurate set (docs/validation.md, sph-dwc-tv). Seen at 25 per width: fx -8.7 %,
    fy -20 %, m -15 % (at 50: -2.3, -3.4, -3.5 %). With the viscous reactions at the dummies
    (sph-dw-tv4k, no midpoint torque) the torque at 25 per width is -43 %."""
    e = _run(tmp_path, 2, 25, BEST)
    assert abs(e["fx"]) < 0.14, e
    assert abs(e["fy"]) < 0.30, e
    assert abs(e["m"]) < 0.22, e
