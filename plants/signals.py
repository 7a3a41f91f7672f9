"""Reference signal generators (cores).

* :class:`SineSum` - ``offset + step_value*[t >= step_time] + sum_i a_i sin(2 pi t / T_i + phi_i)``,
  periods in seconds.  This is how the LNT paper's references are read
  (eqs. 20, 22, 23 with k as time in seconds, ``docs/models.md#sine-references``).
* :class:`RandomLevels` - seeded random piecewise-constant levels, uniform in
  ``[low, high]``, a new level every ``hold`` seconds (the random set-points of
  Ali et al. 2010, 3 s hold).

Both are functions of time only.  They count their own intervals from the
start time with a relative tolerance, so a time grid in integer nanoseconds
(libcosim) and one in float multiples of the step (aicosim) give the same
level at every boundary.
"""
from __future__ import annotations

import math

import numpy as np

from aicosim.core import Core


class SineSum(Core):
    """Sum of sines plus offset and an optional step; value and first two derivatives."""

    def __init__(self, amplitudes, periods, phases, offset=0.0, step_time=math.inf, step_value=0.0):
        super().__init__()
        self.a = np.asarray(amplitudes, dtype=float)
        self.w = np.array([2.0 * math.pi / p if p > 0 else 0.0 for p in periods])
        self.phi = np.asarray(phases, dtype=float)
        self.offset = float(offset)
        self.step_time = float(step_time)
        self.step_value = float(step_value)

    def value(self, t: float) -> tuple[float, float, float]:
        arg = self.w * t + self.phi
        s = np.sin(arg)
        c = np.cos(arg)
        y = self.offset + float(self.a @ s)
        if t >= self.step_time - 1e-9 * max(1.0, abs(self.step_time)):
            y += self.step_value
        try:
            aw, aww = self._aw, self._aww
        except AttributeError:              # the constant factors a_i w_i, a_i w_i^2, formed once
            aw = self._aw = self.a * self.w
            aww = self._aww = aw * self.w
        dy = float(aw @ c)
        d2y = -float(aww @ s)
        return y, dy, d2y


class RandomLevels(Core):
    """Seeded random piecewise-constant levels with a fixed hold time."""

    def __init__(self, low: float, high: float, hold: float, seed: int, start_time: float = 0.0):
        super().__init__()
        self.low, self.high, self.hold = float(low), float(high), float(hold)
        self.rng = np.random.default_rng(seed)
        self.start_time = float(start_time)
        self.levels: list[float] = []

    def level(self, t: float) -> float:
        x = (t - self.start_time) / self.hold
        j = max(0, int(math.floor(x + 1e-9 * max(1.0, abs(x)))))
        while len(self.levels) <= j:
            self.levels.append(float(self.rng.uniform(self.low, self.high)))
        return self.levels[j]
