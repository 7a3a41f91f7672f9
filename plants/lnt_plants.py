"""Simulation plants of Aftab & Shafiq 2015 ([LNT] Sec. 5 and Remark 4.2), cores.

* :class:`SingleLinkArm` -- [LNT] eq. (19), ``y'' + l1 y' + l2 sin y = l3 u``,
  continuous, integrated over each communication step with the input held
  (fixed-substep classical RK4; checked against ``scipy.integrate.solve_ivp``
  in the tests).  In the loops the paper's stabilised input ``u_new(k) =
  lambda3 (u(k) - K y(k))`` is the right-hand side ``lambda3 * u_arm`` of eq.
  (19) with ``u_arm = u - K y`` supplied by the shared ``OutputFeedback``
  (gain 1, K = 3, ``docs/models.md#single-link-arm``), so lambda3 is applied exactly once.
* :class:`NoisyNonlinearMap` -- [LNT] eq. (21), ``rho(k+1) = sin rho(k) +
  u(k) (5 + cos(rho(k) u(k)))``, ``y(k) = rho(k) + zeta(k)`` with ``zeta``
  i.i.d. uniform in ``[-noise, noise]`` from a seed (``docs/models.md#noisy-nonlinear-map``:
  the paper says only "random, bounded |zeta| <= 0.1").
* :class:`TransferFunction` -- a continuous strictly proper SISO transfer
  function from its coefficients, discretised exactly for a held input
  (zero-order hold, ``scipy.signal.cont2discrete``); [LNT] eq. (18) is
  ``(s^3 + 10 s^2 + 10 s + 5) / (s^4 + 15 s^3 + 25 s^2 + 5 s + 2)``.

Each plant stops with :class:`~aicosim.core.ModelError` when its output leaves
``|y| <= y_max`` (a divergence bound, a parameter) or becomes non-finite, so a
diverging loop ends with an error that names the plant, the value and the time
instead of a file of overflowing numbers.
"""
from __future__ import annotations

import math

import numpy as np

from aicosim.core import Core, ModelError, Param

__all__ = ["SingleLinkArm", "NoisyNonlinearMap", "TransferFunction"]


def _diverged(what: str, value: float, y_max: float) -> ModelError:
    return ModelError(f"{what} = {value:.6g} left the divergence bound |{what.split()[0]}| <= y_max = {y_max:g}: "
                      "the closed loop has diverged")


class SingleLinkArm(Core):
    """[LNT] eq. (19): ``y'' + lambda1 y' + lambda2 sin(y) = lambda3 u``, state ``(y, y')``.

    :meth:`step` integrates over ``h`` with ``u`` held, by ``substeps``
    classical RK4 steps written out on scalars (no arrays in the hot path).
    """

    lambda1 = Param(1.0, "1/s", "viscous coefficient lambda1", low=0.0)
    lambda2 = Param(1.0, "rad/s2", "gravity coefficient lambda2")
    lambda3 = Param(1.0, "rad/(N.m.s2)", "input coefficient lambda3")
    y0 = Param(0.0, "rad", "initial angle")
    dy0 = Param(0.0, "rad/s", "initial angular velocity")
    substeps = Param(1, "1", "RK4 substeps per communication step", low=1, high=10000)
    y_max = Param(1000.0, "rad", "divergence bound: |y| beyond it stops the run with an error", low=0.0, low_open=True)

    def __init__(self, **values):
        super().__init__(**values)
        self.l1, self.l2, self.l3 = self.lambda1, self.lambda2, self.lambda3
        self.y, self.dy = self.y0, self.dy0

    def rhs(self, y: float, dy: float, u: float) -> tuple[float, float]:
        return dy, self.l3 * u - self.l1 * dy - self.l2 * math.sin(y)

    def step(self, u: float, h: float) -> tuple[float, float]:
        y, v = self.y, self.dy
        l1, l2, f = self.l1, self.l2, self.l3 * u
        sin = math.sin
        dt = h / self.substeps
        half = 0.5 * dt
        sixth = dt / 6.0
        for _ in range(self.substeps):
            a1 = f - l1 * v - l2 * sin(y)
            y2, v2 = y + half * v, v + half * a1
            a2 = f - l1 * v2 - l2 * sin(y2)
            y3, v3 = y + half * v2, v + half * a2
            a3 = f - l1 * v3 - l2 * sin(y3)
            y4, v4 = y + dt * v3, v + dt * a3
            a4 = f - l1 * v4 - l2 * sin(y4)
            y += sixth * (v + 2.0 * v2 + 2.0 * v3 + v4)
            v += sixth * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        if not abs(y) <= self.y_max:
            raise _diverged("y (arm angle, rad)", y, self.y_max)
        self.y, self.dy = y, v
        return y, v


class NoisyNonlinearMap(Core):
    """[LNT] eq. (21): ``rho(k+1) = sin rho(k) + u(k) (5 + cos(rho(k) u(k)))``, ``y = rho + zeta``.

    The noise ``zeta(k)`` is uniform in ``[-noise, noise]``, drawn from
    ``numpy.random.default_rng(seed)`` in blocks (one draw per sample, in
    order, so the sequence does not depend on the block size).
    """

    BLOCK = 4096

    noise = Param(0.1, "1", "noise bound: zeta uniform in [-noise, noise]", low=0.0)
    seed = Param(1, "1", "random seed of the measurement noise", low=0)
    rho0 = Param(0.0, "1", "initial state rho(0)")
    y_max = Param(1e6, "1", "divergence bound: |rho| beyond it stops the run with an error", low=0.0, low_open=True)

    def __init__(self, **values):
        super().__init__(**values)
        self.rng = np.random.default_rng(self.seed)
        self.block = np.empty(self.BLOCK)
        self.i = self.BLOCK
        self.rho = self.rho0
        self.zeta = self._draw()
        self.y = self.rho + self.zeta

    def _draw(self) -> float:
        if self.i >= self.BLOCK:
            self.rng.random(out=self.block)
            self.block *= 2.0 * self.noise
            self.block -= self.noise
            self.i = 0
        z = float(self.block[self.i])
        self.i += 1
        return z

    def step(self, u: float) -> tuple[float, float]:
        rho = self.rho
        rho = math.sin(rho) + u * (5.0 + math.cos(rho * u))
        if not abs(rho) <= self.y_max:
            raise _diverged("rho (noise-free output)", rho, self.y_max)
        self.rho = rho
        self.zeta = self._draw()
        self.y = rho + self.zeta
        return self.y, rho


class TransferFunction(Core):
    """Continuous SISO ``G(s) = b(s)/a(s)``, strictly proper, exact ZOH per communication step.

    ``b``, ``a`` are coefficient sequences in **ascending** powers of s
    (``b[0]`` the constant term); trailing zeros are ignored.  The state-space
    realisation is ``scipy.signal.tf2ss``; for each step size ``h`` met, the
    exact zero-order-hold pair ``(Ad, Bd)`` comes from
    ``scipy.signal.cont2discrete(..., method="zoh")`` and is cached.  The output
    ``y = C x`` depends only on the state (strictly proper).

    The state ``x`` is a list of plain floats and :meth:`step` forms ``x(k+1) = Ad x(k) +
    Bd u(k)`` and ``y = C x(k+1)`` with sums in index order (issue 18: the four numpy calls of
    a 4th-order step cost more than the arithmetic; a BLAS product fuses multiply-adds, so
    its last bits depend on the CPU's kernel, these do not).
    """

    b = Param((5.0, 10.0, 10.0, 1.0, 0.0, 0.0, 0.0, 0.0), "1", "numerator coefficient of s^(i-1)")
    a = Param((2.0, 5.0, 25.0, 15.0, 1.0, 0.0, 0.0, 0.0), "1", "denominator coefficient of s^(i-1)")
    y_max = Param(1e6, "1", "divergence bound: |y| beyond it stops the run with an error", low=0.0, low_open=True)

    def __init__(self, **values):
        super().__init__(**values)
        from scipy.signal import tf2ss

        b = np.trim_zeros(self.b, "b")
        a = np.trim_zeros(self.a, "b")
        if a.size < 2:
            raise ValueError("the denominator must have degree >= 1")
        if b.size >= a.size:
            raise ValueError(f"G(s) must be strictly proper: numerator degree {max(b.size - 1, 0)} "
                             f">= denominator degree {a.size - 1}")
        self.num = b[::-1].copy() if b.size else np.zeros(1)
        self.den = a[::-1].copy()
        A, B, C, D = tf2ss(self.num, self.den)
        self.A, self.B, self.C = A, B[:, 0].copy(), C[0].copy()
        self.c = self.C.tolist()
        self.x = [0.0] * A.shape[0]
        self.four = A.shape[0] == 4         # 4th order ([LNT] eq. 18): the sums written out in step
        self._zoh: dict[float, tuple[np.ndarray, np.ndarray]] = {}
        self._h = None                      # the step size of the plain-float pair below
        self._rows: list = []               # (row i of Ad, Bd_i) as plain floats
        self.y = 0.0

    def discretise(self, h: float) -> tuple[np.ndarray, np.ndarray]:
        pair = self._zoh.get(h)
        if pair is None:
            from scipy.signal import cont2discrete

            n = self.A.shape[0]
            Ad, Bd, _, _, _ = cont2discrete((self.A, self.B.reshape(n, 1), self.C.reshape(1, n),
                                             np.zeros((1, 1))), h, method="zoh")
            pair = (np.ascontiguousarray(Ad), np.ascontiguousarray(Bd[:, 0]))
            self._zoh[h] = pair
        return pair

    def dc_gain(self) -> float:
        return float(self.num[-1] / self.den[-1])

    def _advance(self, x: list, u: float) -> tuple[list, float]:
        """``x(k+1) = Ad x(k) + Bd u(k)`` and ``y = C x(k+1)`` for any order, sums in index order
        (the step size of the last :meth:`step`)."""
        xn = []
        for row in self._rows:
            s = 0.0
            for a, xj in zip(row, x):
                s += a * xj                     # sum_j Ad_ij x_j (zip stops before Bd_i)
            xn.append(s + row[-1] * u)
        y = 0.0
        for c, xj in zip(self.c, xn):
            y += c * xj                         # C x(k+1)
        return xn, y

    def step(self, u: float, h: float) -> float:
        """``x(k+1) = Ad x(k) + Bd u(k)`` (exact ZOH of ``x' = A x + B u``), returns ``y = C x(k+1)``.

        Each sum runs over its index in order from +0.0: ``x_i(k+1) = Ad_i1 x_1 + ... + Ad_in
        x_n + Bd_i u``.  A 4th-order plant ([LNT] eq. 18) has the same sums written out (no
        inner loop; the same numbers, ``tests/test_lnt_cores.py``).
        """
        if h != self._h:
            Ad, Bd = self.discretise(h)
            self._rows = [tuple(row) + (b,) for row, b in zip(Ad.tolist(), Bd.tolist())]   # (Ad_i., Bd_i)
            self._h = h
        x = self.x
        if self.four:
            x1, x2, x3, x4 = x
            xn = [0.0 + a1 * x1 + a2 * x2 + a3 * x3 + a4 * x4 + b * u for a1, a2, a3, a4, b in self._rows]
            c1, c2, c3, c4 = self.c
            y1, y2, y3, y4 = xn
            y = 0.0 + c1 * y1 + c2 * y2 + c3 * y3 + c4 * y4
        else:
            xn, y = self._advance(x, u)
        self.x = xn
        if not abs(y) <= self.y_max:
            raise _diverged("y (transfer-function output)", y, self.y_max)
        self.y = y
        return y
