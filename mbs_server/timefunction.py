"""Time functions: the prescribed f(t) of driven coordinates and of loads.

Units: those of the quantity they give (m, rad, N, ...), t in s.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class TimeFunction:
    """f(t) = offset + rate t + amplitude sin(omega t + phase), with its two derivatives."""

    offset: float = 0.0
    rate: float = 0.0
    amplitude: float = 0.0
    omega: float = 0.0
    phase: float = 0.0

    def __call__(self, t: float) -> float:
        return self.offset + self.rate * t + self.amplitude * np.sin(self.omega * t + self.phase)

    def d1(self, t: float) -> float:
        return self.rate + self.amplitude * self.omega * np.cos(self.omega * t + self.phase)

    def d2(self, t: float) -> float:
        return -self.amplitude * self.omega**2 * np.sin(self.omega * t + self.phase)


def constant(value: float) -> TimeFunction:
    return TimeFunction(offset=value)
