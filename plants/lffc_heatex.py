"""Two-input two-output Hammerstein heat exchanger of Ali et al. 2010 ([A10] eqs 39-41) (core).

Static nonlinearity, the same for both inputs ([A10] eq. 39, from Eskinat, Johnson & Luyben,
AIChE J. 37 (1991) 255-268)::

    x_j = -31.549 u_j + 41.732 u_j^2 + s 24.201 u_j^3 + 68.634 u_j^4,     s = +1 (as printed) or -1

Linear dynamics ([A10] eqs 40-41)::

    y1(t) = -0.82 y1(t-1) - 0.75 y1(t-2) + 0.81 x1(.) + 0.53 x2(.)
    y2(t) = -0.61 y2(t-1) - 0.53 y2(t-2) + 0.62 x1(.) + 0.22 x2(.)

Readings (``docs/models.md#heat-exchanger``):

* ``cubic_sign`` switches the sign of the cubic term: +1 as printed in [A10] (default),
  -1 as the later literature on Eskinat's exchanger writes it (unverified).
* ``delay``: the printed ``x(t)`` enters ``y(t)`` with no delay (``delay = 0``: direct
  feedthrough from ``u(t)`` to ``y(t)``); the U-model assumes one sample, ``x(.) = x(t-1) =
  f(u(t-1))`` (``delay = 1``, default).  In a sampled loop where the controller computes
  ``u(t)`` from ``y(t)``, only ``delay = 1`` is realisable; ``delay = 0`` forms an algebraic loop.
* Output noise: white Gaussian noise added to the measured outputs at a given SNR (dB),
  ``sigma_i = signal_rms_i / 10^(SNR/20)``, where ``signal_rms_i`` is the RMS level of output
  ``i`` the SNR refers to (a parameter: MATLAB's ``awgn(y, snr, 'measured')`` measures it over the
  whole record, which a causal simulation cannot do).  The noise is measurement noise only;
  the plant state is noise-free (``y_true``).
"""
from __future__ import annotations

import numpy as np

from aicosim.core import Core, Param
from aicosim.plants.signals import RandomLevels

__all__ = ["HeatExchanger", "ReachableSetpoints", "nonlinearity", "A_COEF", "B_COEF", "X_COEF"]

#: x = sum_k X_COEF[k-1] u^k, k = 1..4 (eq. 39, cubic sign as printed)
X_COEF = np.array([-31.549, 41.732, 24.201, 68.634])
#: y_i(t) = -A_COEF[i,0] y_i(t-1) - A_COEF[i,1] y_i(t-2) + B_COEF[i] @ x  (eqs 40-41)
A_COEF = np.array([[0.82, 0.75], [0.61, 0.53]])
B_COEF = np.array([[0.81, 0.53], [0.62, 0.22]])


def nonlinearity(u, cubic_sign: float = 1.0):
    """Eq. (39), element-wise."""
    u = np.asarray(u, dtype=float)
    c = X_COEF.copy()
    c[2] *= cubic_sign
    return u * (c[0] + u * (c[1] + u * (c[2] + u * c[3])))


class HeatExchanger(Core):
    """State: the last two outputs.  ``step(u)`` applies ``u`` and returns the next output.

    The recursion is the same for both timings; what differs is the time the new output is
    assigned to: ``y(t+1)`` (``delay = 1``, a state output of the FMU) or ``y(t)`` (``delay = 0``,
    a direct-feedthrough output).  The FMU facades make that choice.
    """

    cubic_sign = Param(1, "1", "sign of the 24.201 u^3 term of eq. 39",
                       choices={1: "+ (as printed in A10)", -1: "- (later literature, unverified)"})
    y0 = Param((0.0, 0.0), "1", "initial outputs y(0) = y(-1)")
    noise = Param(True, None, "add white Gaussian measurement noise")
    snr_db = Param(20.0, "1", "signal-to-noise ratio of the noise in dB (paper: 20)")
    signal_rms = Param((13.6, 10.5), "1", "RMS signal level the SNR refers to (default: RMS of the loops' set-points)",
                       low=0.0)
    seed = Param(1, "1", "seed of the measurement noise", low=0)

    def __init__(self, **values):
        super().__init__(**values)
        self.cubic_sign = float(self.cubic_sign)
        self.y1 = self.y0.copy()                     # latest output
        self.y2 = self.y0.copy()                     # the one before
        self.sigma = self.signal_rms / 10.0 ** (self.snr_db / 20.0)
        self.rng = np.random.default_rng(self.seed)
        self.v = np.zeros(2)
        self.u_last = np.zeros(2)                    # the input of the last step
        self.k = 0                                   # steps taken

    def _advance(self, u_eff: np.ndarray) -> np.ndarray:
        x = nonlinearity(u_eff, self.cubic_sign)
        y = -A_COEF[:, 0] * self.y1 - A_COEF[:, 1] * self.y2 + B_COEF @ x
        self.y2, self.y1 = self.y1, y
        self.v = self.rng.standard_normal(2) * self.sigma if self.noise else np.zeros(2)
        return y

    def step(self, u) -> np.ndarray:
        """Apply ``u`` for one sample; return the new noise-free output."""
        u = np.asarray(u, dtype=float)
        self.u_last = u.copy()
        self.k += 1
        return self._advance(u)

    def measured(self) -> np.ndarray:
        return self.y1 + self.v


class ReachableSetpoints(Core):
    """Random reachable set-points ``r = G_dc x(u_level)`` of the heat exchanger (see its facade).

    Two seeded random piecewise-constant input levels (seeds ``seed`` and ``seed + 1``) mapped
    to the steady state they produce, ``G_dc = diag(1/(1 + a1 + a2)) B`` of eqs 40-41.
    """

    u_low = Param(0.4, "1", "lowest input level")
    u_high = Param(0.9, "1", "highest input level")
    hold = Param(3.0, "s", "hold time of each level", low=0.0, low_open=True)
    seed = Param(21, "1", "seed of channel 1 (channel 2 uses seed + 1)", low=0)
    start_time = Param(0.0, "s", "time at which the first levels start")
    cubic_sign = Param(1, "1", "sign of the cubic term of eq. 39", choices={1: "+", -1: "-"})

    def __init__(self, **values):
        super().__init__(**values)
        self.levels = [RandomLevels(low=self.u_low, high=self.u_high, hold=self.hold, seed=self.seed + i,
                                    start_time=self.start_time) for i in (0, 1)]

    def at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """``(u_level, r)`` at time ``t``."""
        lv = np.array([self.levels[0].level(t), self.levels[1].level(t)])
        G = B_COEF / (1.0 + A_COEF.sum(axis=1))[:, None]
        return lv, G @ nonlinearity(lv, self.cubic_sign)
