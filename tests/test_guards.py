"""Guards (issue 20, item 5): absurd case files, option values and diverging runs end in one
named error line, never a traceback, a MemoryError or a state of 1e153 m."""

from __future__ import annotations

import subprocess
import sys
import warnings
from pathlib import Path

import h5py
import numpy as np
import pytest

from mbs_server import case_schema, case_yaml
from mbs_server.bodies import Marker, RigidBody2D
from mbs_server.case import load_case
from mbs_server.case_schema import MAX_ELEMENTS, MAX_NODES, MAX_STEPS
from mbs_server.case_yaml import parse_yaml
from mbs_server.driver import STEP_S_INITIAL, RunSummary
from mbs_server.integrator import DivergenceError, GeneralizedAlpha, runaway_bounds
from mbs_server.loads import Load, SpringDamper
from mbs_server.schema import CaseError, Key, ListOf, Map, validate
from mbs_server.system import System
from mbs_server.timefunction import TimeFunction

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "cases" / "demo_spring_disc.yaml"
PY = sys.executable


def _refused(path, *needles) -> str:
    with pytest.raises(CaseError) as ei:
        load_case(path)
    msg = str(ei.value)
    assert msg.startswith(f"{path}: "), msg
    for n in needles:
        assert n in msg, f"{n!r} not in: {msg}"
    assert "\n" not in msg, msg
    return msg


# --------------------------------------------------------------------------------------------
# case files
# --------------------------------------------------------------------------------------------


def test_an_absurd_node_count_is_a_named_error_not_a_memory_error(
    tmp_path, shipped_case, write_case
):
    c = shipped_case("demo_spring_disc")
    c["bodies"][0]["surface"]["nodes"] = 100_000_000_000
    _refused(write_case(c), "bodies[0].surface.nodes", "100000000000", f"<= {MAX_NODES}")


@pytest.mark.parametrize(
    "body, needles",
    [
        (
            {
                "type": "ancf_beam",
                "name": "beam",
                "start": [0, 0],
                "end": [1, 0],
                "E": 1e6,
                "A": 0.01,
                "I": 1e-6,
                "density": 1000,
                "elements": 1000,
                "surface": {"type": "centreline", "per_element": 1001},
            },
            ["bodies[1].surface", "1001001 surface nodes", f"limit of {MAX_NODES}"],
        ),
        (
            {
                "type": "plane_stress",
                "name": "plate",
                "E": 1e6,
                "nu": 0.3,
                "density": 1000,
                "mesh": {
                    "type": "rectangle",
                    "origin": [0, 0],
                    "size": [1, 1],
                    "nx": 1000,
                    "ny": 1000,
                },
            },
            ["bodies[1].mesh", "1000000 elements", f"limit of {MAX_ELEMENTS} per body"],
        ),
        (
            {
                "type": "plane_stress",
                "name": "plate",
                "E": 1e6,
                "nu": 0.3,
                "density": 1000,
                "mesh": {"type": "disc", "centre": [0, 0], "radius": 1, "divisions": 300},
            },
            ["bodies[1].mesh", "270000 elements", f"limit of {MAX_ELEMENTS}"],
        ),
        (
            {
                "type": "rigid",
                "name": "other",
                "mass": 1,
                "inertia": 1,
                "position": [1, 0],
                "surface": {"type": "circle", "radius": 0.1, "nodes": MAX_NODES},
            },
            ["bodies:", f"{MAX_NODES + 64} surface nodes in all", f"limit of {MAX_NODES}"],
        ),
    ],
)
def test_element_and_node_counts_are_bounded(tmp_path, body, needles, shipped_case, write_case):
    c = shipped_case("demo_spring_disc")
    c["bodies"].append(body)
    _refused(write_case(c), *needles)


def test_list_and_points_sizes_are_bounded():
    spec = Map({"p": Key("points", max_items=3), "l": Key(ListOf("int", max_items=2))})
    with pytest.raises(CaseError) as ei:
        validate(spec, {"p": [[0, 0]] * 4, "l": [1, 2, 3]})
    assert "p: 4 entries exceed the limit of 3" in str(ei.value)
    assert "l: 3 entries exceed the limit of 2" in str(ei.value)
    assert validate(spec, {"p": [[0, 0]] * 3, "l": [1, 2]})["l"] == [1, 2]
    assert case_schema._surface.variants["polyline"].keys["points"].max_items == MAX_NODES


def test_too_many_steps_is_a_named_error_at_validate(tmp_path, shipped_case, write_case):
    c = shipped_case("demo_spring_disc")
    c["time"].update(end=1e12, dt=2e-6)
    _refused(
        write_case(c),
        "time.end / time.dt = 1e12 s / 2e-6 s = 5e17 steps",
        "exceeds the limit of 1e9",
        "time.dt",
    )
    c["time"].update(end=MAX_STEPS * 1e-3, dt=1e-3)  # at the limit: valid
    assert load_case(write_case(c))["time"]["end"] == MAX_STEPS * 1e-3


@pytest.mark.parametrize(
    "text, value",
    [
        ("5e-2", 0.05),
        ("1e-3", 1e-3),
        ("1.0e-3", 1e-3),
        ("1.0e5", 1e5),
        (".5e1", 5.0),
        ("2E-3", 2e-3),
        ("1.5e+1", 15.0),
    ],
)
def test_yaml_12_floats_are_numbers(tmp_path, text, value, write_case):
    raw = DEMO.read_text().replace("end: 0.5 ", f"end: {text} ")
    case = load_case(write_case(raw))
    assert case["time"]["end"] == value and isinstance(case["time"]["end"], float)
    assert parse_yaml(f"a: {text}\nb: '{text}'\nc: 12\nd: 1_000\n") == {
        "a": value,
        "b": text,
        "c": 12,
        "d": 1000,
    }


@pytest.mark.parametrize("text", ["1e400", "-1.0e+999"])
def test_a_number_beyond_the_largest_double_is_not_finite(tmp_path, text, write_case):
    raw = DEMO.read_text().replace("end: 0.5 ", f"end: {text} ")
    _refused(write_case(raw), f"time.end: {text} is not allowed: not finite", "1.8e308")
    raw = DEMO.read_text().replace("position: [0.0, 0.0]", f"position: [{text}, 0.0]")
    _refused(write_case(raw), "bodies[0].position", text, "not finite")


def test_binary_garbage_names_the_file(tmp_path, write_case):
    p = write_case(b"name: x\n\xff\xfe\x00garbage\x89PNG")
    _refused(p, "not a text file", "byte 0xff at offset 8", "not UTF-8")
    p = write_case("name: x\nb: \x00\n", "nul.yaml")
    _refused(p, "line 2: not valid YAML", "#x0000")


def test_an_oversize_file_is_refused(tmp_path, monkeypatch, write_case):
    monkeypatch.setattr(case_yaml, "MAX_FILE_BYTES", 1000)
    p = write_case(DEMO.read_text() + "#" * 1000 + "\n")
    _refused(p, "larger than the limit")


def _bomb(levels: int, width: int = 10) -> str:
    lines = ["  l0: &a0 [" + ", ".join(["lol"] * width) + "]"]
    for i in range(1, levels):
        lines.append(f"  l{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * width) + "]")
    return DEMO.read_text().replace(
        "  model: mock-drag\n", "  model: mock-drag\n" + "\n".join(lines) + "\n"
    )


@pytest.mark.parametrize(
    "levels, needles",
    [
        (
            5,
            [
                "YAML aliases expand the document to 123551 nodes from 111 written",
                "write the values out",
            ],
        ),
        (7, ["the YAML document expands to 1.23e7 nodes", "the limit is 10000000"]),
    ],
)
def test_a_yaml_alias_bomb_is_refused(tmp_path, levels, needles, write_case):
    _refused(write_case(_bomb(levels)), *needles)


def test_modest_aliases_are_fine(tmp_path, write_case):
    raw = DEMO.read_text().replace(
        "surface: {type: circle, radius: 0.01, nodes: 64}",
        "surface: &s {type: circle, radius: 0.01, nodes: 64}",
    )
    raw = raw.replace(
        "constraints:",
        "  - {type: rigid, name: twin, mass: 0.05, inertia: 2.5e-6,"
        " position: [1.0, 0.0], surface: *s}\nconstraints:",
    )
    case = load_case(write_case(raw))
    assert case["bodies"][1]["surface"]["radius"] == 0.01


def test_recursive_aliases_and_deep_nesting_are_refused(tmp_path, write_case):
    _refused(
        write_case("name: x\nfluid: &f {model: mock-drag, self: *f}\n"),
        "line 2: a YAML alias refers to a node that contains it",
    )
    _refused(
        write_case("name: " + "[" * 20000 + "]" * 20000 + "\n"),
        "not valid YAML (nested too deeply)",
    )


def test_too_many_aliases(tmp_path, monkeypatch, write_case):
    monkeypatch.setattr(case_yaml, "MAX_ALIASES", 3)
    raw = "name: x\na: &a 1\nb: [*a, *a, *a, *a]\n"
    with pytest.raises(CaseError, match=r"case.yaml: line 3: more than 3 YAML aliases"):
        load_case(write_case(raw))


# --------------------------------------------------------------------------------------------
# the step times: memory follows the steps run
# --------------------------------------------------------------------------------------------


def test_step_times_grow_with_the_run():
    s = RunSummary()
    s.step_s = np.zeros(min(10 * MAX_STEPS, STEP_S_INITIAL))  # what the driver allocates
    assert len(s.step_s) == STEP_S_INITIAL
    for n in range(1, 3001):
        s.add_step(n, 1e-3 * (n % 7))
    s.steps = 3000
    assert 3000 <= len(s.step_s) <= 4 * STEP_S_INITIAL
    assert s.step_s[2999] == pytest.approx(1e-3 * (3000 % 7))
    assert s.step_median_s == pytest.approx(np.median(1e-3 * (np.arange(1, 3001) % 7)))


# --------------------------------------------------------------------------------------------
# a diverging state, named at the step it leaves its bounds
# --------------------------------------------------------------------------------------------


def _repelled_disc(k=-1e4, m=1.0):
    """A disc pushed away from the ground point by a negative spring: x grows like
    exp(t sqrt(-k / m)), a real static divergence."""
    s = System()
    body = s.add(RigidBody2D("disc", m, 1.0, q0=(0.01, 0.0, 0.0), v0=(0.0, 0.0, 0.0)))
    s.add(SpringDamper(Marker(body, np.zeros(2)), Marker(None, np.zeros(2)), k, 0.0, 0.0))
    s.assemble()
    return s


def test_a_runaway_state_is_named_at_its_step_and_the_last_good_state_kept():
    s = _repelled_disc()
    it = GeneralizedAlpha(s)
    it.bounds = runaway_bounds(s, length=0.01, speed=1.0, angle=2 * np.pi, rate=1.0)
    it.initialize()
    last = None
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no RuntimeWarning reaches the user
        with pytest.raises(DivergenceError) as ei:
            for _ in range(10_000):
                last = it.step(1e-3)
    msg = str(ei.value)
    assert f"step {it.steps + 1} at t = " in msg and "body 'disc'" in msg, msg
    assert "runs away" in msg and "10^6 times the case's scales" in msg, msg
    assert " x = " in msg or "velocity of x" in msg, msg
    assert it.state is last and np.all(np.abs(last.q) <= it.bounds.q)
    assert 50 < it.steps < 500  # at the bound (1e4 m from 0.01 m), far from an overflow


@pytest.mark.slow
def test_a_non_finite_state_is_named_without_bounds():
    s = _repelled_disc()
    it = GeneralizedAlpha(s)
    it.initialize()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(
            DivergenceError,
            match=r"step \d+ at t = .*: the (state is|forces "
            r"are) not finite: body 'disc' (velocity of )?x( force)? = "
            r"(inf|-inf|nan)",
        ):
            for _ in range(100_000):
                it.step(1e-3)
    assert np.all(np.isfinite(it.state.q))


def test_non_finite_forces_are_named():
    s = System()
    body = s.add(RigidBody2D("disc", 1.0, 1.0, q0=(0.0, 0.0, 0.0)))
    load = s.add(Load(Marker(body, np.zeros(2)), (TimeFunction(0.0), TimeFunction(1.0))))
    s.assemble()
    it = GeneralizedAlpha(s)
    it.initialize()
    load.force = (TimeFunction(0.0), TimeFunction(float("nan")))
    with pytest.raises(
        DivergenceError,
        match=r"step 1 at t = 1.0+e-03 s: the forces are not "
        r"finite: body 'disc' [xy] force = nan \(Newton iteration 1",
    ):
        it.step(1e-3)
    assert it.steps == 0 and it.state.t == 0.0
    with pytest.raises(
        DivergenceError,
        match="the initial state at t = 0.0+e.00 s: the forces are not finite: body 'disc'",
    ):
        it.initialize()


def _light_disc(shipped_case, write_case, **output) -> Path:
    """The demo disc made 500 times lighter with the explicit (lagged) drag: c P dt / m = 6.3
    > 2, the added-damping instability of weak coupling, growing ~5x per step."""
    c = shipped_case("demo_spring_disc")
    c["bodies"][0].update(mass=1e-4, inertia=5e-9)
    c["time"]["end"] = 0.5
    c["solver"]["coupling"] = "explicit"
    c["fluid"]["c"] = 10.0
    c["output"] = {"snapshot_interval": 0.0, **output}
    return write_case(c, "light.yaml")


@pytest.mark.slow
@pytest.mark.e2e
@pytest.mark.parametrize("every", [1, 7])
def test_a_diverging_run_fails_in_one_line_with_the_file_at_the_last_good_step(
    tmp_path, every, shipped_case, write_case
):
    out = tmp_path / "light.h5"
    case = _light_disc(shipped_case, write_case, every=every)
    r = subprocess.run(
        [PY, "-m", "mbs_server", "run", str(case), "-o", str(out), "-q"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 1, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.startswith("mbs-server")]
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith("mbs-server: error: SOLVER_FAILURE: step "), lines[0]
    assert "body 'disc'" in lines[0] and "runs away" in lines[0], lines[0]
    assert "Warning" not in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert "singular" not in r.stderr, r.stderr
    failed = int(lines[0].split("step ")[1].split()[0])
    with h5py.File(out, "r") as f:
        steps, q = f["step"][:], f["bodies/disc/q"][:]
    assert steps[-1] == failed - 1  # the last good step, recorded even between every-th
    assert np.all(np.isfinite(q)) and np.max(np.abs(q[:, 0])) < 1e6
    assert failed < 100  # named as it runs away, not hundreds of steps later


@pytest.mark.slow
@pytest.mark.e2e
def test_a_worker_step_giving_too_many_steps_is_named(tmp_path, shipped_case, write_case):
    """time.dt auto: the step count is known after READY; checked there, before any array."""
    c = shipped_case("demo_spring_disc")
    c["time"]["dt"] = "auto"
    c["fluid"]["dt"] = 1e-12
    c["output"] = {"snapshot_interval": 0.0}
    r = subprocess.run(
        [PY, "-m", "mbs_server", "run", str(write_case(c)), "-o", str(tmp_path / "x.h5"), "-q"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 1, r.stderr
    line = [ln for ln in r.stderr.splitlines() if ln.startswith("mbs-server")][-1]
    assert (
        "BAD_SETUP: time.end / READY.dt = 0.5 s / 1e-12 s = 5e11 steps exceeds the "
        "limit of 1e9" in line
    ), line
    assert "Traceback" not in r.stderr, r.stderr


# --------------------------------------------------------------------------------------------
# command-line options
# --------------------------------------------------------------------------------------------


def _cli(*argv, timeout=60):
    return subprocess.run([PY, *argv], capture_output=True, text=True, timeout=timeout)


def _usage_error(r, *needles):
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert "Traceback" not in r.stderr, r.stderr
    for n in needles:
        assert n in r.stderr, f"{n!r} not in: {r.stderr}"


WORKERS = [
    ("sph_client", "--connect"),
    ("lbm_worker", "--connect"),
    ("protocol.mock_worker", "--connect"),
]


@pytest.mark.e2e
@pytest.mark.parametrize("prog, _", WORKERS)
@pytest.mark.parametrize(
    "opt, value, needle",
    [
        ("--heartbeat-ms", "1", "10<=x<=60000"),
        ("--heartbeat-ms", "100000", "10<=x<=60000"),
        ("--timeout-ms", "5", "10<=x<="),
        ("--timeout-ms", "99999999999", "10<=x<=2147483647"),
    ],
)
def test_worker_liveness_options_are_bounded_by_the_protocol(prog, _, opt, value, needle):
    r = _cli("-m", prog, opt, value, "--connect", "127.0.0.1:1", "--connect-timeout", "0.2")
    _usage_error(r, opt, needle)


@pytest.mark.e2e
@pytest.mark.parametrize("prog, opt", WORKERS)
@pytest.mark.parametrize(
    "value, needles",
    [
        ("5555", ["'5555' is a bare port", "127.0.0.1:5555"]),
        ("udp://x:1", ["only tcp"]),
        ("host:99999999", ["invalid port"]),
        ("tcp://*:5555", ["'*' is only valid for --bind"]),
    ],
)
def test_worker_addresses_are_usage_errors(prog, opt, value, needles):
    _usage_error(_cli("-m", prog, opt, value, "--connect-timeout", "0.2"), opt, *needles)


@pytest.mark.slow
@pytest.mark.e2e
@pytest.mark.parametrize(
    "argv, needles",
    [
        (
            ["--bind", "5555"],
            ["--bind", "'5555' is a bare port", "tcp://127.0.0.1:5555", "tcp://*:5555"],
        ),
        (["--bind", "udp://x:1"], ["--bind", "only tcp"]),
        (["--heartbeat-ms", "100000"], ["--heartbeat-ms", "10<=x<=60000"]),
        (["--timeout-ms", "99999999999"], ["--timeout-ms", "2147483647"]),
    ],
)
def test_server_options_are_usage_errors(tmp_path, argv, needles):
    r = _cli(
        "-m", "mbs_server", "run", str(DEMO), "-o", str(tmp_path / "x.h5"), *argv, "--wait", "1"
    )
    _usage_error(r, *needles)
    assert "listening" not in r.stderr and not (tmp_path / "x.h5").exists()
