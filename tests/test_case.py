"""Case files: validation names the field, the value and what is allowed; docs stay in sync."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from mbs_server.case import CASE, build_system, load_case
from mbs_server.schema import CaseError, to_markdown

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "cases" / "demo_spring_disc.yaml"


def _write(tmp_path, data) -> Path:
    p = tmp_path / "case.yaml"
    p.write_text(yaml.safe_dump(data) if not isinstance(data, str) else data)
    return p


def _demo() -> dict:
    return yaml.safe_load(DEMO.read_text())


def test_every_shipped_case_is_valid():
    for p in sorted((ROOT / "cases").glob("*.yaml")) + [ROOT / "mbs_server/cases/conformance.yaml"]:
        case = load_case(p)
        assert build_system(case).n_q > 0


def test_defaults_are_filled():
    case = load_case(DEMO)
    assert case["solver"]["formulation"] == "index3"
    assert case["output"]["every"] == 1
    assert case["constraints"][0]["type"] == "lock"


@pytest.mark.parametrize("edit, needles", [
    (lambda c: c["bodies"][0].update(mass=-1.0), ["bodies[0].mass", "-1.0", "> 0", "kg/m"]),
    (lambda c: c["bodies"][0].update(mas=1.0), ["bodies[0].mas", "unknown key", "mass"]),
    (lambda c: c["time"].pop("end"), ["time.end", "missing", "s"]),
    (lambda c: c["time"].update(dt="soon"), ["time.dt", "'soon'", "'auto'"]),
    (lambda c: c["solver"].update(coupling="magic"), ["solver.coupling", "explicit"]),
    (lambda c: c["constraints"][0].update(body="wheel"), ["constraints[0].body", "'wheel'",
                                                          "disc"]),
    (lambda c: c["constraints"][0].update(coordinate="z"), ["constraints[0].coordinate",
                                                            "theta"]),
    (lambda c: c["bodies"][0].update(type="elastic"), ["bodies[0].type", "rigid"]),
    (lambda c: c["bodies"][0].update(position=[1.0]), ["bodies[0].position", "[x, y]"]),
    (lambda c: c["fluid"].pop("model"), ["fluid.model", "missing"]),
    (lambda c: c.update(bodies=[]), ["bodies", "at least 1"]),
])
def test_bad_values_name_field_value_and_allowed(tmp_path, edit, needles):
    c = _demo()
    edit(c)
    with pytest.raises(CaseError) as ei:
        load_case(_write(tmp_path, c))
    msg = str(ei.value)
    for n in needles:
        assert n in msg, f"{n!r} not in: {msg}"


def test_several_problems_are_all_reported(tmp_path):
    c = _demo()
    c["bodies"][0]["mass"] = 0
    c["time"]["end"] = -1
    with pytest.raises(CaseError, match="2 problems") as ei:
        load_case(_write(tmp_path, c))
    assert "bodies[0].mass" in str(ei.value) and "time.end" in str(ei.value)


def test_bad_yaml_names_the_line(tmp_path):
    with pytest.raises(CaseError, match="line 2: not valid YAML"):
        load_case(_write(tmp_path, "name: x\ntime: : :\nbodies: []\n"))


def test_missing_file(tmp_path):
    with pytest.raises(CaseError, match="cannot read"):
        load_case(tmp_path / "nope.yaml")


def test_mass_from_density_of_a_circle(tmp_path):
    c = _demo()
    b = c["bodies"][0]
    del b["mass"], b["inertia"]
    b["density"] = 1000.0
    s = build_system(load_case(_write(tmp_path, c)))
    r = b["surface"]["radius"]
    import numpy as np

    assert s.bodies[0].mass == pytest.approx(1000 * np.pi * r**2)
    assert s.bodies[0].inertia == pytest.approx(0.5 * s.bodies[0].mass * r**2)


def test_cli_validate_gives_one_line_and_status_2(tmp_path):
    c = _demo()
    c["bodies"][0]["mass"] = "heavy"
    r = subprocess.run([sys.executable, "-m", "mbs_server", "validate",
                        str(_write(tmp_path, c))], capture_output=True, text=True)
    assert r.returncode == 2
    assert "Traceback" not in r.stderr
    assert r.stderr.count("\n") == 1 and "bodies[0].mass: 'heavy'" in r.stderr
    ok = subprocess.run([sys.executable, "-m", "mbs_server", "validate", str(DEMO)],
                        capture_output=True, text=True)
    assert ok.returncode == 0 and "valid" in ok.stdout


def test_schema_doc_is_up_to_date():
    doc = (ROOT / "docs" / "case-schema.md").read_text()
    assert doc == to_markdown(CASE, "Case file schema") + "\n", (
        "docs/case-schema.md is stale: run python -m mbs_server.case --write")
