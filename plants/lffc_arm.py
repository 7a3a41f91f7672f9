"""Two-link planar robot of Ali et al. 2010 ([A10] Sec. 5.1) with geared DC motors and elastic strings (cores).

Dynamics ([A10] eqs 42-43, horizontal plane so ``g(theta) = 0``), in the standard form of
``docs/models.md#two-link-arm`` (the printed M12 and C contain ``L2`` where ``Lc2`` belongs)::

    M11 = m1 Lc1^2 + I1 + m_e L1^2 + m2 (L1^2 + Lc2^2 + 2 L1 Lc2 cos th2) + I2 + Jm1
    M12 = M21 = m2 (Lc2^2 + L1 Lc2 cos th2) + I2
    M22 = m2 Lc2^2 + I2 + Jm2
    h   = m2 L1 Lc2 sin th2
    C   = [[-h th2', -h (th1' + th2')], [h th1', 0]]

    M(th) th'' + C(th, th') th' + F th' + lambda(t) tau_s(th) = tau_m

* ``m_e``: the elbow gearmotor and potentiometer as a point mass at the end of link 1.
* ``Jm_i``: rotor inertia reflected through the gear (``n^2 J_rotor``) on the output side;
  see ``docs/models.md#two-link-arm`` (assumption: small 27 mm and 12 mm gearmotors, rotor inertias of
  about 2e-7 and 3e-9 kg m^2 through 50:1 and 188:1 give 5e-4 and 1e-4 kg m^2).
* Geared DC motors (output-side model, armature inductance neglected)::

      i_i = (v_i - Ke_i th_i') / R_i,       tau_m,i = Ke_i i_i          (Kt = Ke in SI units)

  with ``Ke = 0.57, 1.9 V s/rad`` and ``R = 15, 85 Ohm`` (``docs/models.md#two-link-arm``: 12 V,
  no-load 21 and 6.3 rad/s, stall 0.45 and 0.27 N m).
* Elastic strings (``docs/models.md#two-link-arm``, assumption): a preloaded antagonistic pair acts as
  a torsional spring ``tau_s,i = k_i th_i + k3_i th_i^3`` ("tension increases with increasing
  rotation angle"); ``lambda(t)`` switches the load (0 = no load, 1 = strings attached).
* Joint limits: a hard, inelastic stop at ``+-theta_max_i`` (60 deg on the primary link,
  [A10] Sec. 5.1; 180 deg on the secondary): the angle is held at the stop and the velocity
  into the stop is set to zero, after each integration substep.

Integration: fixed-substep RK4 over the communication step with the voltages held (ZOH),
checked against ``scipy.integrate.solve_ivp`` in the tests.
"""
from __future__ import annotations

import math

import numpy as np

from aicosim.core import Core, ModelError, Param

__all__ = ["ArmParameters", "TwoLinkArm", "inverse_kinematics", "forward_kinematics", "WorkspaceError"]


class ArmParameters(Core):
    """Mechanical and motor data (defaults: ``docs/models.md#two-link-arm``), by keyword.

    Vectors are per joint (link) i = 1, 2 and are kept as tuples of floats; the joint stops
    are declared in degrees (``theta_max``) and kept in radians as ``theta_stop``.
    """

    L1 = Param(0.30, "m", "length of the primary link (paper: 0.30)", low=0.0, low_open=True)
    L2 = Param(0.19, "m", "length of the secondary link (paper: 0.19)", low=0.0, low_open=True)
    m1 = Param(0.131, "kg", "mass of link 1", low=0.0)
    Lc1 = Param(0.15, "m", "joint 1 to centre of mass of link 1", low=0.0)
    I1 = Param(9.8e-4, "kg.m2", "inertia of link 1 about its centre of mass", low=0.0)
    m_e = Param(0.05, "kg", "elbow motor + potentiometer, point mass at L1", low=0.0)
    m2 = Param(0.023, "kg", "mass of link 2", low=0.0)
    Lc2 = Param(0.095, "m", "joint 2 to centre of mass of link 2", low=0.0)
    I2 = Param(6.8e-5, "kg.m2", "inertia of link 2 about its centre of mass", low=0.0)
    Jm = Param((5e-4, 1e-4), "kg.m2", "reflected rotor inertia of motor i (output side)", low=0.0)
    F = Param((0.02, 0.01), "N.m.s/rad", "viscous friction of joint i", low=0.0)
    Ke = Param((0.57, 1.9), "V.s/rad", "motor constant of motor i, output side (Kt = Ke)", low=0.0, low_open=True)
    R = Param((15.0, 85.0), "Ohm", "armature resistance of motor i", low=0.0, low_open=True)
    k = Param((0.11, 0.044), "N.m/rad", "linear stiffness of the strings on joint i", low=0.0)
    k3 = Param((0.022, 0.0088), "N.m/rad", "cubic stiffness of the strings on joint i (N m/rad^3)", low=0.0)
    theta_max = Param((60.0, 180.0), "deg", "joint stop at +-theta_max", low=0.0, low_open=True)

    def __init__(self, **values):
        super().__init__(**values)
        for name in ("Jm", "F", "Ke", "R", "k", "k3", "theta_max"):
            setattr(self, name, tuple(float(v) for v in getattr(self, name)))
        self.theta_stop = tuple(float(v) for v in np.radians(self.theta_max))


class TwoLinkArm(Core):
    """State ``[th1, th2, w1, w2]``; ``step(v, h, load)`` integrates over ``h`` with ``v`` held."""

    substeps = Param(10, "1", "RK4 substeps per communication step", low=1, high=10000)
    x0 = Param((0.0, 0.0, 0.0, 0.0), "1", "initial state: joint angles theta_1, theta_2 (rad), velocities (rad/s)")

    def __init__(self, *, par: ArmParameters | None = None, **values):
        super().__init__(**values)
        self.p = pr = ArmParameters() if par is None else par
        self.x = [float(v) for v in self.x0]
        # constant parts of the inertia matrix
        self._a = pr.m1 * pr.Lc1 ** 2 + pr.I1 + pr.m_e * pr.L1 ** 2 + pr.m2 * (pr.L1 ** 2 + pr.Lc2 ** 2) + pr.I2
        self._b = pr.m2 * pr.L1 * pr.Lc2
        self._d = pr.m2 * pr.Lc2 ** 2 + pr.I2
        self._limits = pr.theta_stop
        self._stop_text = tuple(f"joint {i + 1} reached its stop at {sign * math.degrees(pr.theta_stop[i]):g} deg"
                                for i in range(2) for sign in (1.0, -1.0))
        # the parameters as plain floats, gathered once (for _derivatives)
        self._rhs_constants = (self._a, self._b, self._d, pr.Jm[0], pr.Jm[1], pr.Ke[0], pr.Ke[1], pr.R[0],
                               pr.R[1], pr.F[0], pr.F[1], pr.k[0], pr.k[1], pr.k3[0], pr.k3[1])
        self._Ke, self._R = pr.Ke, pr.R
        self.current = [0.0, 0.0]

    def inertia(self, th2: float) -> np.ndarray:
        c = math.cos(th2)
        m11 = self._a + 2.0 * self._b * c + self.p.Jm[0]
        m12 = self._d + self._b * c
        m22 = self._d + self.p.Jm[1]
        return np.array([[m11, m12], [m12, m22]])

    def rhs(self, x, v, load: float):
        """Time derivative of the state ``[th1, th2, w1, w2]`` ([A10] eqs 42-43; see :meth:`_derivatives`)."""
        return self._derivatives(v[0], v[1], load)(x[0], x[1], x[2], x[3])

    def _derivatives(self, v1, v2, load: float):
        """``f(th1, th2, w1, w2) -> (w1, w2, w1', w2')`` for the held voltages and load ([A10] eqs 42-43).

        ``M(th) th'' = tau_m - C(th, th') th' - F th' - load tau_s(th)`` solved for ``th''`` by
        Cramer's rule, with the motor torques ``tau_m,i = Ke_i (v_i - Ke_i w_i) / R_i`` and the
        string torques ``tau_s,i = k_i th_i + k3_i th_i^3`` (module docstring).  Plain floats with
        the parameters bound once per step: this is the inner loop of the RK4 (four calls per
        substep), where numpy on two-element vectors would cost several times the arithmetic.
        """
        a, b, d, Jm0, Jm1, Ke0, Ke1, R0, R1, F0, F1, k0, k1, k30, k31 = self._rhs_constants
        cos, sin = math.cos, math.sin
        two_b = 2.0 * b                     # the constant factors of M, as in inertia()
        m22 = d + Jm1

        def f(th1, th2, w1, w2):
            c, s = cos(th2), sin(th2)
            m11 = a + two_b * c + Jm0
            m12 = d + b * c
            h = b * s
            # motor torques (output side)
            t1 = Ke0 * (v1 - Ke0 * w1) / R0
            t2 = Ke1 * (v2 - Ke1 * w2) / R1
            # Coriolis/centrifugal C th', friction, springs
            c1 = -h * w2 * w1 - h * (w1 + w2) * w2
            c2 = h * w1 * w1
            b1 = t1 - c1 - F0 * w1 - load * (k0 * th1 + k30 * th1 ** 3)
            b2 = t2 - c2 - F1 * w2 - load * (k1 * th2 + k31 * th2 ** 3)
            det = m11 * m22 - m12 * m12
            return (w1, w2, (m22 * b1 - m12 * b2) / det, (m11 * b2 - m12 * b1) / det)

        return f

    def _stop(self, th1, th2, w1, w2):
        """The hard joint stops: an angle beyond ``+-theta_stop`` is held there and its velocity into the stop zeroed."""
        th1, w1 = self._stop_joint(0, th1, w1)
        th2, w2 = self._stop_joint(1, th2, w2)
        return th1, th2, w1, w2

    def _stop_joint(self, i: int, th: float, w: float):
        lim = self._limits[i]
        if th > lim:
            th = lim
            if w > 0.0:
                w = 0.0
            self.warn_once(f"stop{i + 1}", self._stop_text[2 * i])
        elif th < -lim:
            th = -lim
            if w < 0.0:
                w = 0.0
            self.warn_once(f"stop{i + 1}", self._stop_text[2 * i + 1])
        return th, w

    def step(self, v, h: float, load: float = 0.0):
        """Classical RK4 over ``h`` in ``substeps`` substeps, ``v`` held, the stops applied after each substep.

        Written out per state on plain floats (the operations of :func:`aicosim.core.rk4_substeps`,
        element by element, so the same rounding).
        """
        v1, v2 = float(v[0]), float(v[1])
        f = self._derivatives(v1, v2, load)
        x0, x1, x2, x3 = self.x
        dt = h / self.substeps
        half = 0.5 * dt
        sixth = dt / 6.0
        lim1, lim2 = self._limits
        for _ in range(self.substeps):
            a0, a1, a2, a3 = f(x0, x1, x2, x3)
            b0, b1, b2, b3 = f(x0 + half * a0, x1 + half * a1, x2 + half * a2, x3 + half * a3)
            c0, c1, c2, c3 = f(x0 + half * b0, x1 + half * b1, x2 + half * b2, x3 + half * b3)
            d0, d1, d2, d3 = f(x0 + dt * c0, x1 + dt * c1, x2 + dt * c2, x3 + dt * c3)
            x0 = x0 + sixth * (a0 + 2.0 * b0 + 2.0 * c0 + d0)
            x1 = x1 + sixth * (a1 + 2.0 * b1 + 2.0 * c1 + d1)
            x2 = x2 + sixth * (a2 + 2.0 * b2 + 2.0 * c2 + d2)
            x3 = x3 + sixth * (a3 + 2.0 * b3 + 2.0 * c3 + d3)
            if not (-lim1 <= x0 <= lim1 and -lim2 <= x1 <= lim2):     # at a stop (or NaN)
                x0, x1, x2, x3 = self._stop(x0, x1, x2, x3)
        x = [x0, x1, x2, x3]
        if not all(math.isfinite(a) for a in x):
            raise ModelError(f"two-link arm state became non-finite: {x}")
        self.x = x
        self.current = [(v1 - self._Ke[0] * x2) / self._R[0], (v2 - self._Ke[1] * x3) / self._R[1]]
        return x


class WorkspaceError(ModelError):
    """An end-effector target outside the robot's workspace."""


def inverse_kinematics(xd: float, yd: float, L1: float, L2: float, theta1_max: float,
                       theta2_max: float = math.pi):
    """Joint angles for the end-effector target ``(xd, yd)`` ([A10] eqs 44-46).

    ``B = sqrt(xd^2 + yd^2)`` (eq. 44); ``theta1 = atan2(yd, xd) + acos((L1^2 - L2^2 + B^2) / (2 L1 B))``
    (eq. 45); eq. (46) gives the interior angle at the elbow ``gamma = acos((L1^2 + L2^2 - B^2) /
    (2 L1 L2))``.  For the forward kinematics of eqs (47)-(48) (``theta2`` relative to link 1) the
    configuration of eq. (45) (link 1 turned by +acos(...) from the target direction) has
    ``theta2 = gamma - pi`` in ``[-pi, 0]``: this is our reading of eq. (46).  Raises
    :class:`WorkspaceError` if the target is out of reach (``B`` outside ``[|L1 - L2|, L1 + L2]``)
    or needs ``|theta1| > theta1_max``.
    """
    if not (math.isfinite(xd) and math.isfinite(yd)):
        raise WorkspaceError(f"end-effector target ({xd}, {yd}) is not finite")
    B = math.hypot(xd, yd)
    lo, hi = abs(L1 - L2), L1 + L2
    if not (lo <= B <= hi) or B == 0.0:
        raise WorkspaceError(f"end-effector target ({xd:.6g}, {yd:.6g}) m is outside the workspace: its "
                             f"distance from the base B = {B:.6g} m is not in [{lo:.6g}, {hi:.6g}] m")
    c1 = (L1 * L1 - L2 * L2 + B * B) / (2.0 * L1 * B)
    c2 = (L1 * L1 + L2 * L2 - B * B) / (2.0 * L1 * L2)
    th1 = math.atan2(yd, xd) + math.acos(min(1.0, max(-1.0, c1)))
    th2 = math.acos(min(1.0, max(-1.0, c2))) - math.pi
    th1 = math.remainder(th1, 2.0 * math.pi)
    if abs(th1) > theta1_max + 1e-12:
        raise WorkspaceError(f"end-effector target ({xd:.6g}, {yd:.6g}) m is outside the workspace: it needs "
                             f"theta1 = {math.degrees(th1):.4g} deg, beyond the primary link's limit "
                             f"+-{math.degrees(theta1_max):.4g} deg")
    if abs(th2) > theta2_max + 1e-12:
        raise WorkspaceError(f"end-effector target ({xd:.6g}, {yd:.6g}) m is outside the workspace: it needs "
                             f"theta2 = {math.degrees(th2):.4g} deg, beyond +-{math.degrees(theta2_max):.4g} deg")
    return th1, th2


def forward_kinematics(th1: float, th2: float, L1: float, L2: float):
    """End-effector position ([A10] eqs 47-48)."""
    return (L1 * math.cos(th1) + L2 * math.cos(th1 + th2), L1 * math.sin(th1) + L2 * math.sin(th1 + th2))
