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

import math

import numpy as np

from aicosim.core import Core, ModelError, Param, per_channel

__all__ = ["PID", "NonlinearPID", "AdaptivePD", "fal", "ANTI_WINDUP", "P_MAX"]

ANTI_WINDUP = {0: "none", 1: "clamp", 2: "back"}

#: Largest number of channels ``p`` of the [A10] controllers; per-channel parameters are
#: ``P_MAX``-vectors of which the first ``p`` elements are used (an FMU registers all of them).
P_MAX = 4


def _channels(default: float, unit: str, description: str, **limits) -> Param:
    """A per-channel parameter: ``P_MAX`` elements, the first ``p`` used (:func:`_use_channels`)."""
    return Param((default,) * P_MAX, unit, description, **limits)


def _use_channels(core: Core, *names: str) -> None:
    """Replace each named per-channel parameter of ``core`` by its first ``core.p`` elements."""
    for name in names:
        setattr(core, name, per_channel(getattr(core, name), core.p, f"{type(core).__name__} {name}"))


def fal(x: np.ndarray, a: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Han's ``fal`` function (element-wise)."""
    x = np.asarray(x, float)
    ax = np.abs(x)
    lin = x / np.power(d, 1.0 - a)
    return np.where(ax > d, np.power(np.maximum(ax, d), a) * np.sign(x), lin)


def _finite(r, y, what: str) -> tuple[np.ndarray, np.ndarray]:
    """``r``, ``y`` as float arrays; :class:`ModelError` naming ``what`` if one is not finite."""
    r, y = np.asarray(r, float), np.asarray(y, float)
    if not (np.all(np.isfinite(r)) and np.all(np.isfinite(y))):
        raise ModelError(f"non-finite input to {what}: r={r}, y={y}")
    return r, y


def _finite_floats(r, y, p: int, what: str) -> tuple[list, list]:
    """The first ``p`` elements of ``r``, ``y`` as lists of floats; :class:`ModelError` naming ``what`` if one
    is not finite (the plain-float form of :func:`_finite`)."""
    r, y = [*map(float, r[:p])], [*map(float, y[:p])]
    # one test for all: a non-finite element makes the sum non-finite (so does an overflow of finite
    # ones, which the element test then lets pass)
    if not math.isfinite(sum(r) + sum(y)) and not all(map(math.isfinite, r + y)):
        raise ModelError(f"non-finite input to {what}: r={np.array(r)}, y={np.array(y)}")
    return r, y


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


class _FloatDerivative:
    """:class:`_Derivative` on lists of floats (``p`` <= 4: numpy's per-call cost would dominate), element by
    element the same operations: ``d_k = (tf d_{k-1} + (v_k - v_{k-1})) / (tf + h)``."""

    def __init__(self, p: int, tf):
        self.tf = [float(v) for v in tf]
        self.prev = [0.0] * p
        self.d = [0.0] * p
        self.started = False

    def step(self, v: list, h: float) -> list:
        if not self.started:
            self.prev = list(v)
            self.started = True
        self.d = [(tf * d + (vi - pv)) / (tf + h) for tf, d, vi, pv in zip(self.tf, self.d, v, self.prev)]
        self.prev = list(v)
        return self.d


def _diagonal(G: np.ndarray) -> list | None:
    """The diagonal of ``G`` as floats if every other element is zero, else None."""
    if np.count_nonzero(G - np.diag(np.diag(G))):
        return None
    return np.diag(G).tolist()


class PID(Core):
    """Discrete PID on ``p`` channels with decoupling matrix, anti-windup and filtered derivative.

    Per-channel parameters are ``P_MAX``-vectors (a single value: every channel); ``G`` is the
    ``P_MAX x P_MAX`` row-major matrix whose upper-left ``p x p`` block is used (or ``p x p``
    elements).  The output is ``u0 + clip(v, u_min - u0, u_max - u0)``, ``v`` the PID law.

    The law is computed on lists of floats, channel by channel (the module docstring's equations,
    each element with the operations and order the vectorised form had).  ``G (r - y)`` stays a
    numpy product when ``G`` has off-diagonal elements (its sums are BLAS's, fused multiply-adds
    included; ``G.dot``, the same gemv as ``G @`` at half its call overhead); with a diagonal ``G``
    (the identity by default) it is ``G_ii (r_i - y_i)``, which is the same number.  State and
    results (``I``, ``e``, ``v``, ``u``) are lists.
    """

    p = Param(2, "1", "channels in use", low=1, high=P_MAX)
    kp = _channels(1.0, "1", "proportional gain")
    ki = _channels(0.0, "1/s", "integral gain")
    kd = _channels(0.0, "s", "derivative gain")
    tf = _channels(0.01, "s", "derivative filter time constant", low=0.0, low_open=True)
    u_min = _channels(-10.0, "1", "lower output limit")
    u_max = _channels(10.0, "1", "upper output limit")
    u0 = _channels(0.0, "1", "output bias (operating point)")
    tt = _channels(0.1, "s", "tracking time constant of back-calculation anti-windup", low=0.0, low_open=True)
    G = Param(tuple(np.eye(P_MAX).ravel()), "1", "decoupling matrix, 4x4 row-major")
    anti_windup = Param(2, "1", "anti-windup", choices=dict(ANTI_WINDUP))
    d_on_measurement = Param(False, None, "derivative of -G y instead of the error")

    def __init__(self, **values):
        super().__init__(**values)
        p = self.p
        _use_channels(self, "kp", "ki", "kd", "tf", "u_min", "u_max", "u0", "tt")
        G = self.G
        if G.size not in (p * p, P_MAX * P_MAX):
            raise ValueError(f"PID G: {G.size} values, expected p*p = {p * p} or {P_MAX * P_MAX} (row-major)")
        self.G = G.reshape(p, p) if G.size == p * p else G.reshape(P_MAX, P_MAX)[:p, :p]
        self._g = _diagonal(self.G)           # G's diagonal when it is diagonal: no numpy product needed
        self.lo, self.hi = self.u_min - self.u0, self.u_max - self.u0     # limits of the PID law v
        self.mode = ANTI_WINDUP[self.anti_windup]
        self._back, self._clamp = self.mode == "back", self.mode == "clamp"
        # per-channel constants as floats: (kp, ki h is formed per step as ki * h, kd, lo, hi, u0, tt, tf)
        self._chan = list(zip(*(a.tolist() for a in (self.kp, self.ki, self.kd, self.lo, self.hi, self.u0,
                                                      self.tt, self.tf))))
        self.I = [0.0] * p
        self.D = [0.0] * p                    # filtered derivative s/(1 + tf s) of the signal (before kd)
        self.D_prev: list | None = None       # that signal at the last sample (None: no sample yet, no kick)
        self.e = [0.0] * p
        self.v = [0.0] * p
        self.u = [u0 + min(max(0.0, lo), hi) for lo, hi, u0 in zip(self.lo.tolist(), self.hi.tolist(),
                                                                      self.u0.tolist())]

    def _times_G(self, v: list) -> list:
        """``G v`` (see the class docstring for why both forms give the same number)."""
        g = self._g
        if g is not None:
            return [gi * vi for gi, vi in zip(g, v)]
        return self.G.dot(v).tolist()

    def step(self, r, y, h: float) -> list:
        r, y = _finite_floats(r, y, self.p, "the PID")
        g = self._g
        if g is None:
            e = self.G.dot([ri - yi for ri, yi in zip(r, y)]).tolist()
        else:
            e = [gi * (ri - yi) for gi, ri, yi in zip(g, r, y)]
        dsig = [-v for v in self._times_G(y)] if self.d_on_measurement else e     # the derivative's signal
        prev = dsig if self.D_prev is None else self.D_prev
        back, clamp = self._back, self._clamp
        I_new, D_new, vs, us = [], [], [], []
        for (kp, ki, kd, lo, hi, u0, tt, tf), ei, Ii, di, si, pi in zip(self._chan, e, self.I, self.D, dsig, prev):
            di = (tf * di + (si - pi)) / (tf + h)                   # filtered derivative (as _FloatDerivative)
            v = kp * ei + Ii + kd * di
            u = hi if v > hi else (lo if v < lo else v)            # clip(v, lo, hi)
            if back:
                Ii = Ii + ki * h * ei + (h / tt) * (u - v)
            elif not clamp or not ((v > hi and ei * ki > 0) or (v < lo and ei * ki < 0)):
                Ii = Ii + ki * h * ei                               # (clamp: hold while pushing)
            I_new.append(Ii)
            D_new.append(di)
            vs.append(v)
            us.append(u0 + u)
        self.I, self.D, self.D_prev, self.e, self.v, self.u = I_new, D_new, dsig, e, vs, us
        return us


class NonlinearPID(Core):
    """Han's nonlinear PID (see the module docstring) on ``p`` independent channels (parameters as :class:`PID`)."""

    p = Param(2, "1", "channels in use", low=1, high=P_MAX)
    kp = _channels(1.0, "1", "proportional gain")
    ki = _channels(0.0, "1/s", "integral gain")
    kd = _channels(0.0, "s", "derivative gain")
    a_p = _channels(0.5, "1", "fal exponent of the error", low=0.0, low_open=True)
    a_i = _channels(0.5, "1", "fal exponent of the error integral", low=0.0, low_open=True)
    a_d = _channels(1.5, "1", "fal exponent of the error derivative", low=0.0, low_open=True)
    delta = _channels(0.05, "1", "linear zone half-width of fal", low=0.0, low_open=True)
    tf = _channels(0.02, "s", "derivative filter time constant", low=0.0, low_open=True)
    u_min = _channels(-10.0, "1", "lower output limit")
    u_max = _channels(10.0, "1", "upper output limit")

    def __init__(self, **values):
        super().__init__(**values)
        p = self.p
        _use_channels(self, "kp", "ki", "kd", "a_p", "a_i", "a_d", "delta", "tf", "u_min", "u_max")
        # per channel as floats: gains, delta^(1 - a) of fal's linear zone (numpy's pow, as fal has it)
        self._chan = list(zip(*(v.tolist() for v in (
            self.kp, self.ki, self.kd, self.a_p, self.a_i, self.a_d, self.delta, self.u_min, self.u_max,
            np.power(self.delta, 1.0 - self.a_p), np.power(self.delta, 1.0 - self.a_i),
            np.power(self.delta, 1.0 - self.a_d)))))
        self.E = [0.0] * p
        self.deriv = _FloatDerivative(p, self.tf)
        self.e = [0.0] * p
        self.u = np.clip(np.zeros(p), self.u_min, self.u_max).tolist()

    def step(self, r, y, h: float) -> list:
        """``u = kp fal(e) + ki fal(E) + kd fal(e')`` per channel, on floats with the numbers of :func:`fal`:
        ``x / delta^(1 - a)`` inside the linear zone, ``sign(x) |x|^a`` outside, the powers from one
        numpy call (its pow is not ``math.pow`` in the last bit)."""
        r, y = _finite_floats(r, y, self.p, "the nonlinear PID")
        e = [ri - yi for ri, yi in zip(r, y)]
        de = self.deriv.step(e, h)
        chans = self._chan
        args = []                                   # (value, its fal exponent, delta, delta^(1-a))
        for (kp, ki, kd, ap, ai, ad, d, lo, hi, lp, li, ld), ei, Ei, di in zip(chans, e, self.E, de):
            args += [(ei, ap, d, lp), (Ei, ai, d, li), (di, ad, d, ld)]
        outside = [i for i, (x, a, d, _) in enumerate(args) if abs(x) > d]
        f = [x / lin for x, _, _, lin in args]
        if outside:
            pw = np.power([abs(args[i][0]) for i in outside], [args[i][1] for i in outside]).tolist()
            for i, v in zip(outside, pw):
                f[i] = v if args[i][0] > 0 else -v  # |x|^a sign(x)
        E_new, us = [], []
        for c, (kp, ki, kd, ap, ai, ad, d, lo, hi, lp, li, ld) in enumerate(chans):
            ei, Ei = e[c], self.E[c]
            v = kp * f[3 * c] + ki * f[3 * c + 1] + kd * f[3 * c + 2]
            u = hi if v > hi else (lo if v < lo else v)            # clip(v, u_min, u_max)
            pushing = (v > hi and ei > 0) or (v < lo and ei < 0)
            E_new.append(Ei if pushing else Ei + h * ei)
            us.append(u)
        self.E, self.e, self.u = E_new, e, us
        return us


class AdaptivePD(Core):
    """Decentralised Slotine-Li adaptive PD (see the module docstring) on ``p`` joints (parameters as :class:`PID`).

    ``Gamma`` of joint i is ``diag(gamma_J, gamma_b, gamma_k, gamma_d)``; ``a0`` (keyword, p x 4,
    not an FMU parameter) the initial estimates, zero by default.
    """

    N_REG = 4

    p = Param(2, "1", "joints in use", low=1, high=P_MAX)
    kD = _channels(1.0, "1", "gain on the sliding variable s (V per rad/s)", low=0.0)
    lam = _channels(10.0, "1/s", "lambda: s = q' + lambda (q - q_d)", low=0.0, low_open=True)
    gamma_J = _channels(0.0, "1", "adaptation gain of the inertia term", low=0.0)
    gamma_b = _channels(0.0, "1", "adaptation gain of the damping term", low=0.0)
    gamma_k = _channels(0.0, "1", "adaptation gain of the stiffness term", low=0.0)
    gamma_d = _channels(0.0, "1", "adaptation gain of the bias term", low=0.0)
    tf = _channels(0.02, "s", "velocity filter time constant", low=0.0, low_open=True)
    u_min = _channels(-10.0, "1", "lower output limit")
    u_max = _channels(10.0, "1", "upper output limit")

    def __init__(self, *, a0=None, **values):
        super().__init__(**values)
        p = self.p
        _use_channels(self, "kD", "lam", "gamma_J", "gamma_b", "gamma_k", "gamma_d", "tf", "u_min", "u_max")
        self.gamma = np.stack([self.gamma_J, self.gamma_b, self.gamma_k, self.gamma_d], axis=1)
        a = np.zeros((p, self.N_REG)) if a0 is None else np.array(a0, float).reshape(p, self.N_REG)
        self.a = a.tolist()                 # estimates per joint [J, b, k, d], lists of floats
        self._chan = list(zip(self.lam.tolist(), self.kD.tolist(), self.u_min.tolist(), self.u_max.tolist(),
                              self.gamma.tolist()))
        self.deriv = _FloatDerivative(p, self.tf)
        self.s = [0.0] * p
        self.e = [0.0] * p
        self.u = np.clip(np.zeros(p), self.u_min, self.u_max).tolist()

    def step(self, r, y, h: float) -> list:
        """The law of the module docstring per joint on floats, with the numbers of its vectorised form
        (``Y a^`` summed as numpy's einsum sums four products: even and odd terms apart, then added)."""
        r, y = _finite_floats(r, y, self.p, "the adaptive PD")
        qd_all = self.deriv.step(y, h)
        a_new, ss, us, es = [], [], [], []
        z = 0.0                                  # sum of (v - v) over the new estimates: 0 iff all finite
        for (lam, kD, lo, hi, gam), ri, yi, qd, ai in zip(self._chan, r, y, qd_all, self.a):
            qt = yi - ri
            s = qd + lam * qt
            Y = (-lam * qd, -lam * qt, yi, 1.0)              # [q_r'', q_r', q, 1]
            v = (Y[0] * ai[0] + Y[2] * ai[2]) + (Y[1] * ai[1] + Y[3] * ai[3]) - kD * s
            u = hi if v > hi else (lo if v < lo else v)      # clip(v, u_min, u_max)
            if u == v:                                       # adaptation stops while saturated
                ai = [ak - h * gk * Yk * s for ak, gk, Yk in zip(ai, gam, Y)]
                for ak in ai:
                    z += ak - ak
            a_new.append(ai)
            ss.append(s)
            us.append(u)
            es.append(ri - yi)
        if z != 0.0:
            raise ModelError("adaptive PD estimates became non-finite; lower gamma")
        self.a, self.s, self.e, self.u = a_new, ss, es, us
        return us
