"""FMI-free helpers shared by the algorithm cores in ``controllers/`` and ``plants/``.

This module is bundled into every FMU that needs it, so it imports nothing but
numpy and the standard library.  Cores are plain Python classes with explicit
state and a ``step`` method; they never talk to FMI.  What they need from a
host is a way to report trouble:

* :class:`ModelError` is raised when a core cannot continue (finite escape
  time of a plant, a singular system, ...).  A facade turns it into an FMI
  error whose log message is the exception text.
* :class:`Core` gives a core a list of pending warnings (``warn``,
  ``warn_once``).  A facade drains that list into FMU log messages after each
  step, so a guarded numerical operation (an ``atanh`` argument clipped into
  (-1, 1), a vanishing divisor replaced) is reported instead of silently
  producing a NaN.  The list is plain data, so ``copy.deepcopy`` of a core
  (used for FMU state save/restore) stays cheap and self-contained.
"""
from __future__ import annotations

import numpy as np

__all__ = ["ModelError", "Core", "rk4_substeps"]


class ModelError(RuntimeError):
    """A core cannot continue; the message says why, in user terms."""


class Core:
    """Base class of algorithm cores: warning bookkeeping only.

    ``warn_once(key, text)`` reports the first occurrence of a condition and
    counts the rest, so a guard that fires every sample does not flood the log;
    ``counts`` keeps the totals (a facade reports them at termination).
    """

    def __init__(self) -> None:
        self.warnings: list[str] = []
        self.counts: dict[str, int] = {}

    def warn(self, text: str) -> None:
        self.warnings.append(text)

    def warn_once(self, key: str, text: str) -> None:
        n = self.counts.get(key, 0)
        self.counts[key] = n + 1
        if n == 0:
            self.warnings.append(text + " (reported once; further occurrences are counted)")


def rk4_substeps(f, x: np.ndarray, u, h: float, n: int) -> np.ndarray:
    """Integrate ``dx/dt = f(x, u)`` over ``h`` with ``n`` classical RK4 substeps.

    The input ``u`` is held constant over the interval (zero-order hold), which
    is what a co-simulation master gives a continuous plant between
    communication points.  Returns the new state (a new array).
    """
    dt = h / n
    half = 0.5 * dt
    for _ in range(n):
        k1 = f(x, u)
        k2 = f(x + half * k1, u)
        k3 = f(x + half * k2, u)
        k4 = f(x + dt * k3, u)
        x = x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x
