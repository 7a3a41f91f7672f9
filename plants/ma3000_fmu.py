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
from aicosim.plants.ma3000 import JOINTS
from aicosim.plants.ma3000 import MA3000Arm as ArmCore


class MA3000Arm(AicoSlave):
    """TQ MA3000 waist, shoulder and elbow: coupled 3-link arm with gravity, driven by DC gearmotors."""

    description = ("TQ MA3000 major axes (LNT Sec. 6, Table 1): waist/shoulder/elbow RRR arm with gravity on "
                   "shoulder and elbow, DC gearmotors (armature voltage in, N = 750), +-135 deg end stops, "
                   "coupling switchable; RK4 substeps with held voltages (docs/models.md#ma3000-arm)")
    default_step_size = 1e-3
    default_stop_time = 10.0

    def define(self):
        # the core's parameters; the angles are declared in degrees (core names *_deg)
        self.parameters_of(ArmCore, "coupling", "substeps", "R", "L", "K_t", "K_e", "J_m", "B_m", "eta", "N", "tau_f",
                           "omega_s", "I_waist", "m_ua", "l_ua", "m_fa", "l_fa", "m_w", "l_w", "m_p", "l_p",
                           ("theta0", "theta0_deg"), ("theta_start", "theta_start_deg"), ("limit", "limit_deg"),
                           "k_stop", "c_stop")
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
        # the per-joint signals as plain vectors: the voltages, and the outputs in the order of the core's
        # state x = (theta, omega, current) followed by the angles in degrees
        self.group("v", [f"v_{j}" for j in JOINTS])
        self.group("outputs", [f"{s}_{j}" for s in ("theta", "omega", "current", "angle") for j in JOINTS])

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
        x = self.model.x.tolist()           # theta, omega, current per joint
        self.set_vector("outputs", x + [math.degrees(x[0]), math.degrees(x[1]), math.degrees(x[2])])

    def setup(self):
        self.model = self.make_core(ArmCore)
        self._outputs()

    def step(self, t, h):
        sub = h / self.substeps
        if sub * self.R / self.L > 2.5:
            # classical RK4 is unstable beyond h*lambda = -2.785; the armature pole is -R/L
            raise ModelError(f"RK4 substep {sub:g} s is too long for the armature time constant L/R = "
                              f"{self.L / self.R:g} s; set substeps >= {math.ceil(h * self.R / (2.5 * self.L))}")
        self.model.step(self.get_vector("v"), h)
        self._outputs()

