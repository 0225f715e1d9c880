"""Mock server: drives any worker through a scripted run with prescribed surface motion.

The surface is a closed circle of ``nodes`` nodes and radius ``R`` translating with velocity
``V`` and turning at ``omega`` about its centre:

    x_i(t) = c0 + V t + R (cos(phi_i + omega t), sin(phi_i + omega t))
    v_i(t) = V + omega e_z x (x_i - c(t))

Every reply is checked by the server role (types, sequence numbers, shapes, finiteness, the
linearisation's structure). When the fluid is the mock worker's analytic drag, the forces are
also compared with the exact law, node by node, and the total with the closed form
``c * P * (U - V)`` (P: polygon perimeter; the rotational part cancels on a regular polygon).

Run ``python -m protocol.mock_server --embedded`` for a self-contained two-process run.
"""

from __future__ import annotations

import logging
import shlex
import subprocess
import sys
import time
from dataclasses import dataclass, field

import click
import numpy as np
import yaml

from .cli_options import link_keys, security_options
from .errors import CosimError, Interrupted
from .mock_worker import MOCK_MODEL, drag_forces, parse_mock_fluid
from .process import (
    EXIT_OK,
    accept_with_child,
    die,
    interrupts_raise,
    reap_worker,
    with_child_status,
)
from .schema import DEFAULT_ENDPOINT, DEFAULT_HEARTBEAT_MS, DEFAULT_TIMEOUT_MS, ErrorCode
from .server_session import ServerSession
from .session import DEFAULT_SERVER_CAPABILITIES, KNOWN_CAPABILITIES
from .transport import ServerSocket

log = logging.getLogger("fsic.mock_server")


class CheckFailed(CosimError):
    """A reply was well formed but its content is wrong."""

    code = ErrorCode.BAD_FIELD


@dataclass
class Script:
    """The prescribed run. Lengths in m, velocities in m/s, times in s, omega in rad/s."""

    nodes: int = 64
    steps: int = 50
    dt: float = 1e-3
    radius: float = 1e-3
    center: tuple = (0.0, 0.0)
    velocity: tuple = (0.05, -0.02)
    omega: float = 3.0
    fluid: dict = field(
        default_factory=lambda: {"model": MOCK_MODEL, "U": [0.2, 0.0], "c": 2.5, "dt": 1e-3}
    )
    linearization: bool = False
    snapshot_every: int = 0
    checkpoint_at: int = 0
    #: STEPs per step where the worker negotiated 'rollback' (SPEC 21): the first ones with
    #: the surface displaced by a quarter step of its motion, the last (a redo) with the
    #: scripted state, whose forces are checked
    subiterations: int = 1

    def segments(self) -> np.ndarray:
        i = np.arange(self.nodes, dtype=np.int32)
        return np.stack([i, (i + 1) % self.nodes], axis=1)

    def state(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        phi = 2 * np.pi * np.arange(self.nodes) / self.nodes + self.omega * t
        c = np.asarray(self.center) + np.asarray(self.velocity) * t
        r = self.radius * np.stack([np.cos(phi), np.sin(phi)], axis=1)
        x = c[None, :] + r
        v = np.asarray(self.velocity)[None, :] + self.omega * np.stack([-r[:, 1], r[:, 0]], 1)
        return x, v


@dataclass
class Report:
    steps: int = 0
    nodes: int = 0
    snapshots: int = 0
    checkpoints: int = 0
    max_force_error: float | None = None  # N (per unit depth), vs the analytic mock fluid
    total_force: list | None = None
    round_trip_us: list = field(default_factory=list)
    worker: str = ""

    def summary(self) -> str:
        rt = np.median(self.round_trip_us) if self.round_trip_us else float("nan")
        s = (
            f"{self.steps} steps with worker '{self.worker}', {self.nodes} surface nodes, "
            f"all replies valid; median STEP->FORCES round trip {rt:.0f} us"
        )
        if self.snapshots or self.checkpoints:
            s += f"; {self.snapshots} snapshots, {self.checkpoints} checkpoints"
        if self.max_force_error is not None:
            s += (
                f"; analytic drag: max nodal error {self.max_force_error:.2e} N/m, "
                f"total force [{self.total_force[0]:.6e}, {self.total_force[1]:.6e}] N/m"
            )
        return s


def drive(
    session: ServerSession,
    script: Script,
    *,
    ready_timeout_s: float | None = None,
    on_ready=None,
) -> Report:
    """Run ``script`` on an accepted session; raise CosimError on the first bad reply.
    ``on_ready()`` is called once READY is in, before the first STEP."""
    rep = Report(nodes=script.nodes, worker=session.hello["name"])
    x0, v0 = script.state(0.0)
    fields = {
        "dim": 2,
        "t0": 0.0,
        "dt": script.dt,
        "substeps": 1,
        "fluid": script.fluid,
        "surfaces": [{"name": "disc", "body": "disc", "closed": True}],
    }
    arrays = {
        "x": x0,
        "v": v0,
        "node_offsets": np.array([0, script.nodes], np.int64),
        "segments": script.segments(),
    }
    ready = session.setup(fields, arrays, timeout_s=ready_timeout_s)
    if on_ready is not None:
        on_ready()
    dt = ready["dt"] if ready["dt"] > 0 else script.dt
    analytic = script.fluid.get("model") == MOCK_MODEL
    lin = script.linearization and "linearization" in session.capabilities
    seg = script.segments()
    redos = script.subiterations - 1 if "rollback" in session.capabilities else 0
    for n in range(1, script.steps + 1):
        t = n * dt
        x, v = script.state(t)
        t0 = time.perf_counter()
        for k in range(1, redos + 1):  # trial states of the step, redone below
            xk, vk = script.state(t - 0.25 * dt)
            session.step(n, t, dt, xk, vk, linearization=lin, redo=k > 1)
        msg = session.step(n, t, dt, x, v, linearization=lin, redo=redos > 0)
        rep.round_trip_us.append((time.perf_counter() - t0) * 1e6)
        if analytic:
            _check_drag(msg, x, v, seg, script, rep, lin)
        rep.steps = n
        if (
            script.snapshot_every
            and n % script.snapshot_every == 0
            and "snapshot" in session.capabilities
        ):
            snap = session.snapshot(rep.snapshots, n, t, inline=True)
            if snap["index"] != rep.snapshots:
                raise CheckFailed(f"SNAPSHOT_DATA index {snap['index']} != {rep.snapshots}")
            rep.snapshots += 1
        if (
            script.checkpoint_at
            and n == script.checkpoint_at
            and "checkpoint" in session.capabilities
        ):
            ck = session.checkpoint(rep.checkpoints, n, t)
            if not ck["ref"]:
                raise CheckFailed("CHECKPOINT_DONE has an empty 'ref'")
            rep.checkpoints += 1
    return rep


def _check_drag(msg, x, v, seg, script: Script, rep: Report, lin: bool) -> None:
    p = parse_mock_fluid(script.fluid)
    U, c = p["U"], p["c"]
    f_ref, diag = drag_forces(x, v, seg, U, c)
    err = float(np.max(np.abs(msg["f"] - f_ref)))
    scale = float(np.max(np.abs(f_ref))) or 1.0
    if err > 1e-12 * scale:
        raise CheckFailed(
            f"FORCES 'f' at step {msg['step']} differs from the analytic drag by {err:.3e} N/m"
        )
    perimeter = np.sum(np.linalg.norm(x[seg[:, 1]] - x[seg[:, 0]], axis=1))
    total_ref = c * perimeter * (U - np.asarray(script.velocity))
    total = msg["f"].sum(axis=0)
    if np.max(np.abs(total - total_ref)) > 1e-10 * (np.max(np.abs(total_ref)) or 1.0):
        raise CheckFailed(f"total force {total} at step {msg['step']} != c P (U - V) = {total_ref}")
    if lin:
        blocks = np.zeros((len(x), 2, 2))
        np.add.at(
            blocks,
            msg["dfdv_rows"],
            np.asarray(msg["dfdv"])
            * (np.asarray(msg["dfdv_rows"]) == np.asarray(msg["dfdv_cols"]))[:, None, None],
        )
        ref = diag[:, None, None] * np.eye(2)
        if np.max(np.abs(blocks - ref)) > 1e-12 * (np.max(np.abs(ref)) or 1.0):
            raise CheckFailed(f"FORCES 'dfdv' at step {msg['step']} is not -c l_i I")
    rep.max_force_error = max(err, rep.max_force_error or 0.0)
    rep.total_force = total.tolist()


def spawn_worker(cmd: str | None, endpoint: str) -> subprocess.Popen:
    """Start a local worker connecting to ``endpoint`` ({endpoint} in ``cmd`` is replaced)."""
    if cmd is None:
        argv = [sys.executable, "-m", "protocol.mock_worker", "--connect", endpoint]
    else:
        argv = shlex.split(cmd.replace("{endpoint}", endpoint))
    return subprocess.Popen(argv)


def load_fluid(path: str | None) -> dict | None:
    if path is None:
        return None
    with open(path) as fh:
        data = yaml.safe_load(fh)
    if not isinstance(data, dict):
        raise click.BadParameter(f"{path} must hold a YAML map (the SETUP fluid)")
    return data


@click.command(context_settings={"help_option_names": ["-h", "--help"]})
@click.option(
    "--bind",
    default=None,
    help=f"endpoint to bind [default: {DEFAULT_ENDPOINT}, or a free loopback port with --embedded]",
)
@click.option("--embedded", is_flag=True, help="start a local worker on loopback")
@click.option(
    "--worker-cmd",
    default=None,
    help="worker command for --embedded; {endpoint} is replaced "
    "[default: python -m protocol.mock_worker]",
)
@click.option("--steps", default=50, show_default=True, type=click.IntRange(1))
@click.option("--nodes", default=64, show_default=True, type=click.IntRange(3))
@click.option(
    "--dt",
    default=1e-3,
    show_default=True,
    type=click.FloatRange(0, min_open=True),
    help="coupling step, s",
)
@click.option(
    "--fluid",
    "fluid_file",
    type=click.Path(exists=True, dir_okay=False),
    help="YAML file with the SETUP fluid map [default: the mock drag fluid]",
)
@click.option("--linearization", is_flag=True, help="ask for dfdv with every STEP")
@click.option("--snapshot-every", default=0, type=click.IntRange(0), help="steps; 0: none")
@click.option("--checkpoint-at", default=0, type=click.IntRange(0), help="step; 0: none")
@click.option(
    "--subiterations",
    default=1,
    show_default=True,
    type=click.IntRange(1),
    help="STEPs per step (all but the first redos) with a worker that offers 'rollback'",
)
@click.option(
    "--wait",
    "wait_s",
    default=60.0,
    show_default=True,
    type=click.FloatRange(0, min_open=True),
    help="seconds to wait for a worker",
)
@click.option("--heartbeat-ms", default=DEFAULT_HEARTBEAT_MS, show_default=True, type=int)
@click.option("--timeout-ms", default=DEFAULT_TIMEOUT_MS, show_default=True, type=int)
@security_options(bind=True)
@click.option("-q", "--quiet", is_flag=True)
def main(
    bind,
    embedded,
    worker_cmd,
    steps,
    nodes,
    dt,
    fluid_file,
    linearization,
    snapshot_every,
    checkpoint_at,
    subiterations,
    wait_s,
    heartbeat_ms,
    timeout_ms,
    keys_dir,
    insecure,
    quiet,
):
    """Mock MBS server: scripted prescribed surface motion, every reply checked."""
    logging.basicConfig(level=logging.WARNING, format="%(name)s: %(message)s")
    script = Script(
        nodes=nodes,
        steps=steps,
        dt=dt,
        linearization=linearization,
        snapshot_every=snapshot_every,
        checkpoint_at=checkpoint_at,
        subiterations=subiterations,
    )
    fluid = load_fluid(fluid_file)
    if fluid is not None:
        script.fluid = fluid
    if bind is None:
        bind = "tcp://127.0.0.1:*" if embedded else DEFAULT_ENDPOINT
    keys = link_keys("mock-server", bind, keys_dir, insecure, bind=True)
    try:
        sock = ServerSocket(bind, heartbeat_ms=heartbeat_ms, timeout_ms=timeout_ms, curve=keys)
    except (OSError, ValueError) as exc:
        raise SystemExit(die("mock-server", exc)) from None
    if not quiet:
        click.echo(f"mock-server: listening on {sock.endpoint}", err=True)
    caps = KNOWN_CAPABILITIES if subiterations > 1 else DEFAULT_SERVER_CAPABILITIES
    session = ServerSession(
        sock,
        name="fsi-cosim mock-server",
        capabilities=caps,
        heartbeat_ms=heartbeat_ms,
        timeout_ms=timeout_ms,
    )
    child = spawn_worker(worker_cmd, sock.endpoint) if embedded else None
    status = EXIT_OK
    try:
        with interrupts_raise():
            accept_with_child(session, child, wait_s)
            said = None if quiet else lambda: click.echo("mock-server: stepping", err=True)
            rep = drive(session, script, on_ready=said)
            session.bye("run complete")
        if not quiet:
            click.echo(f"mock-server: {rep.summary()}", err=True)
    except (CosimError, KeyboardInterrupt) as exc:
        if session.chan is not None and not session.chan.closed:
            session.fail(exc if isinstance(exc, CosimError) else Interrupted("keyboard"))
        status = die(
            "mock-server", with_child_status(exc, child) if isinstance(exc, CosimError) else exc
        )
    except Exception as exc:  # a bug here: tell the worker, then one line (and the trace)
        err = CosimError(f"{type(exc).__name__}: {exc}", ErrorCode.INTERNAL)
        if session.chan is not None and not session.chan.closed:
            session.fail(err)
        log.debug("internal error", exc_info=True)
        status = die("mock-server", err)
    finally:
        sock.close()
        status = reap_worker(child, status, "mock-server")
    raise SystemExit(status)


if __name__ == "__main__":
    main()
