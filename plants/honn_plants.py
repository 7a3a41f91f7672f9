"""Plants of Shafiq & Butt 2011 [SB11] (cores; facades in :mod:`aicosim.plants.honn_plants_fmu`).

[SB11] M. Shafiq, N.R. Butt, IJCAS 9(3) (2011) 489-496.  Readings of the garbled
equations are those of ``docs/models.md`` (``#hammerstein-plant``,
``#dc-motor-speed-model``, ``#scalar-nonlinear-plant``).

* :class:`Hammerstein` - eqs. (32)-(33), discrete, the cubic reading of (33).
* :class:`DCMotorSpeed` - eq. (34), discrete, coefficients K1..K5 from the motor
  parameters by the consistent discretisation of ``docs/models.md#dc-motor-speed-model``
  (:func:`dc_motor_coefficients`); the printed formulas
  (:func:`dc_motor_coefficients_as_printed`) are dimensionally inconsistent and
  give an unstable pole (1.23 at Ts = 10 ms).
* :class:`ScalarNonlinear` - eq. (38), continuous time, RK4 with the input held.

Every plant here has an optional additive step disturbance at its output,
``y = y_plant + d_value [t >= d_time]`` (the d(t) of Fig. 3 and eq. (26)); the
dynamics are those of the undisturbed plant.

Timing: a discrete plant reads ``u_k`` at ``t_k`` and advances one sample, so its
output after the step is ``y_{k+1} = f(y_k, ..., u_k, u_{k-1}, ...)``: the output at
``t`` responds to ``u(t-1)`` first, the one-sample delay the U-model of [SB11]
assumes (eq. 10: a polynomial in ``u(t-1)``).
"""
from __future__ import annotations

import math

import numpy as np

from aicosim.core import Core, ModelError, Param

__all__ = ["Hammerstein", "hammerstein_x", "DCMotorSpeed", "dc_motor_coefficients",
           "dc_motor_coefficients_as_printed", "ScalarNonlinear", "scalar_rhs", "OutputStep"]


class OutputStep:
    """Additive output disturbance ``d_value`` from ``d_time`` on (negative time: none).

    It is on from ``d_time`` less a relative 1e-9 (a time grid that reaches ``d_time`` only up to
    rounding still switches at that step); the threshold is computed once.
    """

    def __init__(self, d_time: float = -1.0, d_value: float = 0.0):
        self.d_time = math.inf if d_time < 0 else float(d_time)
        self.d_value = float(d_value)
        self.t_on = math.inf if d_time < 0 else self.d_time - 1e-9 * max(1.0, abs(self.d_time))

    def __call__(self, t: float) -> float:
        return self.d_value if t >= self.t_on else 0.0


def hammerstein_x(u: float) -> float:
    """Static nonlinearity of eq. (33), cubic reading: ``x = 1 + u - u^2 + 0.2 u^3``."""
    return 1.0 + u - u * u + 0.2 * u * u * u


class Hammerstein(Core):
    """[SB11] eqs. (32)-(33): ``y(t) = 0.5 y(t-1) + x(t-1) + 0.1 x(t-2)``, ``x = 1 + u - u^2 + 0.2 u^3``.

    Reading of (33) (``docs/models.md#hammerstein-plant``): the dump shows ``1 + u(t) - u(t) + 0.2u(t)``
    with two stray superscripts "2"; the cubic reading is taken (odd order, third-order
    HONN).  ``step(u_k)`` returns ``y_{k+1}``.  ``y0`` is ``y(0)``; ``u0`` the input
    before the start (``x(-1) = x(u0)``).
    """

    y0 = Param(0.0, "1", "initial output y(0)")
    u0 = Param(0.0, "1", "input before the start (x(-1) = x(u0))")
    a = Param(0.5, "1", "coefficient of y(t-1), eq. (32)")
    b0 = Param(1.0, "1", "coefficient of x(t-1), eq. (32)")
    b1 = Param(0.1, "1", "coefficient of x(t-2), eq. (32)")

    def __init__(self, **values):
        super().__init__(**values)
        self.y = self.y0
        self.x_prev = hammerstein_x(self.u0)    # x(k-1)

    def step(self, u: float) -> float:
        x = hammerstein_x(float(u))
        y = self.a * self.y + self.b0 * x + self.b1 * self.x_prev
        if not math.isfinite(y):
            raise ModelError(f"Hammerstein plant output became {y} (input u = {u!r})")
        self.y, self.x_prev = y, x
        return y


def dc_motor_coefficients(Ra, La, J, D, K, xi, Ts) -> np.ndarray:
    """K1..K5 of eq. (34) by the consistent discretisation of ``docs/models.md#dc-motor-speed-model``.

    From ``La J w'' + (Ra J + La D) w' + (Ra D + K^2) w = K v_a - Ra T_L - La dT_L/dt``,
    ``T_L = xi w^2 sign(w)``, with ``w''`` by a second difference and ``w'``, ``dT_L/dt``
    by backward differences, multiplied through by Ts^2::

        Delta = La J + Ts (Ra J + La D)
        K1 = [2 La J + Ts (Ra J + La D) - Ts^2 (Ra D + K^2)] / Delta
        K2 = -La J / Delta
        K3 = -xi Ts (La + Ra Ts) / Delta
        K4 = +xi Ts La / Delta
        K5 = K Ts^2 / Delta
    """
    delta = La * J + Ts * (Ra * J + La * D)
    return np.array([
        (2 * La * J + Ts * (Ra * J + La * D) - Ts ** 2 * (Ra * D + K ** 2)) / delta,
        -La * J / delta,
        -xi * Ts * (La + Ra * Ts) / delta,
        xi * Ts * La / delta,
        K * Ts ** 2 / delta,
    ])


def dc_motor_coefficients_as_printed(Ra, La, J, D, K, xi, Ts) -> np.ndarray:
    """K1..K5 exactly as printed under eq. (34) of [SB11] (for comparison only).

    ``den = La J + 2 Ra J + 2 La D``; ``K1 = 2 (La J + Ra J + La D - Ra D Ts + K^2 Ts)/den``,
    ``K2 = -La J/den``, ``K3 = 2 xi (La + Ra Ts)/den``, ``K4 = 2 xi La/den``,
    ``K5 = 2 K Ts/den``.  Dimensionally inconsistent (terms in kg m^2 H added to terms
    in kg m^2 Ohm); powers of Ts and signs were lost.  With the candidate motor
    parameters it has a pole at 1.23 for Ts = 10 ms: unstable.
    """
    den = La * J + 2 * Ra * J + 2 * La * D
    return np.array([
        2 * (La * J + Ra * J + La * D - Ra * D * Ts + K ** 2 * Ts) / den,
        -La * J / den,
        2 * xi * (La + Ra * Ts) / den,
        2 * xi * La / den,
        2 * K * Ts / den,
    ])


class DCMotorSpeed(Core):
    """[SB11] eq. (34) (after Rubaai & Kotaru 2000): DC motor speed, discrete.

    ``w(n+1) = K1 w(n) + K2 w(n-1) + K3 sign(w(n)) w(n)^2 + K4 sign(w(n-1)) w(n-1)^2 + K5 v_a(n)``,
    K1..K5 (``coefficients``) from the motor parameters and the sample time by
    :func:`dc_motor_coefficients`.  ``step(v_a)`` returns ``w(n+1)``.  Defaults: the
    Weerasooriya/Rubaai candidate set (``docs/models.md#dc-motor-speed-model``).
    """

    Ra = Param(7.56, "Ohm", "armature resistance", low=0.0, low_open=True)
    La = Param(0.055, "H", "armature inductance", low=0.0, low_open=True)
    J = Param(0.068, "kg.m2", "rotor inertia", low=0.0, low_open=True)
    D = Param(0.03475, "N.m.s/rad", "viscous friction constant", low=0.0)
    K = Param(3.475, "N.m/A", "torque (= back-emf) constant", low=0.0, low_open=True)
    xi = Param(0.0039, "N.m.s2", "load torque constant, T_L = xi w^2 sign(w)", low=0.0)
    Ts = Param(0.01, "s", "sample time of the discretisation (= communication step)", low=0.0, low_open=True)
    w0 = Param(0.0, "rad/s", "initial speed (w(0) = w(-1))")

    def __init__(self, **values):
        super().__init__(**values)
        self.coefficients = dc_motor_coefficients(self.Ra, self.La, self.J, self.D, self.K, self.xi, self.Ts)
        self._k = tuple(self.coefficients.tolist())     # the same numbers as floats: no numpy scalar per product
        self.w = self.w0
        self.w_prev = self.w0

    def step(self, v: float) -> float:
        K1, K2, K3, K4, K5 = self._k
        w, wp = self.w, self.w_prev
        w_new = K1 * w + K2 * wp + K3 * abs(w) * w + K4 * abs(wp) * wp + K5 * float(v)
        if not math.isfinite(w_new):
            raise ModelError(f"DC motor speed became {w_new} (terminal voltage {v!r} V)")
        self.w_prev, self.w = w, w_new
        return w_new


def scalar_rhs(y: float, u: float) -> float:
    """Right-hand side of eq. (38): ``y' = u - 0.1 log(|y| + 0.1) - 0.1 y^2``."""
    return u - 0.1 * math.log(abs(y) + 0.1) - 0.1 * y * y


class ScalarNonlinear(Core):
    """[SB11] eq. (38), continuous time: ``y' = u + phi(y)^T theta``, ``phi = [log(|y|+0.1), y^2]``, theta = [-0.1, -0.1].

    Reading (``docs/models.md#scalar-nonlinear-plant``): the dump drops the dot (eq. 35 is Krstic's
    scalar example ``y' = u + phi(y)^T theta``) and the bars of ``|y|``; log is natural.
    Integrated over the communication step with the input held (zero-order hold)
    by ``substeps`` classical RK4 steps.

    Only locally stable: the stable equilibrium for u = 0 is y = +0.599, the unstable
    one y = -0.599; below the unstable equilibrium of the held input the ``-0.1 y^2``
    term drives y to minus infinity in finite time.  The core raises
    :class:`~aicosim.core.ModelError` when ``|y|`` exceeds ``y_limit`` (the escape is
    then a few milliseconds away: from ``y = -y_limit`` it takes about ``10/y_limit``
    seconds), instead of letting the arithmetic overflow.
    """

    y0 = Param(0.0, "1", "initial output y(0)")
    substeps = Param(2, "1", "RK4 substeps per communication step", low=1, high=10000)
    y_limit = Param(1e3, "1", "|y| beyond which the finite escape is reported", low=1.0)

    def __init__(self, **values):
        super().__init__(**values)
        self.y = self.y0
        self.n = self.substeps
        self.t = 0.0

    def step(self, u: float, h: float) -> float:
        """``substeps`` classical RK4 steps of eq. (38) over ``h``, ``u`` held.

        Plain floats (the state is one number): the operations of :func:`aicosim.core.rk4_substeps`
        in its order, ``y + dt/6 (k1 + 2 k2 + 2 k3 + k4)``, so the same numbers.
        """
        u = float(u)
        dt = h / self.n
        half, sixth = 0.5 * dt, dt / 6.0
        f, lim = scalar_rhs, self.y_limit
        y = self.y
        for _ in range(self.n):
            k1 = f(y, u)
            k2 = f(y + half * k1, u)
            k3 = f(y + half * k2, u)
            k4 = f(y + dt * k3, u)
            y = y + sixth * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            if not abs(y) <= lim:
                raise ModelError(
                    f"finite escape: y = {y:.6g} left [-{lim:g}, {lim:g}] within the step "
                    f"from t = {self.t:.6g} s (held u = {u:.6g}); eq. (38) is only locally stable, states "
                    f"below its unstable equilibrium (-0.599 for u = 0) escape to -inf in finite time")
        self.y = y
        self.t += h
        return y
