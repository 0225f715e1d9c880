"""Case files: validation names the field, the value and what is allowed; docs stay in sync."""

from __future__ import annotations

import subprocess
import sys
from importlib.resources import as_file
from pathlib import Path

import pytest
import yaml

from mbs_server.case import load_case, packaged_case, schema_markdown
from mbs_server.case_build import build_system
from mbs_server.case_fluid import check_fluid, fluid_models
from mbs_server.case_schema import CASE
from mbs_server.schema import CaseError, to_markdown

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "cases" / "demo_spring_disc.yaml"


def test_every_shipped_case_is_valid():
    for p in sorted((ROOT / "cases").glob("*.yaml")):
        case = load_case(p)
        assert build_system(case).n_q > 0
    with as_file(packaged_case("conformance.yaml")) as p:  # the one inside the package
        assert build_system(load_case(p)).n_q > 0


def test_defaults_are_filled():
    case = load_case(DEMO)
    assert case["solver"]["formulation"] == "index3"
    assert case["output"]["every"] == 1
    assert case["constraints"][0]["type"] == "lock"


@pytest.mark.parametrize(
    "edit, needles",
    [
        (lambda c: c["bodies"][0].update(mass=-1.0), ["bodies[0].mass", "-1.0", "> 0", "kg/m"]),
        (lambda c: c["bodies"][0].update(mas=1.0), ["bodies[0].mas", "unknown key", "mass"]),
        (lambda c: c["time"].pop("end"), ["time.end", "missing", "s"]),
        (lambda c: c["time"].update(dt="soon"), ["time.dt", "'soon'", "'auto'"]),
        (lambda c: c["solver"].update(coupling="magic"), ["solver.coupling", "explicit"]),
        (
            lambda c: c["constraints"][0].update(body="wheel"),
            ["constraints[0].body", "'wheel'", "disc"],
        ),
        (
            lambda c: c["constraints"][0].update(coordinate="z"),
            ["constraints[0].coordinate", "theta"],
        ),
        (lambda c: c["bodies"][0].update(type="elastic"), ["bodies[0].type", "rigid"]),
        (lambda c: c["bodies"][0].update(position=[1.0]), ["bodies[0].position", "[x, y]"]),
        (lambda c: c["fluid"].pop("model"), ["fluid.model", "missing"]),
        (lambda c: c.update(bodies=[]), ["bodies", "at least 1"]),
    ],
)
def test_bad_values_name_field_value_and_allowed(tmp_path, edit, needles, shipped_case, write_case):
    c = shipped_case("demo_spring_disc")
    edit(c)
    with pytest.raises(CaseError) as ei:
        load_case(write_case(c))
    msg = str(ei.value)
    for n in needles:
        assert n in msg, f"{n!r} not in: {msg}"


def test_several_problems_are_all_reported(tmp_path, shipped_case, write_case):
    c = shipped_case("demo_spring_disc")
    c["bodies"][0]["mass"] = 0
    c["time"]["end"] = -1
    with pytest.raises(CaseError, match="2 problems") as ei:
        load_case(write_case(c))
    assert "bodies[0].mass" in str(ei.value) and "time.end" in str(ei.value)


def test_bad_yaml_names_the_line(tmp_path, write_case):
    with pytest.raises(CaseError, match="line 2: not valid YAML"):
        load_case(write_case("name: x\ntime: : :\nbodies: []\n"))


def test_missing_file(tmp_path):
    with pytest.raises(CaseError, match="cannot read"):
        load_case(tmp_path / "nope.yaml")


def test_mass_from_density_of_a_circle(tmp_path, shipped_case, write_case):
    c = shipped_case("demo_spring_disc")
    b = c["bodies"][0]
    del b["mass"], b["inertia"]
    b["density"] = 1000.0
    s = build_system(load_case(write_case(c)))
    r = b["surface"]["radius"]
    import numpy as np

    assert s.bodies[0].mass == pytest.approx(1000 * np.pi * r**2)
    assert s.bodies[0].inertia == pytest.approx(0.5 * s.bodies[0].mass * r**2)


@pytest.mark.slow
@pytest.mark.e2e
def test_cli_validate_gives_one_line_and_status_2(tmp_path, shipped_case, write_case):
    c = shipped_case("demo_spring_disc")
    c["bodies"][0]["mass"] = "heavy"
    r = subprocess.run(
        [sys.executable, "-m", "mbs_server", "validate", str(write_case(c))],
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2
    assert "Traceback" not in r.stderr
    assert r.stderr.count("\n") == 1 and "bodies[0].mass: 'heavy'" in r.stderr
    ok = subprocess.run(
        [sys.executable, "-m", "mbs_server", "validate", str(DEMO)], capture_output=True, text=True
    )
    assert ok.returncode == 0 and "valid" in ok.stdout


def test_schema_doc_is_up_to_date():
    """docs/case-schema.md is the generator's output: the case schema, then one table per
    installed fluid model from its SCHEMA (so a key added to a SCHEMA shows up there)."""
    doc = (ROOT / "docs" / "case-schema.md").read_text()
    assert doc == schema_markdown(), (
        "docs/case-schema.md is stale: run python -m mbs_server.case --write"
    )
    assert doc.startswith(to_markdown(CASE, "Case file schema"))
    for name, ep in fluid_models().items():
        assert f"## `fluid (model: {name})`" in doc
        for key in ep.load().SCHEMA:
            assert f"| `{key}` |" in doc.split(f"## `fluid (model: {name})`")[1], (name, key)
    assert "## `reference`" in doc


def test_the_three_fluid_models_are_installed():
    assert {"sph", "lbm", "mock-drag"} <= set(fluid_models()), (
        "entry points fsi_cosim.fluid_models missing: pip install -e . --no-deps"
    )


SPH = ROOT / "cases" / "demo_cell_channel.yaml"
LBM = ROOT / "cases" / "lbm_case2_fixed_cell.yaml"


def _fluid_case(path, edit) -> dict:
    c = yaml.safe_load(path.read_text())
    edit(c["fluid"])
    return c


@pytest.mark.parametrize(
    "case, edit, expected",
    [
        (SPH, lambda f: f.update(dx=-2e-6), "fluid.dx: -2e-06 is not allowed: a number > 0 (m)"),
        (
            SPH,
            lambda f: f.update(wall_model="foo"),
            "fluid.wall_model: 'foo' is not allowed: 'force_field' or 'dummy'",
        ),
        (
            SPH,
            lambda f: f.update(wal_model="dummy"),
            "fluid.wal_model: unknown key (did you mean 'wall_model'?); allowed: ",
        ),
        (
            SPH,
            lambda f: f["domain"].update(periodc=[True, False]),
            "fluid.domain.periodc: unknown "
            "key (did you mean 'periodic'?); allowed: hi, lo, periodic",
        ),
        (
            SPH,
            lambda f: f["domain"].update(periodic=[1, 0]),
            "fluid.domain.periodic: [1, 0] is not allowed: [bool, bool]",
        ),
        (
            SPH,
            lambda f: f.update(force_field={"k": -1.0}),
            "fluid.force_field.k: -1.0 is not allowed: a number >= 0 (N/m^2)",
        ),
        (
            SPH,
            lambda f: f["walls"][1]["points"].__setitem__(1, [1.0, "x"]),
            "fluid.walls[1].points[1]: [1.0, 'x'] is not allowed: [x, y] (m)",
        ),
        (SPH, lambda f: f["walls"][1].update(colour="red"), "fluid.walls[1].colour: unknown key"),
        (SPH, lambda f: f.pop("dx"), "fluid.dx: missing (lattice spacing, m)"),
        (LBM, lambda f: f.update(dx=-2e-6), "fluid.dx: -2e-06 is not allowed: a number > 0 (m)"),
        (
            LBM,
            lambda f: f.update(h_over_dx=1.5),
            "fluid.h_over_dx: unknown key (belongs to the sph model",
        ),
        (LBM, lambda f: f.update(v_ref=100.0), "fluid.v_ref: 100.0 m/s is not allowed: with dx"),
        (DEMO, lambda f: f.update(c=-1), "fluid.c: -1 is not allowed: a number >= 0 (N s/m^3)"),
        (DEMO, lambda f: f.update(cc=1), "fluid.cc: unknown key (did you mean 'c'?)"),
    ],
)
def test_fluid_section_is_checked_by_the_installed_model(
    tmp_path, case, edit, expected, write_case
):
    with pytest.raises(CaseError) as ei:
        load_case(write_case(_fluid_case(case, edit)))
    msg = str(ei.value)
    assert msg.startswith(f"{tmp_path / 'case.yaml'}: {expected}"), msg
    assert "SETUP" not in msg and "\n" not in msg


def test_fluid_check_can_be_left_to_the_worker(tmp_path, write_case):
    c = _fluid_case(SPH, lambda f: f.update(dx=-2e-6))
    assert load_case(write_case(c), check_fluid_section=False)["fluid"]["dx"] == -2e-6


def test_a_fluid_model_not_installed_here_is_a_warning(tmp_path, shipped_case, write_case):
    c = shipped_case("demo_spring_disc")
    c["fluid"] = {"model": "lattice-gas", "anything": 1}
    case = load_case(write_case(c))
    [w] = case["_warnings"]
    assert "fluid.model: 'lattice-gas' is not installed here" in w
    assert "checked only by the worker" in w and "lbm, mock-drag, sph" in w
    assert "did you mean 'mock-drag'" in check_fluid({"model": "mock-drga"})
    assert load_case(DEMO)["_warnings"] == []


def test_mock_drag_schema_lists_the_keys_its_parse_accepts():
    from protocol import mock_worker
    from protocol.errors import SetupError

    with pytest.raises(SetupError) as ei:
        mock_worker.parse({"model": "mock-drag", "nope": 1})
    known = ei.value.message.split("(known: ")[1].rstrip(")").split(", ")
    assert sorted(known) == sorted(mock_worker.SCHEMA)
    assert mock_worker.parse({"model": "mock-drag", "c": 2})["c"] == 2.0


REF = {
    "source": "Schoergenhumer et al. 2013, Table 1",
    "body": "disc",
    "fx": 1.5e-3,
    "torque": -2e-9,
}


def test_reference_is_validated_and_stored(tmp_path, shipped_case, write_case):
    c = shipped_case("demo_spring_disc")
    c["reference"] = dict(REF)
    case = load_case(write_case(c))
    assert case["reference"] == {**REF, "fy": None}
    assert "reference:" in case["_text"]
    assert load_case(DEMO)["reference"] is None


@pytest.mark.parametrize(
    "ref, needles",
    [
        ({**REF, "fz": 1.0}, ["reference.fz", "unknown key", "fx, fy, torque"]),
        ({**REF, "body": "wheel"}, ["reference.body", "'wheel' is not a body", "disc"]),
        ({"source": "x", "body": "disc"}, ["reference", "at least one of fx, fy, torque"]),
        ({k: v for k, v in REF.items() if k != "source"}, ["reference.source", "missing"]),
        ({k: v for k, v in REF.items() if k != "body"}, ["reference.body", "missing"]),
        ({**REF, "fx": "big"}, ["reference.fx", "'big'", "a finite number", "N/m"]),
        ("Table 1", ["reference", "expected a map"]),
    ],
)
def test_bad_reference_is_named(tmp_path, ref, needles, shipped_case, write_case):
    c = shipped_case("demo_spring_disc")
    c["reference"] = ref
    with pytest.raises(CaseError) as ei:
        load_case(write_case(c))
    for n in needles:
        assert n in str(ei.value), f"{n!r} not in: {ei.value}"
