"""Strong scaling of the SPH fluid from 1 to 2 MPI ranks, against numba's 2 threads (docs/mpi.md,
docs/benchmarks.md "The SPH worker on MPI ranks").

The case: the paper's channel (250e-6 x 50e-6 m, periodic in x, walls top and bottom,
Poiseuille start, scheme paper) at the resolution that gives N particles (200k: 200 per
channel width). Three runs each round, interleaved so that a change of the machine's load
falls on all of them alike, each a fresh process (this script with ``--child``) that builds
the fluid, takes one step, then times ``--steps`` steps:

* ``1x1``: one process, one numba thread (the base);
* ``1x2``: one process, two numba threads;
* ``2x1``: ``mpiexec -n 2``, one thread per rank.

Reported per N: the median over rounds of each run's median step time (for 2 ranks the
slower rank's); the speed-up over ``1x1``, the parallel efficiency T_1x1 / (2 T) and the
speed against ``1x2``, each the median over rounds of the ratio within a round; the CPU
time per step summed over the ranks (MPICH's waiting in a collective spins, so it counts),
and the CPU efficiency, the 1x1 run's CPU time per step over that sum (the work the
decomposition adds, waiting included: what the wall-time efficiency tends to on cores that
nothing else wants);
the share of the step spent in migration and the halo exchange (the slower rank's, waiting
for the other included); the ghosts per rank; and each rank's memory: its peak resident size
(the set-up included, where every rank builds the whole fluid once) and its resident size
while stepping.

    python benchmarks/mpi_scaling.py --particles 200000 1000000 --rounds 5 --steps 15
    python benchmarks/mpi_scaling.py --estimate      # 64 ranks on 4 hosts, on paper
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
L, H = 250.0e-6, 50.0e-6


def case(n: int, steps: int) -> dict:
    dx = math.sqrt(L * H / n)
    return {
        "model": "sph",
        "scheme": "paper",
        "dx": dx,
        "rho0": 1000.0,
        "mu": 1.0e-3,
        "v_ref": 1.0,
        "gravity": [3200.0, 0.0],
        "domain": {"lo": [0.0, 0.0], "hi": [L, H], "periodic": [True, False]},
        "walls": [
            {"name": "bottom", "points": [[0.0, 0.0], [L, 0.0]]},
            {"name": "top", "points": [[0.0, H], [L, H]]},
        ],
        "initial": {"velocity": {"type": "poiseuille", "umax": 1.0, "y0": 0.0, "y1": H}},
        "run": {"steps": steps},
    }


def mpiexec() -> str:
    here = Path(sys.executable).parent / "mpiexec"
    return str(here) if here.exists() else "mpiexec"


def child(n: int, steps: int) -> None:
    """One run (under mpiexec or not): build, step, print rank 0's JSON line."""
    import resource

    from sph_client import config
    from sph_client.free_surface import FreeSurfaceTerms
    from sph_client.model import FluidModel
    from sph_client.parallel import launched_ranks

    d = case(n, steps)
    d.pop("run")
    cfg = config.parse(d)
    model = FluidModel(cfg)
    terms = FreeSurfaceTerms(model)
    comm = None
    if launched_ranks() > 1:
        from sph_client.parallel import world
        from sph_client.parallel.integrator import distribute
        from sph_client.parallel.standalone import rss_bytes

        comm = world()
        distribute(model, comm)
    it = model.integrator
    terms.step()  # the first step out of the timing
    wall, cpu, comm_s = [], [], []
    if comm is not None:
        comm.Barrier()
    for _ in range(steps):
        t0, c0 = time.perf_counter(), time.process_time()
        terms.step()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
        comm_s.append(getattr(it, "t_comm", 0.0))
    from sph_client.parallel.standalone import rss_bytes

    mine = {
        "wall_s": float(np.median(wall)),
        "cpu_s": float(np.median(cpu)),
        "comm_s": float(np.median(comm_s)),
        "ghosts": int(getattr(it, "n_halo", 0)),
        "owned": int(getattr(it, "n_own", it.n)),
        "rss_bytes": rss_bytes(),
        "peak_rss_bytes": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024,
    }
    ranks = comm.gather(mine, root=0) if comm is not None else [mine]
    if comm is None or comm.rank == 0:
        print(json.dumps({"particles": it.n, "threads": model.threads, "ranks": ranks}))


def run(kind: str, n: int, steps: int) -> dict:
    ranks, threads = (int(k) for k in kind.split("x"))
    env = dict(os.environ, NUMBA_NUM_THREADS=str(threads), PYTHONPATH=str(ROOT))
    cmd = [sys.executable, str(Path(__file__).resolve()), "--child", str(n), str(steps)]
    if ranks > 1:
        cmd = [mpiexec(), "-n", str(ranks), *cmd]
    r = subprocess.run(cmd, env=env, capture_output=True, text=True)
    if r.returncode != 0:
        raise SystemExit(f"{kind} failed:\n{r.stderr}")
    out = json.loads(r.stdout.strip().splitlines()[-1])
    out["step_s"] = max(q["wall_s"] for q in out["ranks"])
    return out


def estimate(
    n: int,
    ranks: int = 64,
    per_host: int = 16,
    cost: float = 0.31e-6,
    link: float = 1.17e9,
    latency: float = 40e-6,
    messages: float = 60.0,
) -> dict:
    """On paper: one step of the channel of ``n`` particles on ``ranks`` ranks, ``per_host``
    to a host (slabs placed in host order), against a link of ``link`` bytes/s (10 GbE
    payload) with ``latency`` s per message between hosts. ``cost``: CPU seconds per particle
    and step of one thread (measured here); ``messages``: the messages per step and rank
    that wait for another host (the all-to-alls of migration and halo and the collectives
    of counts, forces and speed, as written now)."""
    dx = math.sqrt(L * H / n)
    ny = H / dx
    ghosts_side = 3.0 * ny  # one support = 2 h = 3 dx
    halo_bytes = 2 * ghosts_side * 96  # 12 doubles a ghost, both ends of a slab
    owned = n / ranks
    compute = (owned + 2 * ghosts_side) * cost
    host_bytes = 2 * ghosts_side * 96  # out of a host (and as much in): its 2 boundary slabs
    wire = host_bytes / link
    lat = messages * latency
    return {
        "particles": n,
        "owned": owned,
        "ghosts": 2 * ghosts_side,
        "halo_bytes_per_rank": halo_bytes,
        "host_link_bytes": host_bytes,
        "compute_s": compute,
        "wire_s": wire,
        "latency_s": lat,
        "efficiency": owned * cost / (compute + wire + lat),
        "efficiency_p2p": owned * cost / (compute + wire + 6 * latency),
    }


def estimate_table(sizes=(1_000_000, 10_000_000)) -> str:
    lines = [
        "| particles | owned/rank | ghosts/rank | halo out per rank and step | over a host's link, "
        "each way | compute | on the wire | latency | efficiency (as written) | with "
        "neighbour Sendrecv |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for n in sizes:
        e = estimate(n)
        lines.append(
            f"| {n:.0e} | {e['owned']:.0f} | {e['ghosts']:.0f} | "
            f"{e['halo_bytes_per_rank'] / 1e3:.0f} kB | {e['host_link_bytes'] / 1e3:.0f} kB | "
            f"{1e3 * e['compute_s']:.1f} ms | {1e3 * e['wire_s']:.2f} ms | "
            f"{1e3 * e['latency_s']:.1f} ms | {100 * e['efficiency']:.0f} % | "
            f"{100 * e['efficiency_p2p']:.0f} % |"
        )
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--particles", type=int, nargs="+", default=[200_000])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--steps", type=int, default=20)
    ap.add_argument("--json", type=Path, default=None, help="write the raw results here")
    ap.add_argument("--estimate", action="store_true", help="print the 64-rank estimate only")
    ap.add_argument("--report", type=Path, default=None, help="the table of a --json file")
    ap.add_argument("--child", type=int, nargs=2, metavar=("N", "STEPS"), help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.child:
        child(*a.child)
        return 0
    if a.estimate:
        print(estimate_table())
        return 0
    if a.report:
        saved = json.loads(a.report.read_text())
        print(report(saved["results"], saved.get("load", [])))
        return 0
    kinds = ("1x1", "1x2", "2x1")
    results = {}
    load = [os.getloadavg()[0]]
    for n in a.particles:
        rows = {k: [] for k in kinds}
        for r in range(a.rounds):
            for k in kinds:
                t0 = time.perf_counter()
                res = run(k, n, a.steps)
                rows[k].append(res)
                load.append(os.getloadavg()[0])
                print(
                    f"N {n} round {r} {k}: step {res['step_s'] * 1e3:.1f} ms "
                    f"({time.perf_counter() - t0:.0f} s, load {load[-1]:.2f})",
                    file=sys.stderr,
                )
        results[n] = rows
    if a.json:
        saved = {"results": {str(k): v for k, v in results.items()}, "load": load}
        a.json.write_text(json.dumps(saved, indent=1))
    print(report(results, load))
    return 0


def report(results: dict, load: list) -> str:
    """The table: medians over the rounds; speed-ups and efficiencies from each round's own
    1x1 run (paired: a change of the load between rounds cancels)."""
    lines = [
        "| particles | run | step (ms) | speed-up | efficiency | against 1x2 "
        "| CPU per step, all ranks (ms) | CPU efficiency | halo share | ghosts/rank "
        "| peak RSS/rank (MB) | RSS/rank stepping (MB) |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for rows in results.values():
        n_act = rows["1x1"][0]["particles"]
        base = [r["step_s"] for r in rows["1x1"]]
        two = [r["step_s"] for r in rows["1x2"]]
        base_cpu = [r["ranks"][0]["cpu_s"] for r in rows["1x1"]]
        for k, runs in rows.items():
            t = [r["step_s"] for r in runs]
            width = int(k[0]) * int(k[2])
            cpu = [sum(q["cpu_s"] for q in r["ranks"]) for r in runs]
            speed = float(np.median(np.divide(base, t)))
            vs2 = float(np.median(np.divide(two, t)))
            cpu_eff = float(np.median(np.divide(base_cpu, cpu)))
            halo = ghosts = "-"
            if int(k[0]) > 1:
                share = [max(q["comm_s"] for q in r["ranks"]) / r["step_s"] for r in runs]
                halo = f"{100 * float(np.median(share)):.1f} %"
                ghosts = " / ".join(str(q["ghosts"]) for q in runs[0]["ranks"])
            q0 = runs[0]["ranks"]
            peak = " / ".join(f"{q['peak_rss_bytes'] / 2**20:.0f}" for q in q0)
            end = " / ".join(f"{q['rss_bytes'] / 2**20:.0f}" for q in q0)
            lines.append(
                f"| {n_act} | {k} | {1e3 * float(np.median(t)):.1f} | {speed:.2f} | "
                f"{100 * speed / width:.0f} % | {vs2:.2f} | {1e3 * float(np.median(cpu)):.1f} | "
                f"{100 * cpu_eff:.0f} % | {halo} | {ghosts} | {peak} | {end} |"
            )
    if load:
        lines.append("")
        lines.append(
            f"Load average (1 min) over the runs: median {np.median(load):.2f}, "
            f"range {min(load):.2f}-{max(load):.2f}."
        )
    return "\n".join(lines)


if __name__ == "__main__":
    raise SystemExit(main())
