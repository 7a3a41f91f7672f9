"""FMU facades of the LNT simulation plants (cores and equations in :mod:`aicosim.plants.lnt_plants`).

All outputs are functions of the state (``dependencies=""``): after
``doStep(t, h)`` they hold the value at ``t + h``; the input is held over
``[t, t + h)``.
"""
from aicosim.facade import AicoSlave
from aicosim.plants.lnt_plants import NoisyNonlinearMap as MapCore
from aicosim.plants.lnt_plants import SingleLinkArm as ArmCore
from aicosim.plants.lnt_plants import TransferFunction as TFCore


class SingleLinkArm(AicoSlave):
    """Single-link arm of [LNT] eq. (19): y'' + lambda1 y' + lambda2 sin y = lambda3 u, RK4 with held u.

    In the LNT Ex. 1 loops the input is ``u_arm = u - K y`` from the shared
    ``OutputFeedback`` (gain 1, K = 3), so the right-hand side is the paper's
    ``u_new = lambda3 (u - K y)`` with lambda3 applied once, here.
    """

    description = ("Single-link robot arm, LNT eq. (19): y'' + lambda1 y' + lambda2 sin(y) = lambda3 u, "
                   "continuous, fixed-substep RK4 over each step with u held")
    default_step_size = 1e-3
    default_stop_time = 200.0

    def define(self):
        self.parameters_of(ArmCore)      # lambda1..3, y0, dy0, substeps, y_max
        self.input("u", 0.0, "N.m", "input torque (u_new = u - K y in the stabilised loop)")
        self.output("y", "rad", "arm angle", depends=())
        self.output("dy", "rad/s", "arm angular velocity", depends=())

    def setup(self):
        self.model = self.make_core(ArmCore)
        self.y, self.dy = self.model.y, self.model.dy

    def step(self, t, h):
        self.y, self.dy = self.model.step(self.u, h)


class NoisyNonlinearMap(AicoSlave):
    """Noisy nonlinear discrete plant of [LNT] eq. (21), one sample per communication step."""

    description = ("Nonlinear discrete plant, LNT eq. (21): rho(k+1) = sin rho(k) + u(k)(5 + cos(rho(k) u(k))), "
                   "y = rho + zeta, zeta seeded uniform in [-noise, noise]")
    default_step_size = 1e-3
    default_stop_time = 200.0

    def define(self):
        self.parameters_of(MapCore)      # noise, seed, rho0, y_max
        self.input("u", 0.0, "1", "plant input u(k)")
        self.output("y", "1", "measured output y(k) = rho(k) + zeta(k)", depends=())
        self.output("rho", "1", "noise-free output rho(k)", depends=())
        self.output("zeta", "1", "measurement noise zeta(k)", depends=())

    def setup(self):
        self.model = self.make_core(MapCore)
        self.y, self.rho, self.zeta = self.model.y, self.model.rho, self.model.zeta

    def step(self, t, h):
        m = self.model
        self.y, self.rho = m.step(self.u)
        self.zeta = m.zeta


class TransferFunction(AicoSlave):
    """Continuous strictly proper SISO transfer function b(s)/a(s), exact zero-order-hold discretisation.

    Coefficients in ascending powers of s: ``b[1]`` multiplies s^0, ``b[2]``
    s^1, ...; trailing zeros are ignored (up to degree 7).  Defaults: [LNT]
    eq. (18), ``(s^3 + 10 s^2 + 10 s + 5) / (s^4 + 15 s^3 + 25 s^2 + 5 s + 2)``.
    """

    description = ("Continuous SISO transfer function y/u = b(s)/a(s) (ascending powers), strictly proper, "
                   "exact ZOH per step (scipy cont2discrete); default LNT eq. (18)")
    default_step_size = 1e-3
    default_stop_time = 200.0

    def define(self):
        self.parameters_of(TFCore)       # b[1..8], a[1..8] (ascending powers of s), y_max
        self.input("u", 0.0, "1", "input u (held over each step)")
        self.output("y", "1", "output y", depends=())

    def validate(self):
        try:
            self.make_core(TFCore)
        except ValueError as e:
            return [f"invalid parameters b, a: {e}"]
        return []

    def setup(self):
        self.model = self.make_core(TFCore)
        self.y = self.model.y

    def step(self, t, h):
        self.y = self.model.step(self.u, h)
