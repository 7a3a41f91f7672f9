"""FMU facades of the reference generators (see :mod:`aicosim.plants.signals`).

Outputs are functions of time only (``dependencies=""``): after ``doStep(t, h)``
they hold the value at ``t + h``, so in Gauss-Seidel order a controller reading
them sees ``r(t_k)`` at its step ``t_k``.
"""
import math

from aicosim.facade import AicoSlave
from aicosim.plants.signals import RandomLevels as RandomLevelsCore
from aicosim.plants.signals import SineSum

N_TERMS = 4


class SineSource(AicoSlave):
    """offset + step + sum of up to four sines (periods in seconds), with derivatives."""

    description = ("Reference generator: y(t) = offset + step_value*[t >= step_time] + "
                   "sum_i a_i sin(2 pi t/T_i + phi_i), periods in s (LNT eqs 20, 22, 23 read with k in s)")
    default_step_size = 1e-3
    default_stop_time = 200.0

    def define(self):
        self.parameter("offset", 0.0, "1", "constant offset")
        self.parameter_vector("a", [0.0] * N_TERMS, "1", "amplitude of sine i")
        self.parameter_vector("T", [1.0] * N_TERMS, "s", "period of sine i", low=0.0, low_open=True)
        self.parameter_vector("phi", [0.0] * N_TERMS, "rad", "phase of sine i")
        self.parameter("step_time", -1.0, "s", "time of the step (negative: no step)")
        self.parameter("step_value", 0.0, "1", "height of the step")
        self.output("y", "1", "reference value r(t)", depends=())
        self.output("dy", "1/s", "first time derivative of r", depends=())
        self.output("d2y", "1/s2", "second time derivative of r", depends=())

    def setup(self):
        step_time = self.step_time if self.step_time >= 0 else math.inf
        self.model = SineSum(self.a, self.T, self.phi, self.offset, step_time, self.step_value)
        self.y, self.dy, self.d2y = self.model.value(self._time)

    def step(self, t, h):
        self.y, self.dy, self.d2y = self.model.value(t + h)


class RandomLevels(AicoSlave):
    """Seeded random piecewise-constant levels, uniform in [low, high], new level every hold seconds."""

    description = ("Reference generator: random piecewise-constant levels uniform in [low, high], "
                   "a new level every `hold` s, from `seed` (A10: random set-points, 3 s hold)")
    default_step_size = 1e-2
    default_stop_time = 30.0

    def define(self):
        self.parameter("low", 0.0, "1", "lowest level")
        self.parameter("high", 1.0, "1", "highest level")
        self.parameter("hold", 3.0, "s", "hold time of each level", low=0.0, low_open=True)
        self.parameter("seed", 1, "1", "random seed", low=0)
        self.output("y", "1", "current level", depends=())

    def validate(self):
        return [] if self.high >= self.low else [
            f"invalid parameters: high = {self.high} must be >= low = {self.low}"]

    def setup(self):
        self.model = RandomLevelsCore(self.low, self.high, self.hold, self.seed, self._time)
        self.y = self.model.level(self._time)

    def step(self, t, h):
        self.y = self.model.level(t + h)
