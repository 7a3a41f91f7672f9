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

from aicosim.core import Core, Param


class SineSum(Core):
    """Sum of sines plus offset and an optional step; value and first two derivatives."""

    offset = Param(0.0, "1", "constant offset")
    a = Param((0.0, 0.0, 0.0, 0.0), "1", "amplitude of sine i")
    T = Param((1.0, 1.0, 1.0, 1.0), "s", "period of sine i", low=0.0, low_open=True)
    phi = Param((0.0, 0.0, 0.0, 0.0), "rad", "phase of sine i")
    step_time = Param(-1.0, "s", "time of the step (negative: no step)")
    step_value = Param(0.0, "1", "height of the step")

    def __init__(self, **values):
        super().__init__(**values)
        if not self.a.size == self.T.size == self.phi.size:
            raise ValueError(f"SineSum: a, T and phi must have one length (got {self.a.size}, {self.T.size}, "
                             f"{self.phi.size})")
        self.w = np.array([2.0 * math.pi / p for p in self.T])
        self.t_step = self.step_time if self.step_time >= 0 else math.inf      # negative: no step
        # The sines with a nonzero amplitude (the others add exact zeros to the sums) and their
        # constant factors a_i, a_i w_i, a_i w_i^2, on plain floats.
        on = [i for i in range(self.a.size) if self.a[i] != 0.0]
        aw = self.a * self.w
        aww = aw * self.w
        self.terms = [(float(self.w[i]), float(self.phi[i])) for i in on]
        self.factors = [(float(self.a[i]), float(aw[i]), float(aww[i])) for i in on]
        # two or more terms: one list of (w_i, phi_i, a_i, a_i w_i, a_i w_i^2) for the sums
        self.sines = [t + f for t, f in zip(self.terms, self.factors)] if len(on) > 1 else None

    def value(self, t: float) -> tuple[float, float, float]:
        """``y = offset + step + sum_i a_i sin(w_i t + phi_i)``, ``dy = sum_i a_i w_i cos(.)``,
        ``d2y = -sum_i a_i w_i^2 sin(.)`` at time ``t`` (``w_i = 2 pi / T_i``; the LNT references,
        [LNT] eqs. 20, 22, 23).

        The sums run over the nonzero sines in index order on plain floats, from +0.0 (a sum is
        never -0).  With one sine that is ``a s + 0.0``; with two or more it rounds each product
        and each addition (a BLAS dot, as the sums were formed before issue 18, fuses them, so
        its last bits depend on the CPU's kernel; these do not).
        """
        sin, cos = math.sin, math.cos
        if self.sines is not None:
            ys = dy = ws = 0.0
            for w, p, a, aw, aww in self.sines:
                x = w * t + p
                s = sin(x)
                ys += a * s
                dy += aw * cos(x)
                ws += aww * s
            d2y = -ws
        elif self.terms:
            (w, p), (a, aw, aww) = self.terms[0], self.factors[0]
            x = w * t + p
            s = sin(x)
            ys, dy, d2y = a * s + 0.0, aw * cos(x) + 0.0, -(aww * s + 0.0)     # + 0.0: a sum is never -0
        else:
            ys, dy, d2y = 0.0, 0.0, -0.0
        y = self.offset + ys
        if t >= self.t_step - 1e-9 * max(1.0, abs(self.t_step)):
            y += self.step_value
        return y, dy, d2y


class RandomLevels(Core):
    """Seeded random piecewise-constant levels with a fixed hold time."""

    low = Param(0.0, "1", "lowest level")
    high = Param(1.0, "1", "highest level")
    hold = Param(3.0, "s", "hold time of each level", low=0.0, low_open=True)
    seed = Param(1, "1", "random seed", low=0)
    start_time = Param(0.0, "s", "time at which the first level starts")

    def __init__(self, **values):
        super().__init__(**values)
        if not self.high >= self.low:
            raise ValueError(f"RandomLevels: high = {self.high} must be >= low = {self.low}")
        self.rng = np.random.default_rng(self.seed)
        self.levels: list[float] = []

    def level(self, t: float) -> float:
        x = (t - self.start_time) / self.hold
        j = max(0, int(math.floor(x + 1e-9 * max(1.0, abs(x)))))
        while len(self.levels) <= j:
            self.levels.append(float(self.rng.uniform(self.low, self.high)))
        return self.levels[j]
