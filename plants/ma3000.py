"""TQ MA3000 major axes (waist, shoulder, elbow): coupled 3-link arm driven by DC gearmotors (core).

[LNT] = Aftab & Shafiq, ISA Trans. 59 (2015) 363-374, Sec. 6, Table 1; the numbers are those
of ``docs/models.md#ma3000-arm`` (all mechanical and electrical values there are *assumptions*:
no public MA3000 data exist; they are engineered so that full command gives the Table 1 slew
rate and the 2 kg / 0.75 m payload specification holds).

Joint order everywhere: 1 = waist roll theta_WR, 2 = shoulder pitch theta_SP, 3 = elbow pitch
theta_EP.  Angles are in rad, in the paper's joint convention: the potentiometer zero
``theta0`` is 0, 180 deg and 0 (``docs/models.md#potentiometer``: theta_SP = 180 deg + 20 deg/V * v).

Model (``docs/models.md#ma3000-arm``, "full model, joint i"), state
``x = [theta_1..3, omega_1..3, i_1..3]``::

    L di_i/dt      = v_a,i - R i_i - K_e N_i omega_i                       (armature)
    M(theta) domega/dt = eta N K_t i - (N^2 B_m) omega - tau_g(theta) - h(theta, omega)
                         - tau_f tanh(omega / omega_s) + tau_stop(theta, omega)
    M(theta)       = M_link(theta) + diag(N_i^2 J_m)

* **Geometry** (assumption): an anthropomorphic RRR arm, waist axis vertical and through the
  shoulder; the shoulder angle theta_2 is the elevation of the upper arm measured from the
  horizontal (so the paper's 180 deg is the upper arm horizontal, pointing backwards, where
  gravity is largest); the elbow angle theta_3 is relative to the upper arm.  Upper arm: uniform
  rod (m_ua, l_ua).  Forearm + wrist + payload (the "m_fw" of ``docs/models.md#ma3000-arm``): uniform forearm rod
  (m_fa, l_fa), wrist and gripper as a point mass m_w at l_w, payload m_p at l_p, all on the
  forearm line, lumped into mass m3, centre-of-mass distance lc3 and inertia I3 about it.
* **Link inertia** (Lagrange; thin collinear bodies, so a link's inertia about the vertical is
  its perpendicular inertia times cos^2 of its elevation)::

      M11 = I_w + (m2 lc2^2 + I2) cos^2 q2 + m3 (l2 cos q2 + lc3 cos q23)^2 + I3 cos^2 q23
      M22 = m2 lc2^2 + I2 + m3 (l2^2 + lc3^2 + 2 l2 lc3 cos q3) + I3
      M23 = m3 (lc3^2 + l2 lc3 cos q3) + I3,   M33 = m3 lc3^2 + I3,   M12 = M13 = 0
* **Coriolis and centrifugal terms** ``h_i = sum_jk (dM_ij/dq_k - 1/2 dM_jk/dq_i) w_j w_k``.
* **Gravity** on shoulder and elbow only (``docs/models.md#ma3000-arm``)::

      tau_g2 = g [(m2 lc2 + m3 l2) cos q2 + m3 lc3 cos(q2 + q3)],   tau_g3 = g m3 lc3 cos(q2 + q3)
* **Coupling switch.**  ``coupling = 1`` is the model above.  ``coupling = 0`` removes
  every interaction between the joints: the inertia matrix becomes its constant diagonal at the
  nominal pose ``theta0``, ``h = 0``, and each gravity torque is evaluated with the other joint
  at its nominal angle.  The arm is then three independent SISO joints, exactly the plant a
  decentralised controller assumes.
* **Friction**: viscous ``N^2 B_m`` (motor bearing reflected to the joint) and Coulomb
  ``tau_f`` on the joint side, smoothed with ``tanh(omega/omega_s)`` (assumption: keeps the
  right-hand side smooth so fixed-step RK4 and ``solve_ivp`` agree; omega_s = 1 mrad/s is far
  below the reference speeds).  The gear efficiency ``eta`` scales the motor torque.
* **Joint limits** +-135 deg about ``theta0`` ([LNT] Table 1; for the shoulder that is
  45..315 deg in the paper's angle): a stiff one-sided spring-damper end stop
  (``k_stop``, ``c_stop``) that only pushes back.
* **Slew rates** are not imposed: they follow from the motor and gear ratio.  The no-load speed
  at the full amplifier voltage is V/(K_e N): 24 V / (0.08 * 750) = 0.4 rad/s = 22.9 deg/s, the
  Table 1 major-axis slew rate of 22.5 deg/s (``docs/models.md#ma3000-arm`` reading; the alternative
  reading waist 22.5, shoulder 45, elbow 90 deg/s is N = 750, 375, 190).

Integration: fixed-substep classical RK4 over the communication step with the armature voltages
held (``aicosim.core.rk4_substeps``).  The electrical pole is -R/L = -667 1/s, so substeps of
0.5 ms (h R / L = 0.33) are accurate; the tests compare with ``solve_ivp``.
"""
from __future__ import annotations

import math

import numpy as np

from aicosim.core import Core, ModelError, Param

G = 9.81
JOINTS = ("waist", "shoulder", "elbow")

def forearm_lump(m_fa, l_fa, m_w, l_w, m_p, l_p):
    """Mass, centre-of-mass distance from the elbow and inertia about it of forearm + wrist + payload."""
    m3 = m_fa + m_w + m_p
    lc3 = (m_fa * l_fa / 2.0 + m_w * l_w + m_p * l_p) / m3
    I3 = (m_fa * l_fa ** 2 / 12.0 + m_fa * (l_fa / 2.0 - lc3) ** 2 + m_w * (l_w - lc3) ** 2
          + m_p * (l_p - lc3) ** 2)
    return m3, lc3, I3


class MA3000Arm(Core):
    """Waist, shoulder, elbow with gearmotors; ``step(v_a, h)`` advances one interval (see module doc)."""

    # docs/models.md#ma3000-arm (assumptions); per-joint vectors in the order waist, shoulder, elbow
    coupling = Param(1, "1", "joint coupling (inertia, Coriolis/centrifugal, gravity cross terms)",
                     choices={0: "decoupled: three independent joints at the nominal pose", 1: "coupled"})
    substeps = Param(2, "1", "RK4 substeps per communication step", low=1, high=10000)
    R = Param(2.0, "Ohm", "armature resistance", low=0.0, low_open=True)
    L = Param(3e-3, "H", "armature inductance", low=0.0, low_open=True)
    K_t = Param(0.08, "N.m/A", "motor torque constant", low=0.0)
    K_e = Param(0.08, "V.s/rad", "motor back-EMF constant", low=0.0)
    J_m = Param(6e-5, "kg.m2", "rotor inertia (motor side)", low=0.0)
    B_m = Param(1e-5, "N.m.s/rad", "rotor viscous friction (motor side)", low=0.0)
    eta = Param(0.6, "1", "gear efficiency (scales the motor torque)", low=0.0, high=1.0, low_open=True)
    N = Param((750.0, 750.0, 750.0), "1", "gear ratio (waist, shoulder, elbow)", low=1.0)
    tau_f = Param((2.0, 2.0, 2.0), "N.m", "Coulomb friction at the joint (waist, shoulder, elbow)", low=0.0)
    omega_s = Param(1e-3, "rad/s", "smoothing speed of the Coulomb friction (tanh)", low=0.0, low_open=True)
    I_waist = Param(0.1, "kg.m2", "inertia of the waist column about the vertical", low=0.0)
    m_ua = Param(3.0, "kg", "upper-arm mass (uniform rod)", low=0.0)
    l_ua = Param(0.35, "m", "upper-arm length (shoulder to elbow)", low=0.0, low_open=True)
    m_fa = Param(2.0, "kg", "forearm mass (uniform rod)", low=0.0)
    l_fa = Param(0.30, "m", "forearm length", low=0.0, low_open=True)
    m_w = Param(1.5, "kg", "wrist and gripper mass (point on the forearm line)", low=0.0)
    l_w = Param(0.35, "m", "distance of the wrist mass from the elbow", low=0.0)
    m_p = Param(0.0, "kg", "payload mass (0..2 kg, Table 1)", low=0.0)
    l_p = Param(0.40, "m", "distance of the payload from the elbow", low=0.0)
    theta0_deg = Param((0.0, 180.0, 0.0), "deg", "nominal angle = centre of the joint range (waist, shoulder, elbow)")
    theta_start_deg = Param((0.0, 180.0, 0.0), "deg", "initial angle (waist, shoulder, elbow)")
    limit_deg = Param(135.0, "deg", "joint range +- about theta0 (Table 1: 135)", low=0.0, high=180.0,
                      low_open=True)
    k_stop = Param(1.0e5, "N.m/rad", "end-stop stiffness", low=0.0)
    c_stop = Param(4.0e3, "N.m.s/rad", "end-stop damping", low=0.0)

    def __init__(self, **values):
        super().__init__(**values)
        self.N = [float(n) for n in self.N]
        self.tau_f = [float(t) for t in self.tau_f]
        self.Jr = [n * n * self.J_m for n in self.N]          # reflected rotor inertia
        self.Bv = [n * n * self.B_m for n in self.N]          # reflected viscous friction
        self.m2, self.l2 = self.m_ua, self.l_ua
        self.lc2 = self.l2 / 2.0
        self.I2 = self.m2 * self.l2 ** 2 / 12.0
        self.m3, self.lc3, self.I3 = forearm_lump(self.m_fa, self.l_fa, self.m_w, self.l_w, self.m_p, self.l_p)
        if not self.m3 > 0.0:
            raise ValueError("MA3000Arm: m_fa + m_w + m_p must be > 0 (the forearm needs a mass)")
        self.Iw = self.I_waist
        self.theta0 = [math.radians(a) for a in self.theta0_deg]
        self.lim = math.radians(self.limit_deg)
        # constant diagonal inertia of the decoupled model (at the nominal pose)
        M = self.mass_matrix(self.theta0, full=True)
        self.Mdiag0 = [M[0][0], M[1][1], M[2][2]]
        self._constants = self._gather_constants()
        start = self.theta_start_deg
        self.x = np.zeros(9)
        self.x[:3] = np.radians(start)
        for j in range(3):
            if abs(self.x[j] - self.theta0[j]) > self.lim:
                raise ModelError(f"start angle of the {JOINTS[j]} ({start[j]:g} deg) is outside the joint "
                                 f"limits {math.degrees(self.theta0[j]):g} +- {self.limit_deg:g} deg")

    # ----------------------------------------------------------- mechanics
    def mass_matrix(self, q, full: bool | None = None):
        """Joint-space inertia (link part plus reflected rotors), as nested lists."""
        full = self.coupling if full is None else full
        if not full:
            d = self.Mdiag0
            return [[d[0], 0.0, 0.0], [0.0, d[1], 0.0], [0.0, 0.0, d[2]]]
        m2, l2, lc2, I2, m3, lc3, I3 = self.m2, self.l2, self.lc2, self.I2, self.m3, self.lc3, self.I3
        c2 = math.cos(q[1])
        c23 = math.cos(q[1] + q[2])
        c3 = math.cos(q[2])
        r3 = l2 * c2 + lc3 * c23
        M11 = self.Iw + (m2 * lc2 * lc2 + I2) * c2 * c2 + m3 * r3 * r3 + I3 * c23 * c23 + self.Jr[0]
        M22 = m2 * lc2 * lc2 + I2 + m3 * (l2 * l2 + lc3 * lc3 + 2.0 * l2 * lc3 * c3) + I3 + self.Jr[1]
        M23 = m3 * (lc3 * lc3 + l2 * lc3 * c3) + I3
        M33 = m3 * lc3 * lc3 + I3 + self.Jr[2]
        return [[M11, 0.0, 0.0], [0.0, M22, M23], [0.0, M23, M33]]

    def coriolis(self, q, w):
        """h(q, w) = C(q, w) w from the Christoffel symbols of M (zero when decoupled)."""
        if not self.coupling:
            return (0.0, 0.0, 0.0)
        m2, l2, lc2, I2, m3, lc3, I3 = self.m2, self.l2, self.lc2, self.I2, self.m3, self.lc3, self.I3
        s2, c2 = math.sin(q[1]), math.cos(q[1])
        s23, c23 = math.sin(q[1] + q[2]), math.cos(q[1] + q[2])
        s3 = math.sin(q[2])
        r3 = l2 * c2 + lc3 * c23
        a = -2.0 * (m2 * lc2 * lc2 + I2) * c2 * s2 - 2.0 * m3 * r3 * (l2 * s2 + lc3 * s23) - 2.0 * I3 * c23 * s23
        b = -2.0 * m3 * r3 * lc3 * s23 - 2.0 * I3 * c23 * s23
        d22 = -2.0 * m3 * l2 * lc3 * s3
        d23 = -m3 * l2 * lc3 * s3
        w1, w2, w3 = w
        return ((a * w2 + b * w3) * w1,
                d22 * w2 * w3 + d23 * w3 * w3 - 0.5 * a * w1 * w1,
                -0.5 * b * w1 * w1 - 0.5 * d22 * w2 * w2)

    def gravity(self, q):
        """Gravity torques (waist, shoulder, elbow), N.m."""
        if self.coupling:
            q2, q23a, q23b = q[1], q[1] + q[2], q[1] + q[2]
        else:
            q2 = q[1]
            q23a = q[1] + self.theta0[2]      # shoulder torque with the elbow at its nominal angle
            q23b = self.theta0[1] + q[2]      # elbow torque with the shoulder at its nominal angle
        g3 = G * self.m3 * self.lc3
        return (0.0, G * (self.m2 * self.lc2 + self.m3 * self.l2) * math.cos(q2) + g3 * math.cos(q23a),
                g3 * math.cos(q23b))

    def potential_energy(self, q) -> float:
        """Gravitational potential energy (coupled model), J; for the energy check in the tests."""
        return G * ((self.m2 * self.lc2 + self.m3 * self.l2) * math.sin(q[1])
                    + self.m3 * self.lc3 * math.sin(q[1] + q[2]))

    def rhs_reference(self, x, v):
        """dx/dt assembled from :meth:`mass_matrix`, :meth:`coriolis`, :meth:`gravity` (slow; for tests)."""
        q, w, cur = x[0:3].tolist(), x[3:6].tolist(), x[6:9].tolist()
        tg, h = self.gravity(q), self.coriolis(q, w)
        tau = np.zeros(3)
        di = np.zeros(3)
        for j in range(3):
            tau[j] = (self.eta * self.N[j] * self.K_t * cur[j] - self.Bv[j] * w[j] - tg[j] - h[j]
                      - self.tau_f[j] * math.tanh(w[j] / self.omega_s) + self._stop(j, q[j], w[j]))
            di[j] = (v[j] - self.R * cur[j] - self.K_e * self.N[j] * w[j]) / self.L
        acc = np.linalg.solve(np.array(self.mass_matrix(q)), tau)
        return np.concatenate([w, acc, di])

    def _stop(self, j, qj, wj):
        dev = qj - self.theta0[j]
        if dev > self.lim:
            return min(0.0, -self.k_stop * (dev - self.lim) - self.c_stop * wj)
        if dev < -self.lim:
            return max(0.0, -self.k_stop * (dev + self.lim) - self.c_stop * wj)
        return 0.0

    def rhs(self, x, v):
        """dx/dt for state ``x`` (9) and held armature voltages ``v`` (3).

        The same equations as :meth:`rhs_reference`, fused so that each trigonometric function is
        evaluated once and M's structure (waist decoupled from the shoulder/elbow 2x2 block, since
        M12 = M13 = 0) is solved in closed form; a test checks that the two agree.
        """
        return np.array(self._derivatives(v)(np.asarray(x, dtype=float).tolist()))

    def _derivatives(self, v):
        """``f(x) -> dx/dt`` on plain floats (a list of the 9 states in, a tuple out) for the held voltages ``v``.

        The model of the module docstring: armature ``L di/dt = v_a - R i - K_e N omega``, joint
        torques ``eta N K_t i - N^2 B_m omega - tau_f tanh(omega/omega_s) + tau_stop - tau_g - h``
        and ``M(theta) domega/dt = tau`` (:meth:`mass_matrix`, :meth:`coriolis`, :meth:`gravity`).
        The parameters and their constant products are bound once per step (grouped as the
        left-to-right evaluation of the written formulas groups them, so the rounding is that of
        the formulas): this is the inner loop of the RK4, four calls per substep.
        """
        v1, v2, v3 = v
        (ktN1, ktN2, ktN3, KeN1, KeN2, KeN3, Bv1, Bv2, Bv3, tf1, tf2, tf3, ws, t01, t02, t03, lim, R, L, l2, lc3,
         I3, m3, m3lc3g, g2, A2, nA2x2, m3x2, I3x2, nm3x2, nm3l2lc3, Iw, Jr1, Jr2, l2sq_lc3sq, l2lc3x2, lc3sq,
         l2lc3, M33, D1, D2, D3) = self._constants
        coupled = bool(self.coupling)
        stop = self._stop
        tanh, sin, cos = math.tanh, math.sin, math.cos

        def f(x):
            q1, q2, q3, w1, w2, w3, i1, i2, i3 = x
            tau1 = ktN1 * i1 - Bv1 * w1 - tf1 * tanh(w1 / ws)
            tau2 = ktN2 * i2 - Bv2 * w2 - tf2 * tanh(w2 / ws)
            tau3 = ktN3 * i3 - Bv3 * w3 - tf3 * tanh(w3 / ws)
            if abs(q1 - t01) > lim:
                tau1 += stop(0, q1, w1)
            if abs(q2 - t02) > lim:
                tau2 += stop(1, q2, w2)
            if abs(q3 - t03) > lim:
                tau3 += stop(2, q3, w3)
            if coupled:
                q23 = q2 + q3
                s2, c2 = sin(q2), cos(q2)
                s23, c23 = sin(q23), cos(q23)
                s3, c3 = sin(q3), cos(q3)
                r3 = l2 * c2 + lc3 * c23
                # gravity
                tau2 -= g2 * c2 + m3lc3g * c23
                tau3 -= m3lc3g * c23
                # Coriolis / centrifugal (see coriolis())
                a = nA2x2 * c2 * s2 - m3x2 * r3 * (l2 * s2 + lc3 * s23) - I3x2 * c23 * s23
                b = nm3x2 * r3 * lc3 * s23 - I3x2 * c23 * s23
                d23 = nm3l2lc3 * s3
                d22 = 2.0 * d23
                tau1 -= (a * w2 + b * w3) * w1
                tau2 -= d22 * w2 * w3 + d23 * w3 * w3 - 0.5 * a * w1 * w1
                tau3 -= -0.5 * b * w1 * w1 - 0.5 * d22 * w2 * w2
                # mass matrix (see mass_matrix())
                M11 = Iw + A2 * c2 * c2 + m3 * r3 * r3 + I3 * c23 * c23 + Jr1
                M22 = A2 + m3 * (l2sq_lc3sq + l2lc3x2 * c3) + I3 + Jr2
                M23 = m3 * (lc3sq + l2lc3 * c3) + I3
                det = M22 * M33 - M23 * M23
                a1 = tau1 / M11
                a2 = (M33 * tau2 - M23 * tau3) / det
                a3 = (M22 * tau3 - M23 * tau2) / det
            else:
                tau2 -= g2 * cos(q2) + m3lc3g * cos(q2 + t03)
                tau3 -= m3lc3g * cos(t02 + q3)
                a1, a2, a3 = tau1 / D1, tau2 / D2, tau3 / D3
            return (w1, w2, w3, a1, a2, a3,
                    (v1 - R * i1 - KeN1 * w1) / L,
                    (v2 - R * i2 - KeN2 * w2) / L,
                    (v3 - R * i3 - KeN3 * w3) / L)

        return f

    def _gather_constants(self) -> tuple:
        """The parameters of :meth:`_derivatives` and their constant products, as plain floats (in ``__init__``).

        Each product is grouped as the left-to-right evaluation of the written formula groups it
        (``-2.0 * A2 * c2 * s2`` is ``((-2.0 * A2) * c2) * s2``), so the rounding is the formula's.
        """
        N1, N2, N3 = self.N
        Ke = self.K_e
        kt = self.eta * self.K_t
        m2, l2, lc2, I2, m3, lc3, I3 = self.m2, self.l2, self.lc2, self.I2, self.m3, self.lc3, self.I3
        A2 = m2 * lc2 * lc2 + I2
        Jr1, Jr2, Jr3 = self.Jr
        return (kt * N1, kt * N2, kt * N3, Ke * N1, Ke * N2, Ke * N3, *self.Bv, *self.tau_f, self.omega_s,
                *self.theta0, self.lim, self.R, self.L, l2, lc3, I3, m3,
                G * m3 * lc3,                           # m3lc3g: tau_g3 = m3lc3g cos q23
                G * (m2 * lc2 + m3 * l2),               # g2: tau_g2 = g2 cos q2 + m3lc3g cos q23
                A2, -2.0 * A2, 2.0 * m3, 2.0 * I3, -2.0 * m3,
                -m3 * l2 * lc3,                         # d23 = -m3 l2 lc3 sin q3
                self.Iw, Jr1, Jr2, l2 * l2 + lc3 * lc3, 2.0 * l2 * lc3, lc3 * lc3, l2 * lc3,
                m3 * lc3 * lc3 + I3 + Jr3,              # M33
                *self.Mdiag0)                           # D1..D3: the constant diagonal of the decoupled model

    # ------------------------------------------------------------- stepping
    def step(self, v, h: float) -> None:
        """Integrate over [t, t+h] with the armature voltages ``v`` (waist, shoulder, elbow) held."""
        # aicosim.core.rk4_substeps written out on plain floats: the same operations, element by
        # element, as its numpy form (elementwise IEEE arithmetic rounds alike), without the array
        # overhead that costs more than the nine-state right-hand side
        f = self._derivatives((float(v[0]), float(v[1]), float(v[2])))
        dt = h / self.substeps
        half = 0.5 * dt
        sixth = dt / 6.0
        x = self.x.tolist()
        for _ in range(self.substeps):
            k1 = f(x)
            k2 = f([a + half * b for a, b in zip(x, k1)])
            k3 = f([a + half * b for a, b in zip(x, k2)])
            k4 = f([a + dt * b for a, b in zip(x, k3)])
            x = [a + sixth * (p + 2.0 * q + 2.0 * r + s) for a, p, q, r, s in zip(x, k1, k2, k3, k4)]
        if not all(map(math.isfinite, x)):
            raise ModelError(f"MA3000 state became non-finite ({x}); reduce the step or add substeps")
        self.x = np.array(x)
        far = self.lim + math.radians(5.0)
        for j, t0 in enumerate(self.theta0):
            if abs(x[j] - t0) > far:
                self.warn_once(f"stop{j}", f"the {JOINTS[j]} is {math.degrees(x[j]):.1f} deg, more than 5 deg "
                                           "past its end stop (command too large for the stop model)")

    @property
    def theta(self) -> np.ndarray:
        return self.x[0:3]

    @property
    def omega(self) -> np.ndarray:
        return self.x[3:6]

    @property
    def current(self) -> np.ndarray:
        return self.x[6:9]

    def no_load_speed(self, v: float, joint: int) -> float:
        """Steady joint speed (rad/s) at armature voltage v with no gravity: eta N Kt (v - Ke N w)/R = B w + tau_f."""
        N = self.N[joint]
        k = self.eta * N * self.K_t / self.R
        return (k * v - self.tau_f[joint]) / (k * self.K_e * N + self.Bv[joint])
