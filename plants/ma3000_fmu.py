"""FMU facade of the TQ MA3000 major axes (see :mod:`aicosim.plants.ma3000` for the equations and readings).

[LNT] Aftab & Shafiq 2015, Sec. 6 and Table 1; numbers of ``docs/models.md#ma3000-arm``.  Per-joint
parameters are vectors in the order 1 = waist, 2 = shoulder, 3 = elbow; signals are named per
joint.  Every output is a function of the state (``dependencies=""``): after ``doStep(t, h)`` it
is the value at ``t + h``.  Angles are given in rad (``theta_*``, what the potentiometers read) and,
for plots and diagnosis, in degrees (``angle_*``).
"""
import math

from aicosim.core import ModelError
from aicosim.facade import AicoSlave
from aicosim.plants.ma3000 import DEFAULTS, JOINTS
from aicosim.plants.ma3000 import MA3000Arm as Core

#: output names per joint: (theta_, omega_, current_, angle_) + joint name
_NAMES = tuple((f"theta_{n}", f"omega_{n}", f"current_{n}", f"angle_{n}") for n in JOINTS)


class MA3000Arm(AicoSlave):
    """TQ MA3000 waist, shoulder and elbow: coupled 3-link arm with gravity, driven by DC gearmotors."""

    description = ("TQ MA3000 major axes (LNT Sec. 6, Table 1): waist/shoulder/elbow RRR arm with gravity on "
                   "shoulder and elbow, DC gearmotors (armature voltage in, N = 750), +-135 deg end stops, "
                   "coupling switchable; RK4 substeps with held voltages (docs/models.md#ma3000-arm)")
    default_step_size = 1e-3
    default_stop_time = 10.0

    def define(self):
        d = DEFAULTS
        self.parameter("coupling", 1, "1", "joint coupling (inertia, Coriolis/centrifugal, gravity cross terms)",
                       choices={0: "decoupled: three independent joints at the nominal pose", 1: "coupled"})
        self.parameter("substeps", 2, "1", "RK4 substeps per communication step", low=1, high=10000)
        self.parameter("R", d["R"], "Ohm", "armature resistance", low=0.0, low_open=True)
        self.parameter("L", d["L"], "H", "armature inductance", low=0.0, low_open=True)
        self.parameter("K_t", d["K_t"], "N.m/A", "motor torque constant", low=0.0, low_open=True)
        self.parameter("K_e", d["K_e"], "V.s/rad", "motor back-EMF constant", low=0.0)
        self.parameter("J_m", d["J_m"], "kg.m2", "rotor inertia (motor side)", low=0.0)
        self.parameter("B_m", d["B_m"], "N.m.s/rad", "rotor viscous friction (motor side)", low=0.0)
        self.parameter("eta", d["eta"], "1", "gear efficiency (scales the motor torque)", low=0.0, high=1.0,
                       low_open=True)
        self.parameter_vector("N", d["N"], "1", "gear ratio (waist, shoulder, elbow)", low=1.0)
        self.parameter_vector("tau_f", d["tau_f"], "N.m", "Coulomb friction at the joint (waist, shoulder, elbow)",
                              low=0.0)
        self.parameter("omega_s", d["omega_s"], "rad/s", "smoothing speed of the Coulomb friction (tanh)",
                       low=0.0, low_open=True)
        self.parameter("I_waist", d["I_waist"], "kg.m2", "inertia of the waist column about the vertical",
                       low=0.0)
        self.parameter("m_ua", d["m_ua"], "kg", "upper-arm mass (uniform rod)", low=0.0)
        self.parameter("l_ua", d["l_ua"], "m", "upper-arm length (shoulder to elbow)", low=0.0, low_open=True)
        self.parameter("m_fa", d["m_fa"], "kg", "forearm mass (uniform rod)", low=0.0)
        self.parameter("l_fa", d["l_fa"], "m", "forearm length", low=0.0, low_open=True)
        self.parameter("m_w", d["m_w"], "kg", "wrist and gripper mass (point on the forearm line)", low=0.0)
        self.parameter("l_w", d["l_w"], "m", "distance of the wrist mass from the elbow", low=0.0)
        self.parameter("m_p", d["m_p"], "kg", "payload mass (0..2 kg, Table 1)", low=0.0)
        self.parameter("l_p", d["l_p"], "m", "distance of the payload from the elbow", low=0.0)
        self.parameter_vector("theta0", d["theta0_deg"], "deg",
                              "nominal angle = centre of the joint range (waist, shoulder, elbow)")
        self.parameter_vector("theta_start", d["theta0_deg"], "deg", "initial angle (waist, shoulder, elbow)")
        self.parameter("limit", d["limit_deg"], "deg", "joint range +- about theta0 (Table 1: 135)",
                       low=0.0, high=180.0, low_open=True)
        self.parameter("k_stop", d["k_stop"], "N.m/rad", "end-stop stiffness", low=0.0)
        self.parameter("c_stop", d["c_stop"], "N.m.s/rad", "end-stop damping", low=0.0)
        for j in JOINTS:
            self.input(f"v_{j}", 0.0, "V", f"armature voltage of the {j} motor")
        for j in JOINTS:
            self.output(f"theta_{j}", "rad", f"{j} joint angle", depends=())
        for j in JOINTS:
            self.output(f"omega_{j}", "rad/s", f"{j} joint angular velocity", depends=())
        for j in JOINTS:
            self.output(f"current_{j}", "A", f"{j} motor armature current", depends=())
        for j in JOINTS:
            self.output(f"angle_{j}", "deg", f"{j} joint angle in degrees (the paper's plots; diagnosis)",
                        depends=())

    def validate(self):
        p = []
        if self.m_fa + self.m_w + self.m_p <= 0:
            p.append("invalid parameters: m_fa + m_w + m_p must be > 0 (the forearm needs a mass)")
        for j in range(3):
            if abs(self.theta_start[j] - self.theta0[j]) > self.limit:
                p.append(f"invalid parameter theta_start[{j + 1}] = {self.theta_start[j]:g}: the {JOINTS[j]} "
                         f"must start within theta0 +- limit = {self.theta0[j]:g} +- {self.limit:g} deg")
        return p

    def _outputs(self):
        x = self.model.x.tolist()
        d = self.__dict__                   # plain attributes; their names formed once (_NAMES)
        for j, (theta, omega, current, angle) in enumerate(_NAMES):
            d[theta] = x[j]
            d[omega] = x[3 + j]
            d[current] = x[6 + j]
            d[angle] = math.degrees(x[j])

    def setup(self):
        self.model = Core(
            coupling=bool(self.coupling), substeps=self.substeps, theta_start_deg=list(self.theta_start),
            R=self.R, L=self.L, K_t=self.K_t, K_e=self.K_e, J_m=self.J_m, B_m=self.B_m, eta=self.eta,
            N=list(self.N), tau_f=list(self.tau_f), omega_s=self.omega_s, I_waist=self.I_waist,
            m_ua=self.m_ua, l_ua=self.l_ua, m_fa=self.m_fa, l_fa=self.l_fa, m_w=self.m_w, l_w=self.l_w,
            m_p=self.m_p, l_p=self.l_p, theta0_deg=list(self.theta0), limit_deg=self.limit,
            k_stop=self.k_stop, c_stop=self.c_stop)
        self._outputs()

    def step(self, t, h):
        sub = h / self.substeps
        if sub * self.R / self.L > 2.5:
            # classical RK4 is unstable beyond h*lambda = -2.785; the armature pole is -R/L
            raise ModelError(f"RK4 substep {sub:g} s is too long for the armature time constant L/R = "
                              f"{self.L / self.R:g} s; set substeps >= {math.ceil(h * self.R / (2.5 * self.L))}")
        self.model.step((self.v_waist, self.v_shoulder, self.v_elbow), h)
        self._outputs()

