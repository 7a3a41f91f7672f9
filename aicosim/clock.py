"""The clock of an execution: time as a function of an integer tick, step multiples, grid arithmetic.

Time is a function of an integer ``tick`` (no drift from adding floats): the time of tick ``k`` is
``(t0 + k * hn) / den``, where

* ``clock="nanoseconds"`` (default), when start and step are whole nanoseconds and every tick's
  time in ns fits int64: ``t0``, ``hn`` are integer nanoseconds and ``den = 1e9``, libcosim's
  representation, so that an FMU sees bit-identical times and step sizes in both masters;
* otherwise, and with ``clock="float"``: ``t0 = start``, ``hn = h``, ``den = 1``: ``start + k*h``
  (fmpy's and its container FMU's count);
* ``clock="accumulate"`` reproduces masters that add the step to a float time (ecos): the time
  passed to ``fmi2DoStep`` is ``t_k+1 = t_k + h`` and a component with multiple ``m`` steps with
  ``m*h``; the recorded times stay on the grid ``(t0 + k*hn) / den``;
* ``clock="container"`` reproduces fmpy's container FMU (measured): the time of tick ``k`` is
  ``start + k*h`` and every step is exactly ``m*h``.

A component with step-size hint ``m * h`` (OSP ``StepSizeHint``) steps at ticks that are
multiples of ``m``, with the step size ``time(k + m) - time(k)``: every step ends exactly on the
grid (libcosim does the same).  :meth:`Clock.chunk` gives the hot loop the times and step sizes
of a run of ticks as plain lists, computed once per chunk rather than once per component and
tick (the same float operations, so the same bits).
"""
from __future__ import annotations

import math

import numpy as np

from aicosim.errors import UserError

#: how time is counted: integer ns like libcosim, float k*h like fmpy, float sum like ecos,
#: k*h with steps of exactly h like fmpy's container FMU
CLOCKS = ("nanoseconds", "float", "accumulate", "container")


def check_timing(system, start: float, stop: float, step: float) -> tuple[int, dict[str, int]]:
    """Number of base steps and the step multiple of each component; UserError if inconsistent."""
    for what, v in (("start time", start), ("stop time", stop), ("step size", step)):
        if not math.isfinite(v):
            raise UserError(f"{what} {v} is not a finite number")
    if step <= 0:
        raise UserError(f"step size must be > 0 (got {step:g})")
    if stop <= start:
        raise UserError(f"stop time {stop:g} must be after start time {start:g}")
    n = (stop - start) / step
    steps = round(n)
    if steps < 1 or abs(n - steps) > 1e-9 * max(1.0, n):
        raise UserError(f"step size {step:g} does not divide the interval [{start:g}, {stop:g}] "
                        f"({n:.6g} steps)")
    multiples = {}
    for c in system.components:
        m = 1
        if c.step_hint is not None:
            r = c.step_hint / step
            m = round(r)
            if m < 1 or abs(r - m) > 1e-9 * max(1.0, r):
                raise UserError(f"{system.ssd} line {c.line}: component {c.name!r}: step size hint "
                                f"{c.step_hint:g} s is not a whole multiple of the base step {step:g} s")
        multiples[c.name] = m
    return steps, multiples


class Clock:
    """Time, step multiples and the grid of one run (``[start, stop]`` in steps of ``h``).

    ``n_steps`` base steps; ``multiples[name]`` the step multiple of each component;
    ``grid = (t0, hn, den)`` the time of tick k as ``(t0 + k*hn) / den`` (what the recorder and
    the CSV stream write).
    """

    def __init__(self, system, start: float, stop: float, h: float, kind: str = "nanoseconds"):
        if kind not in CLOCKS:
            raise UserError(f"clock must be one of {', '.join(CLOCKS)} (got {kind!r})")
        self.kind, self.start, self.stop, self.h = kind, float(start), float(stop), float(h)
        self.n_steps, self.multiples = check_timing(system, self.start, self.stop, self.h)
        h_ns, t0_ns = round(self.h * 1e9), round(self.start * 1e9)
        last_ns = abs(t0_ns) + (self.n_steps + max(self.multiples.values(), default=1)) * h_ns
        if (kind == "nanoseconds" and h_ns > 0 and h_ns / 1e9 == self.h and t0_ns / 1e9 == self.start
                and last_ns < 2**63):
            self.t0, self.hn, self.den = t0_ns, h_ns, 1e9
        else:
            self.t0, self.hn, self.den = self.start, self.h, 1.0
        self.grid = (self.t0, self.hn, self.den)
        self.accumulate = kind == "accumulate"
        self._acc = (0, self.start)              # (tick, accumulated time at that tick)

    def time_of(self, tick: int) -> float:
        """Simulation time of a tick on the grid."""
        return (self.t0 + tick * self.hn) / self.den

    def times(self, ticks: np.ndarray) -> np.ndarray:
        """Grid times of an int64 array of ticks (the recorded times)."""
        t0, hn, den = self.grid
        return (t0 + ticks * hn) / den if den != 1.0 else t0 + ticks * hn

    def chunk(self, k: int, stop: int, multiples) -> tuple[list[float], dict[int, list[float]]]:
        """The times passed to ``fmi2DoStep`` at ticks ``k .. stop-1`` and, for each multiple ``m``,
        the step size of a component with that multiple at each of those ticks."""
        t0, hn, den = self.grid
        ticks = range(k, stop)
        if self.accumulate:
            tick, t = self._acc
            if tick != k:                  # after a rollback: the same sum, from the start
                tick, t = 0, self.start
            h = self.h
            while tick < k:
                t, tick = t + h, tick + 1
            ts = []
            for _ in ticks:
                ts.append(t)
                t = t + h
            self._acc = (stop, t)
            return ts, {m: [m * h] * len(ts) for m in multiples}
        ts = [(t0 + i * hn) / den for i in ticks]
        if self.kind == "container":
            return ts, {m: [m * self.h] * len(ts) for m in multiples}
        hcs = {}
        for m in multiples:
            mhn = m * hn
            hcs[m] = [(t0 + i * hn + mhn) / den - t for i, t in zip(ticks, ts)]
        return ts, hcs
