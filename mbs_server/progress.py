"""The run's reporting: :class:`Progress` (one status line on stderr while
:class:`~mbs_server.driver.CoupledRun` runs) and :class:`RunSummary` (what a run did, its
one-line summary)."""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from .case_schema import MAX_STEPS


class Progress:
    """One status line on stderr: simulated time, steps per second, time left.

    Rate and time left are measured from the first update on (after the first step, so the
    worker's start-up and compilation do not count), and the time left is shown only once
    the run has advanced ``eta_after`` of its span and ``eta_wait_s`` seconds since then."""

    def __init__(
        self,
        t_end: float,
        enabled: bool = True,
        stream=None,
        eta_after: float = 0.01,
        eta_wait_s: float = 2.0,
    ):
        self.t_end, self.enabled = t_end, enabled
        self.stream = stream or sys.stderr
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.t0 = self.last = time.monotonic()
        self.every = 0.25 if self.tty else 10.0
        self.eta_after, self.eta_wait_s = eta_after, eta_wait_s
        self._ref = None  # (wall time, simulated time, step) of the first update
        #: sub-iterations of the implicit coupling so far (None: explicit, not shown)
        self.iterations: int | None = None

    def eta(self, t: float, step: int, now: float) -> tuple[float, float]:
        """(steps per second, seconds left; nan while not yet meaningful)."""
        if self._ref is None:
            self._ref = (now, t, step)
            return float("nan"), float("nan")
        w0, t0, s0 = self._ref
        el = now - w0
        rate = (step - s0) / el if el > 0 else float("nan")
        done = (t - t0) / self.t_end if self.t_end > 0 else 0.0
        if el < self.eta_wait_s or done < self.eta_after:
            return rate, float("nan")
        return rate, el * max(0.0, self.t_end - t) / (t - t0)

    def update(self, t: float, step: int, force: bool = False) -> None:
        now = time.monotonic()
        if not self.enabled or (
            now - self.last < self.every and not force and self._ref is not None
        ):
            return
        self.last = now
        rate, eta = self.eta(t, step, now)
        frac = min(1.0, t / self.t_end) if self.t_end > 0 else 1.0
        line = f"[{100 * frac:5.1f}%] t = {t:.4e} / {self.t_end:.4e} s | step {step}"
        if self.iterations is not None and step > 0:
            line += f" | {self.iterations / step:.2f} it/step"
        if math.isfinite(rate):
            line += f" | {rate:.0f} steps/s"
        if math.isfinite(eta):
            line += " | left " + time.strftime("%H:%M:%S", time.gmtime(eta))
        self.stream.write(("\r" + line + "\033[K") if self.tty else line + "\n")
        self.stream.flush()

    def done(self) -> None:
        if self.enabled and self.tty:
            self.stream.write("\n")


@dataclass
class RunSummary:
    steps: int = 0
    t: float = 0.0
    dt: float = 0.0
    wall_s: float = 0.0
    mbs_s: float = 0.0
    wait_s: float = 0.0
    worker: str = ""
    output: str = ""
    final_q: dict = field(default_factory=dict)
    #: coupling sub-iterations of the steps run (= steps, explicit), and steps that reached
    #: solver.implicit.max_iterations and were accepted (on_max_iterations: warn)
    iterations: int = 0
    unconverged: int = 0
    #: wall time of each coupling step of the loop (s), everything included: the first
    #: ``steps`` entries (the array grows with the run: :meth:`add_step`)
    step_s: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def add_step(self, n: int, seconds: float) -> None:
        """Record the wall time of step ``n`` (1, 2, ...), doubling the array when full: the
        memory follows the steps run, not the steps planned."""
        if n > len(self.step_s):
            grown = np.zeros(max(n, min(2 * len(self.step_s), MAX_STEPS), STEP_S_INITIAL))
            grown[: len(self.step_s)] = self.step_s
            self.step_s = grown
        self.step_s[n - 1] = seconds

    @property
    def step_median_s(self) -> float:
        """Median wall time of a coupling step (s): the loop's pace without the steps that
        an output or a busy machine made slow."""
        return float(np.median(self.step_s[: self.steps])) if self.steps else 0.0

    def line(self) -> str:
        return (
            f"{self.steps} steps to t = {self.t:.6e} s (dt {self.dt:.3e} s) with "
            f"'{self.worker}' in {self.wall_s:.2f} s ({self.steps / max(self.wall_s, 1e-9):.0f}"
            f" steps/s; MBS {self.mbs_s:.1f} s, waiting for the fluid {self.wait_s:.1f} s; "
            f"median step {self.step_median_s * 1e3:.3f} ms"
            + (
                f"; {self.iterations / self.steps:.2f} coupling iterations per step"
                if self.steps and self.iterations > self.steps
                else ""
            )
            + (f", {self.unconverged} not converged" if self.unconverged else "")
            + f"); results in {self.output}"
        )


#: the step times first allocated (then doubled as the run goes on)
STEP_S_INITIAL = 1024
