"""``mbs-server``: the multibody server process.

``mbs-server run case.yaml`` runs a coupled case. Without ``--bind`` it starts a local
``sph-worker`` on loopback by itself (the embedded default); with ``--bind`` it waits for a
worker started elsewhere (``sph-worker --connect host[:port]``).
"""

from __future__ import annotations

import logging
import os
import shlex
import subprocess
import sys
from pathlib import Path

import click

from protocol import schema
from protocol.cli_options import (
    HEARTBEAT_MS,
    TIMEOUT_MS,
    address_callback,
    link_keys,
    security_options,
)
from protocol.errors import CosimError, Interrupted
from protocol.placement import bind_threads
from protocol.process import (
    EXIT_OK,
    accept_with_child,
    die,
    interrupts_raise,
    reap_worker,
    with_child_status,
)
from protocol.schema import DEFAULT_HEARTBEAT_MS, DEFAULT_TIMEOUT_MS, ErrorCode
from protocol.server_session import ServerSession
from protocol.transport import ServerSocket, allowed_cpus, format_cpus

from . import __version__
from .case import load_case, output_path
from .case_build import build_system
from .case_fluid import fluid_models
from .driver import CoupledRun, Progress, fit_dt, server_capabilities
from .integrator import ConvergenceError
from .schema import CaseError

PROG = "mbs-server"


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="mbs-server")
def main():
    """Multibody server of fsi-cosim (owns the time loop; binds, workers connect)."""


def _load(case_file: str, fluid_overrides: dict | None = None):
    """The validated case and its system, the fluid section checked by the installed fluid
    model; before any socket or worker. A bad case: one line, exit status 2."""
    try:
        case = load_case(case_file, fluid_overrides=fluid_overrides)
        system = build_system(case)
    except (CaseError, ValueError) as exc:
        sys.stderr.write(f"{PROG}: error: {exc}\n")
        raise SystemExit(2) from None
    for w in case["_warnings"]:
        sys.stderr.write(f"{PROG}: warning: {w}\n")
    t = case["time"]
    if t["dt"] != "auto":
        try:
            dt, n, fitted = fit_dt(t["end"], float(t["dt"]))
        except CaseError as exc:
            sys.stderr.write(f"{PROG}: error: {exc}\n")
            raise SystemExit(2) from None
        if fitted:
            sys.stderr.write(
                f"{PROG}: warning: time.dt {t['dt']:g} s does not divide time.end "
                f"{t['end']:g} s: {n} steps of {dt:.6g} s instead, so that the "
                "run ends on time.end\n"
            )
    return case, system


def _checkpoint(results: Path, case: dict, system):
    """The last checkpoint of ``results``, checked against the case; a bad one: one line,
    exit status 2."""
    from .restart import RestartError, check_matches, latest

    try:
        ck = latest(results)
        check_matches(ck, case["_text"], system)
    except RestartError as exc:
        sys.stderr.write(f"{PROG}: error: cannot resume: {exc}\n")
        raise SystemExit(2) from None
    return ck


@main.command()
@click.argument("case_file", type=click.Path(dir_okay=False))
def validate(case_file):
    """Check a case file, its fluid section included, and print what it builds."""
    case, s = _load(case_file)
    click.echo(
        f"{case_file}: valid; {len(s.bodies)} bodies ({s.n_q} coordinates), "
        f"{len(s.constraints)} constraints ({s.n_c} equations), "
        f"{len(s.force_elements)} force elements, {len(s.surfaces)} surfaces "
        f"({s.n_nodes} nodes); fluid model '{case['fluid']['model']}'"
        + (" (not checked here)" if case["_warnings"] else "")
    )


def plan_layout(layout: str, custom_worker: bool = False) -> dict:
    """Where the server and a local worker run. ``layout``:

    * ``split``: the fluid on all CPUs of this process's set but the last (its own threads
      there, the fluid-only part overlapped with the server's step, the paper's scheme);
      the server, its ZeroMQ I/O thread and the worker's on the last CPU, so that no
      message and no server step preempts a fluid thread: a parallel loop waits for its
      slowest thread, so one preempted thread delays them all.
    * ``shared``: nothing bound. With more than two CPUs the worker overlaps on all but one;
      on two or fewer the server's step would preempt the worker's parallel loops, so the
      worker takes every CPU and runs its fluid-only part after STEP.
    * ``auto``: ``split`` with three CPUs or more and the default worker command, otherwise
      ``shared`` (on two CPUs a fluid on one of them is slower than one shared by both).

    Returns {"layout", "server_cpus", "worker_cpus", "io_cpus", "threads", "overlap"} (the
    CPU entries None when nothing is bound). Measured: docs/benchmarks.md, "Coupling
    overhead"."""
    can_bind = hasattr(os, "sched_setaffinity")
    cpus = allowed_cpus()
    if layout == "auto":
        layout = "split" if len(cpus) >= 3 and not custom_worker and can_bind else "shared"
    if layout == "split":
        if not can_bind:
            raise click.UsageError("--layout split needs CPU binding (Linux); use shared")
        if len(cpus) < 2:
            raise click.UsageError(
                f"--layout split needs two CPUs or more; this process may use {len(cpus)}"
            )
        return {
            "layout": "split",
            "server_cpus": cpus[-1:],
            "worker_cpus": cpus[:-1],
            "io_cpus": cpus[-1:],
            "threads": len(cpus) - 1,
            "overlap": True,
        }
    n = len(cpus)
    return {
        "layout": "shared",
        "server_cpus": None,
        "worker_cpus": None,
        "io_cpus": None,
        "threads": n if n <= 2 else n - 1,
        "overlap": n > 2,
    }


def local_worker_env(plan: dict | None = None) -> dict:
    """Environment of a worker on this host: its numba threads (an explicit
    NUMBA_NUM_THREADS wins). See :func:`plan_layout`."""
    env = dict(os.environ)
    env.setdefault("NUMBA_NUM_THREADS", str((plan or plan_layout("shared"))["threads"]))
    return env


def default_worker_cmd(outdir: Path, plan: dict | None = None, model: str = "sph") -> str:
    """The local worker's command for the layout ``plan`` (:func:`plan_layout`): the worker
    that the installed fluid model ``model`` (the case's ``fluid.model``) names in its
    ``WORKER_MODULE`` (protocol.worker_cli), run with ``python -m``. A model that is not
    installed, or names no worker, is an error (exit status 2) saying to start one."""
    plan = plan or plan_layout("shared")
    ep = fluid_models().get(model)
    try:
        mod = ep.load() if ep is not None else None
    except Exception:  # a broken plug-in: the case check has named it already
        mod = None
    module = getattr(mod, "WORKER_MODULE", None)
    if not module:
        why = (
            "is not installed here"
            if ep is None
            else f"({ep.value}) names no worker (WORKER_MODULE)"
        )
        sys.stderr.write(
            f"{PROG}: error: fluid.model {model!r} {why}, so no local worker "
            "can be started for it; start its worker yourself and give --bind, "
            "or give --worker-cmd\n"
        )
        raise SystemExit(2)
    cmd = (
        f"{shlex.quote(sys.executable)} -m {module} --connect {{endpoint}} "
        f"--outdir {shlex.quote(str(outdir))}"
    )
    if getattr(mod, "WORKER_OVERLAP", False):
        cmd += " --overlap" if plan["overlap"] else " --no-overlap"
    if plan["worker_cpus"]:
        cmd += " --cpus {cpus} --io-cpus {io_cpus}"
    return cmd


def worker_command(template: str, endpoint: str, plan: dict) -> list[str]:
    """The local worker's argv: ``template`` with {endpoint}, {cpus} and {io_cpus} filled in
    (the CPU lists of ``plan``; all of this process's CPUs where nothing is bound)."""
    every = format_cpus(allowed_cpus())
    return shlex.split(
        template.replace("{endpoint}", endpoint)
        .replace("{cpus}", format_cpus(plan["worker_cpus"] or ()) or every)
        .replace("{io_cpus}", format_cpus(plan["io_cpus"] or ()) or every)
    )


@main.command()
@click.argument("case_file", type=click.Path(dir_okay=False))
@click.option(
    "--bind",
    default=None,
    metavar="ENDPOINT",
    callback=address_callback(bind=True),
    help="wait for an external worker on this endpoint (e.g. tcp://*:5555); "
    "default: start a local worker on loopback",
)
@click.option(
    "--worker-cmd",
    default=None,
    help="command of the local worker; {endpoint}, {cpus} and {io_cpus} (the "
    "CPU lists of --layout) are replaced "
    "[default: sph-worker --connect {endpoint}]",
)
@click.option(
    "-o",
    "--output",
    default=None,
    type=click.Path(dir_okay=False),
    help="results file [default: from the case, or results/<name>.h5]",
)
@click.option(
    "--wait",
    "wait_s",
    default=120.0,
    show_default=True,
    type=click.FloatRange(0, min_open=True),
    help="seconds to wait for a worker",
)
@click.option("--heartbeat-ms", default=DEFAULT_HEARTBEAT_MS, show_default=True, type=HEARTBEAT_MS)
@click.option("--timeout-ms", default=DEFAULT_TIMEOUT_MS, show_default=True, type=TIMEOUT_MS)
@click.option(
    "--layout",
    type=click.Choice(["auto", "split", "shared"]),
    default="auto",
    show_default=True,
    help="CPUs of the local worker: split = the fluid on all but the last, the "
    "server and the messages on the last; shared = nothing bound; auto = "
    "split with 3 CPUs or more and the default worker",
)
@click.option(
    "--scheme",
    default=None,
    metavar="NAME",
    help="SPH boundary-model preset instead of the case's fluid.scheme: accurate "
    "(the default) or paper (the paper's force fields); docs/sph.md, Schemes",
)
@click.option(
    "--resume",
    default=None,
    metavar="RESULTS",
    type=click.Path(dir_okay=False),
    help="continue the interrupted run of this results file from its last checkpoint "
    "(output.checkpoint_interval), with the same case and options; it finishes as the "
    "run without the interruption would have",
)
@security_options(bind=True)
@click.option("-q", "--quiet", is_flag=True, help="no progress line")
def run(
    case_file,
    bind,
    worker_cmd,
    output,
    wait_s,
    heartbeat_ms,
    timeout_ms,
    layout,
    scheme,
    resume,
    keys_dir,
    insecure,
    quiet,
):
    """Run a coupled case (or continue one with --resume)."""
    logging.basicConfig(level=logging.WARNING, format=f"{PROG}: %(name)s: %(message)s")
    embedded = bind is None
    if embedded and (keys_dir is not None or insecure):
        raise click.UsageError(
            "--keys and --insecure are for --bind: the local worker's loopback link needs no keys"
        )
    case, system = _load(case_file, {"scheme": scheme} if scheme else None)
    out = output_path(case, output)
    checkpoint = None
    if resume is not None:
        if output is not None and Path(output).resolve() != Path(resume).resolve():
            raise click.UsageError("--resume continues its own results file: leave out -o")
        out = Path(resume)
        checkpoint = _checkpoint(out, case, system)
    # before any socket: an address off this host without keys is refused here
    keys = None if embedded else link_keys(PROG, bind, keys_dir, insecure, bind=True)
    if not embedded and layout == "split":
        raise click.UsageError(
            "--layout places the local worker; with --bind, bind the "
            "worker itself (sph-worker --cpus, --io-cpus)"
        )
    plan = plan_layout(layout if embedded else "shared", custom_worker=worker_cmd is not None)
    try:
        sock = ServerSocket(
            "tcp://127.0.0.1:*" if embedded else bind,
            heartbeat_ms=heartbeat_ms,
            timeout_ms=timeout_ms,
            io_cpus=plan["io_cpus"],
            curve=keys,
        )
    except (OSError, ValueError) as exc:
        raise SystemExit(die(PROG, exc)) from None
    if not quiet:
        click.echo(
            f"{PROG}: case '{case['name']}', listening on {sock.endpoint}"
            + (
                f" (CURVE: {len(keys.workers)} worker key(s) from {keys.workers_dir})"
                if keys
                else ""
            ),
            err=True,
        )
        if embedded and plan["worker_cpus"]:
            click.echo(
                f"{PROG}: layout split: the fluid on CPUs {format_cpus(plan['worker_cpus'])}"
                f", the server and the messages on {format_cpus(plan['server_cpus'])}",
                err=True,
            )
    session = ServerSession(
        sock,
        name=f"fsi-cosim mbs-server {__version__}",
        capabilities=server_capabilities(case),
        heartbeat_ms=heartbeat_ms,
        timeout_ms=timeout_ms,
    )
    child = None
    if embedded:
        template = worker_cmd or default_worker_cmd(
            out.parent / f"{out.stem}_fluid", plan, case["fluid"]["model"]
        )
        child = subprocess.Popen(
            worker_command(template, sock.endpoint, plan), env=local_worker_env(plan)
        )
    status = EXIT_OK
    try:
        if plan["server_cpus"]:  # after the worker started: it must not inherit the binding
            try:
                bind_threads(plan["server_cpus"])
            except OSError as exc:
                raise CosimError(
                    f"cannot bind the server to CPU "
                    f"{format_cpus(plan['server_cpus'])}: {exc}; try --layout "
                    "shared",
                    ErrorCode.INTERNAL,
                ) from None
        with interrupts_raise():
            accept_with_child(session, child, wait_s)
            driver = CoupledRun(
                case,
                system,
                session,
                str(out),
                Progress(case["time"]["end"], enabled=not quiet),
                resume=checkpoint,
            )
            summary = driver.run()
            session.bye("run complete")
        if not quiet:
            click.echo(f"{PROG}: {summary.line()}", err=True)
            if case.get("reference"):
                from .reference import table

                try:
                    click.echo(table(out, case["reference"]), err=True)
                except (OSError, KeyError, ValueError) as exc:
                    click.echo(
                        f"{PROG}: warning: no comparison with the reference ({exc})", err=True
                    )
    except ConvergenceError as exc:
        err = CosimError(str(exc), ErrorCode.SOLVER_FAILURE)
        session.fail(err)
        status = die(PROG, err)
    except (CosimError, KeyboardInterrupt) as exc:
        if isinstance(exc, KeyboardInterrupt):
            exc = Interrupted("keyboard interrupt")
        if session.chan is not None and not session.chan.closed:
            session.fail(exc)
        status = die(PROG, with_child_status(exc, child))
    except Exception as exc:  # a bug: tell the worker, one line here, the trace with -v
        err = CosimError(f"{type(exc).__name__}: {exc}", ErrorCode.INTERNAL)
        if session.chan is not None and not session.chan.closed:
            session.fail(err)
        logging.getLogger("fsic.mbs").debug("internal error", exc_info=True)
        status = die(PROG, err)
    finally:
        sock.close()
        status = reap_worker(child, status, PROG)
    raise SystemExit(status)


@main.command()
@click.argument("folder", type=click.Path(file_okay=False))
def keygen(folder):
    """Make CURVE keys: FOLDER/server for mbs-server --keys, FOLDER/worker for the worker's."""
    from protocol.security import keygen as make_keys

    try:
        server, worker = make_keys(folder)
    except OSError as exc:
        sys.stderr.write(f"{PROG}: error: {exc}\n")
        raise SystemExit(1) from None
    click.echo(
        f"{server}: the server's keys (secret: server.key_secret, mode 0600) and "
        "workers/, the public keys of the workers it accepts; give it: mbs-server run "
        f"CASE --bind tcp://*:5555 --keys {server}"
    )
    click.echo(
        f"{worker}: the worker's keys (secret: worker.key_secret, mode 0600) and "
        f"server.key, the server it accepts; give it: sph-worker --connect HOST "
        f"--keys {worker}"
    )


@main.command()
@click.argument("results", type=click.Path(exists=True, dir_okay=False))
@click.option(
    "--outdir",
    type=click.Path(file_okay=False),
    default=None,
    help="where the PNGs go [default: beside the results file]",
)
@click.option(
    "--animate",
    is_flag=True,
    help="also an animation of every fluid snapshot with the bodies (<stem>_fluid.gif)",
)
@click.option(
    "--at",
    "at",
    type=click.FloatRange(min=0.0),
    default=None,
    metavar="T",
    help="the fluid still at the snapshot nearest to T s [default: the last snapshot]",
)
def plot(results, outdir, animate, at):
    """Draw the standard figures of a results file as PNG (and a GIF with --animate)."""
    from .plot import plot_results

    try:
        for p in plot_results(results, outdir, animation=animate, at=at):
            text = p.read_text().rstrip() if p.name.endswith("_reference.txt") else None
            _echo_lines(str(p), text)
    except (OSError, KeyError) as exc:
        sys.stderr.write(f"{PROG}: error: {results}: not a readable results file ({exc})\n")
        raise SystemExit(1) from None


def _echo_lines(*lines: str | None) -> None:
    """Print the lines to stdout; once its reader has gone (``mbs-server plot ... | head``),
    drop the rest quietly: the figures are still drawn, the listing is only shortened."""
    try:
        for line in lines:
            if line is not None:
                click.echo(line)
    except BrokenPipeError:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())


@main.command("recover")
@click.argument("results", type=click.Path(exists=True, dir_okay=False))
def recover_cmd(results):
    """Make a results file left by a crashed run readable by every HDF5 tool."""
    from .output import recover

    try:
        n = recover(results)
    except OSError as exc:
        sys.stderr.write(f"{PROG}: error: {results}: cannot recover ({exc})\n")
        raise SystemExit(1) from None
    click.echo(f"{results}: {n} records recovered")


@main.command("protocol")
@click.option("--json", "as_json", is_flag=True, help="the full machine-readable schema")
def protocol_cmd(as_json: bool):
    """Print the protocol version, default endpoint and message types."""
    if as_json:
        click.echo(schema.to_json(), nl=False)
        return
    click.echo(
        f"protocol {schema.PROTOCOL_NAME} {schema.VERSION[0]}.{schema.VERSION[1]}, "
        f"default endpoint {schema.DEFAULT_ENDPOINT}"
    )
    for m in schema.MESSAGES.values():
        click.echo(f"  {m.type:<16} {m.sender:<7} {m.doc}")
