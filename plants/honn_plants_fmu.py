"""FMU facades of the plants of Shafiq & Butt 2011 [SB11] (cores in :mod:`aicosim.plants.honn_plants`).

Timing: every output is a function of the state (``dependencies=""``).  A discrete
plant reads ``u_k`` at ``t_k`` and after the step outputs ``y_{k+1}``, so a controller
stepped before it in the same sample (Gauss-Seidel) sees its input act after
exactly one sample: the delay the U-model of [SB11] assumes.  The continuous
plant integrates over ``[t_k, t_k + h]`` with ``u_k`` held; its output at ``t_k + h``
responds to ``u_k`` within the interval (for a 1 ms step and a time constant of
seconds, by ``~h u_k``).

Output disturbance (eq. 26, the d(t) of Fig. 3): ``y = y_plant + d_value`` from
``d_time`` on (``d_time < 0``: none); the plant dynamics are not affected.
"""
from aicosim.core import ModelError
from aicosim.facade import AicoSlave
from aicosim.plants.honn_plants import DCMotorSpeed as MotorCore
from aicosim.plants.honn_plants import Hammerstein, OutputStep, ScalarNonlinear, hammerstein_x


def _disturbance(slave):
    slave.parameter("d_time", -1.0, "s", "time of the output step disturbance (negative: none)")
    slave.parameter("d_value", 0.0, slave._d_unit, "height of the output step disturbance")


class HammersteinPlant(AicoSlave):
    """[SB11] eqs. (32)-(33): y(t) = 0.5 y(t-1) + x(t-1) + 0.1 x(t-2), x = 1 + u - u^2 + 0.2 u^3.

    Cubic reading of eq. (33) (``docs/models.md#hammerstein-plant``).  Static map y = 2.2 x(u),
    invertible for u < 0.613 (local maximum of x).  Outputs after the step at ``t_k``:
    ``y = y_{k+1} + d``, ``y_p = y_{k+1}``, ``x = x(u_k)``.
    """

    description = ("Hammerstein plant (Shafiq & Butt 2011 eqs. 32-33, cubic reading): "
                   "y(t) = 0.5 y(t-1) + x(t-1) + 0.1 x(t-2), x = 1 + u - u^2 + 0.2 u^3; output step disturbance")
    default_step_size = 1e-2
    default_stop_time = 60.0
    _d_unit = "1"

    def define(self):
        self.parameters_of(Hammerstein, "y0", "u0")
        _disturbance(self)
        self.input("u", 0.0, "1", "plant input u(t)")
        self.output("y", "1", "measured output y(t) = plant output + disturbance", depends=())
        self.output("y_p", "1", "undisturbed plant output", depends=())
        self.output("x", "1", "output of the static nonlinearity, x(u) of eq. (33), for the last input",
                    depends=())

    def setup(self):
        self.model = self.make_core(Hammerstein)
        self.dist = OutputStep(self.d_time, self.d_value)
        self.y_p = self.model.y
        self.y = self.y_p + self.dist(self._time)
        self.x = hammerstein_x(self.u0)

    def step(self, t, h):
        self.y_p = self.model.step(self.u)
        self.x = self.model.x_prev
        self.y = self.y_p + self.dist(t + h)


class DCMotorSpeed(AicoSlave):
    """[SB11] eq. (34): DC motor speed, discrete, K1..K5 computed by the core from the motor parameters.

    ``w(n+1) = K1 w(n) + K2 w(n-1) + K3 sign(w(n)) w(n)^2 + K4 sign(w(n-1)) w(n-1)^2 + K5 v_a(n)``.
    The coefficient formulas printed under eq. (34) are dimensionally inconsistent
    (powers of Ts and minus signs lost) and, with the motor parameters below, put a
    pole at 1.23 (unstable) for Ts = 10 ms.  This FMU uses the consistent
    discretisation of ``docs/models.md#dc-motor-speed-model`` (:func:`aicosim.plants.honn_plants.dc_motor_coefficients`),
    which keeps the exact steady state ``(Ra D + K^2) w = K v_a - Ra xi w^2``; the
    default parameters (the Weerasooriya/Rubaai candidate set, an unverified
    assumption) give K1..K5 = 1.2816, -0.42023, -5.72e-4, 2.41e-4, 0.039045 and poles
    0.641 +- 0.098j at Ts = 10 ms.  Ts must equal the communication step.
    """

    description = ("DC motor speed (Shafiq & Butt 2011 eq. 34, after Rubaai & Kotaru 2000), K1..K5 from the "
                   "motor parameters by the consistent discretisation (the printed formulas are unstable)")
    default_step_size = 1e-2
    default_stop_time = 60.0
    _d_unit = "rad/s"

    def define(self):
        self.parameters_of(MotorCore)       # Ra, La, J, D, K, xi, Ts, w0
        _disturbance(self)
        self.input("v_a", 0.0, "V", "armature terminal voltage v_a(n)")
        self.output("y", "rad/s", "measured speed = w + disturbance", depends=())
        self.output("omega", "rad/s", "motor speed w(n), undisturbed", depends=())
        for i, unit in enumerate(("1", "1", "s/rad", "s/rad", "rad/(s.V)")):
            self.output(f"K{i + 1}", unit, f"coefficient K{i + 1} of eq. (34) (constant)", depends=())

    def setup(self):
        self.model = self.make_core(MotorCore)
        self.dist = OutputStep(self.d_time, self.d_value)
        for i, k in enumerate(self.model.coefficients):
            setattr(self, f"K{i + 1}", float(k))
        self.omega = self.model.w
        self.y = self.omega + self.dist(self._time)

    def step(self, t, h):
        if abs(h - self.Ts) > 1e-9 * self.Ts:
            raise ModelError(f"communication step {h:g} s differs from the discretisation sample Ts = "
                             f"{self.Ts:g} s (K1..K5 depend on Ts): set Ts to the loop's step")
        self.omega = self.model.step(self.v_a)
        self.y = self.omega + self.dist(t + h)


class ScalarNonlinearPlant(AicoSlave):
    """[SB11] eq. (38), continuous time: y' = u - 0.1 log(|y| + 0.1) - 0.1 y^2 (RK4, input held).

    Reading (``docs/models.md#scalar-nonlinear-plant``): derivative and |y| restored, natural log.
    Only locally stable (equilibria +-0.599 for u = 0); below the unstable one it
    escapes to -inf in finite time, which this FMU reports as an error
    (``|y| > y_limit``) naming the time, instead of overflowing.
    """

    description = ("Scalar nonlinear plant (Shafiq & Butt 2011 eq. 38, continuous-time reading): "
                   "y' = u - 0.1 log(|y| + 0.1) - 0.1 y^2, RK4 substeps with the input held")
    default_step_size = 1e-3
    default_stop_time = 100.0
    _d_unit = "1"

    def define(self):
        self.parameters_of(ScalarNonlinear)      # y0, substeps, y_limit
        _disturbance(self)
        self.input("u", 0.0, "1/s", "plant input u(t), held over the step")
        self.output("y", "1", "measured output y(t) = plant output + disturbance", depends=())
        self.output("y_p", "1", "undisturbed plant output", depends=())

    def setup(self):
        self.model = self.make_core(ScalarNonlinear)
        self.model.t = self._time
        self.dist = OutputStep(self.d_time, self.d_value)
        self.y_p = self.model.y
        self.y = self.y_p + self.dist(self._time)

    def step(self, t, h):
        self.model.t = t
        self.y_p = self.model.step(self.u, h)
        self.y = self.y_p + self.dist(t + h)
