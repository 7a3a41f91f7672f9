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


_A = A_COEF.tolist()


def nonlinearity(u, cubic_sign: float = 1.0):
    """Eq. (39), element-wise."""
    u = np.asarray(u, dtype=float)
    c = X_COEF.copy()
    c[2] *= cubic_sign
    return u * (c[0] + u * (c[1] + u * (c[2] + u * c[3])))


def _nonlinearity2(u, c) -> list:
    """Eq. (39) for two inputs on floats, with the coefficients ``c`` (cubic sign applied)."""
    c0, c1, c2, c3 = c
    return [v * (c0 + v * (c1 + v * (c2 + v * c3))) for v in u]


class HeatExchanger(Core):
    """State: the last two outputs.  ``step(u)`` applies ``u`` and returns the next output.

    The recursion is the same for both timings; what differs is the time the new output is
    assigned to: ``y(t+1)`` (``delay = 1``, a state output of the FMU) or ``y(t)`` (``delay = 0``,
    a direct-feedthrough output).  The FMU facades make that choice.

    The two channels are computed on floats (the numbers of the vectorised equations: eq. 39
    element by element, the sum ``B x`` of eqs 40-41 as numpy's product, whose BLAS fuses a
    multiply-add); ``x`` is the nonlinearity's output for the last input.  The noise is drawn
    from ``rng`` in blocks of ``NOISE_BLOCK`` pairs (the same numbers as one pair per step).
    """

    NOISE_BLOCK = 256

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
        self.y1 = self.y0.tolist()                   # latest output
        self.y2 = self.y0.tolist()                   # the one before
        self.sigma = (self.signal_rms / 10.0 ** (self.snr_db / 20.0)).tolist()
        self.rng = np.random.default_rng(self.seed)
        self.v = [0.0, 0.0]
        self.u_last = [0.0, 0.0]                     # the input of the last step
        self._c = (float(X_COEF[0]), float(X_COEF[1]), float(X_COEF[2] * self.cubic_sign), float(X_COEF[3]))
        self.x = _nonlinearity2(self.u_last, self._c)
        self.k = 0                                   # steps taken
        self._noise = []                             # drawn and not yet used, last pair first

    def _advance(self, u_eff: list) -> list:
        self.x = x = _nonlinearity2(u_eff, self._c)
        bx = (B_COEF @ np.array(x)).tolist()
        (a11, a12), (a21, a22) = _A
        y1, y2 = self.y1, self.y2
        y = [-a11 * y1[0] - a12 * y2[0] + bx[0], -a21 * y1[1] - a22 * y2[1] + bx[1]]   # eqs 40-41
        self.y2, self.y1 = self.y1, y
        if self.noise:
            if not self._noise:
                block = (self.rng.standard_normal(2 * self.NOISE_BLOCK)).tolist()
                self._noise = [block[i:i + 2] for i in range(0, len(block), 2)][::-1]
            n1, n2 = self._noise.pop()
            s1, s2 = self.sigma
            self.v = [n1 * s1, n2 * s2]
        else:
            self.v = [0.0, 0.0]
        return y

    def step(self, u) -> list:
        """Apply ``u`` for one sample; return the new noise-free output."""
        u = [float(u[0]), float(u[1])]
        self.u_last = list(u)
        self.k += 1
        return self._advance(u)

    def measured(self) -> list:
        return [self.y1[0] + self.v[0], self.y1[1] + self.v[1]]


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
        self.G = B_COEF / (1.0 + A_COEF.sum(axis=1))[:, None]
        self._last = None                            # (u_level, r) of the last pair of levels

    def at(self, t: float) -> tuple[list, list]:
        """``(u_level, r)`` at time ``t`` (r computed once per pair of levels)."""
        lv = [self.levels[0].level(t), self.levels[1].level(t)]
        last = self._last
        if last is None or last[0] != lv:
            last = self._last = (lv, (self.G @ nonlinearity(np.array(lv), self.cubic_sign)).tolist())
        return list(last[0]), list(last[1])
