"""Feedback controllers of Ali et al. 2010 ([A10]) and its Fig. 13 comparison (cores).

All three act on ``p`` channels with vectors ``r`` (set-points) and ``y`` (measurements) and
return the control ``u`` held over the next sample (discrete time, sample ``h``).

:class:`PID`
    The feedback part ``P_C`` of the LFFC ([A10] Fig. 2) and the PID baseline of Figs. 9 and
    11.  Error ``e = G (r - y)`` with a decoupling (gain) matrix ``G`` (identity: ``p``
    independent channels; otherwise the gain matrices are ``diag(kp) G``, ``diag(ki) G``,
    ``diag(kd) G``).  Per channel::

        u = kp e + I + D,   D(s) = kd s / (1 + tf s) on e (or on -G y),  backward Euler:
        D_k = tf/(tf + h) D_{k-1} + kd/(tf + h) (e_k - e_{k-1}),
        I_{k+1} = I_k + ki h e_k + (h / tt) (sat(u_k) - u_k)        (back-calculation)

    Anti-windup: ``none``, ``clamp`` (conditional integration: the integrator holds while the
    output is saturated and the error drives it further into saturation) or ``back``
    (back-calculation with tracking time ``tt``).  Output limits ``[u_min, u_max]``.

:class:`NonlinearPID`
    Han's nonlinear PID (J. Han, "Nonlinear PID controller", Acta Automatica Sinica 20(4)
    (1994) 487-490; J. Han, "From PID to active disturbance rejection control", IEEE TIE 56(3)
    (2009) 900-906, the ``fal`` nonlinear combination)::

        u = kp fal(e, a_p, d) + ki fal(E, a_i, d) + kd fal(e', a_d, d),
        fal(x, a, d) = |x|^a sign(x)  (|x| > d),   x / d^(1 - a)  (|x| <= d),

    ``E`` the integral of ``e`` (clamping anti-windup), ``e'`` the filtered derivative (as in the
    PID).  ``a < 1`` gives high gain at small errors and lower gain at large ones, ``a > 1`` the
    reverse (Han's choice ``a_p < 1 < a_d``).

:class:`AdaptivePD`
    Adaptive PD in the form of Slotine & Li ("On the adaptive control of robot manipulators",
    Int. J. Robotics Research 6(3) (1987) 49-59), decentralised: each joint is treated as the
    linear-in-parameters model ``J q'' + b q' + k q + d = u`` (inertia, damping including the
    motor back-EMF, stiffness of the load, bias; the coupling between joints is left to the
    feedback), with the set-point form of the reference (``q_d' = q_d'' = 0``)::

        q~ = q - q_d,   s = q' + lam q~,   q_r' = -lam q~,   q_r'' = -lam q',
        u  = Y a^ - kD s,   Y = [q_r'', q_r', q, 1],   a^' = -Gamma Y^T s,

    i.e. a PD law ``kD lam (q_d - q) - kD q'`` plus adaptive model-based compensation.  The
    velocity ``q'`` comes from the measured angle by the filtered difference ``tf``; the
    adaptation is integrated by forward Euler and stops while the output saturates.
"""
from __future__ import annotations


import numpy as np

from aicosim.core import Core, ModelError

__all__ = ["PID", "NonlinearPID", "AdaptivePD", "fal", "ANTI_WINDUP"]

ANTI_WINDUP = {0: "none", 1: "clamp", 2: "back"}


def fal(x: np.ndarray, a: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Han's ``fal`` function (element-wise)."""
    x = np.asarray(x, float)
    ax = np.abs(x)
    lin = x / np.power(d, 1.0 - a)
    return np.where(ax > d, np.power(np.maximum(ax, d), a) * np.sign(x), lin)


class _Derivative:
    """Filtered derivative ``s / (1 + tf s)``, backward Euler; no kick on the first sample."""

    def __init__(self, p: int, tf: np.ndarray):
        self.tf = np.asarray(tf, float)
        self.prev = np.zeros(p)
        self.d = np.zeros(p)
        self.started = False

    def step(self, v: np.ndarray, h: float) -> np.ndarray:
        if not self.started:
            self.prev = v.copy()
            self.started = True
        self.d = (self.tf * self.d + (v - self.prev)) / (self.tf + h)
        self.prev = v.copy()
        return self.d


class PID(Core):
    """Discrete PID on ``p`` channels with decoupling matrix, anti-windup and filtered derivative."""

    def __init__(self, p: int, *, kp, ki, kd, tf, u_min, u_max, G=None, anti_windup: str = "back",
                 tt=None, d_on_measurement: bool = False):
        super().__init__()
        self.p = int(p)
        vec = lambda v: np.broadcast_to(np.asarray(v, float), (self.p,)).copy()  # noqa: E731
        self.kp, self.ki, self.kd, self.tf = vec(kp), vec(ki), vec(kd), vec(tf)
        self.u_min, self.u_max = vec(u_min), vec(u_max)
        self.G = np.eye(self.p) if G is None else np.asarray(G, float).reshape(self.p, self.p)
        if anti_windup not in ANTI_WINDUP.values():
            raise ValueError(f"unknown anti-windup {anti_windup!r}")
        self.anti_windup = anti_windup
        if tt is None:
            tt = np.full(self.p, 1.0)
        self.tt = vec(tt)
        self.d_on_measurement = bool(d_on_measurement)
        self.I = np.zeros(self.p)
        self.deriv = _Derivative(self.p, self.tf)
        self.e = np.zeros(self.p)
        self.v = np.zeros(self.p)
        self.u = np.clip(np.zeros(self.p), self.u_min, self.u_max)

    def step(self, r, y, h: float) -> np.ndarray:
        r, y = np.asarray(r, float), np.asarray(y, float)
        if not (np.all(np.isfinite(r)) and np.all(np.isfinite(y))):
            raise ModelError(f"non-finite input to the PID: r={r}, y={y}")
        e = self.G @ (r - y)
        dsig = -(self.G @ y) if self.d_on_measurement else e
        D = self.kd * self.deriv.step(dsig, h)
        v = self.kp * e + self.I + D
        u = np.clip(v, self.u_min, self.u_max)
        if self.anti_windup == "back":
            self.I = self.I + self.ki * h * e + (h / self.tt) * (u - v)
        elif self.anti_windup == "clamp":
            pushing = ((v > self.u_max) & (e * self.ki > 0)) | ((v < self.u_min) & (e * self.ki < 0))
            self.I = np.where(pushing, self.I, self.I + self.ki * h * e)
        else:
            self.I = self.I + self.ki * h * e
        self.e, self.v, self.u = e, v, u
        return u


class NonlinearPID(Core):
    """Han's nonlinear PID (see the module docstring) on ``p`` independent channels."""

    def __init__(self, p: int, *, kp, ki, kd, a_p, a_i, a_d, delta, tf, u_min, u_max):
        super().__init__()
        self.p = int(p)
        vec = lambda v: np.broadcast_to(np.asarray(v, float), (self.p,)).copy()  # noqa: E731
        self.kp, self.ki, self.kd = vec(kp), vec(ki), vec(kd)
        self.a_p, self.a_i, self.a_d, self.delta = vec(a_p), vec(a_i), vec(a_d), vec(delta)
        self.u_min, self.u_max = vec(u_min), vec(u_max)
        self.E = np.zeros(self.p)
        self.deriv = _Derivative(self.p, vec(tf))
        self.e = np.zeros(self.p)
        self.u = np.clip(np.zeros(self.p), self.u_min, self.u_max)

    def step(self, r, y, h: float) -> np.ndarray:
        r, y = np.asarray(r, float), np.asarray(y, float)
        if not (np.all(np.isfinite(r)) and np.all(np.isfinite(y))):
            raise ModelError(f"non-finite input to the nonlinear PID: r={r}, y={y}")
        e = r - y
        de = self.deriv.step(e, h)
        v = (self.kp * fal(e, self.a_p, self.delta) + self.ki * fal(self.E, self.a_i, self.delta)
             + self.kd * fal(de, self.a_d, self.delta))
        u = np.clip(v, self.u_min, self.u_max)
        pushing = ((v > self.u_max) & (e > 0)) | ((v < self.u_min) & (e < 0))
        self.E = np.where(pushing, self.E, self.E + h * e)
        self.e, self.u = e, u
        return u


class AdaptivePD(Core):
    """Decentralised Slotine-Li adaptive PD (see the module docstring) on ``p`` joints."""

    N_REG = 4

    def __init__(self, p: int, *, kD, lam, gamma, tf, u_min, u_max, a0=None):
        super().__init__()
        self.p = int(p)
        vec = lambda v: np.broadcast_to(np.asarray(v, float), (self.p,)).copy()  # noqa: E731
        self.kD, self.lam, self.tf = vec(kD), vec(lam), vec(tf)
        self.gamma = np.broadcast_to(np.asarray(gamma, float), (self.p, self.N_REG)).copy()
        self.u_min, self.u_max = vec(u_min), vec(u_max)
        self.a = np.zeros((self.p, self.N_REG)) if a0 is None else np.array(a0, float).reshape(self.p, self.N_REG)
        self.deriv = _Derivative(self.p, self.tf)
        self.s = np.zeros(self.p)
        self.e = np.zeros(self.p)
        self.u = np.clip(np.zeros(self.p), self.u_min, self.u_max)

    def step(self, r, y, h: float) -> np.ndarray:
        r, y = np.asarray(r, float), np.asarray(y, float)
        if not (np.all(np.isfinite(r)) and np.all(np.isfinite(y))):
            raise ModelError(f"non-finite input to the adaptive PD: r={r}, y={y}")
        qd = self.deriv.step(y, h)
        qt = y - r
        s = qd + self.lam * qt
        Y = np.stack([-self.lam * qd, -self.lam * qt, y, np.ones(self.p)], axis=1)   # (p, 4)
        v = np.einsum("ij,ij->i", Y, self.a) - self.kD * s
        u = np.clip(v, self.u_min, self.u_max)
        free = (u == v)[:, None]
        self.a = np.where(free, self.a - h * self.gamma * Y * s[:, None], self.a)
        if not np.all(np.isfinite(self.a)):
            raise ModelError("adaptive PD estimates became non-finite; lower gamma")
        self.s, self.e, self.u = s, r - y, u
        return u
