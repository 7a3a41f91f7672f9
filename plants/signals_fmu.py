"""FMU facades of the reference generators (see :mod:`aicosim.plants.signals`).

Outputs are functions of time only (``dependencies=""``): after ``doStep(t, h)``
they hold the value at ``t + h``, so in Gauss-Seidel order a controller reading
them sees ``r(t_k)`` at its step ``t_k``.
"""
from aicosim.facade import AicoSlave
from aicosim.plants.signals import RandomLevels as RandomLevelsCore
from aicosim.plants.signals import SineSum


class SineSource(AicoSlave):
    """offset + step + sum of up to four sines (periods in seconds), with derivatives."""

    description = ("Reference generator: y(t) = offset + step_value*[t >= step_time] + "
                   "sum_i a_i sin(2 pi t/T_i + phi_i), periods in s (LNT eqs 20, 22, 23 read with k in s)")
    default_step_size = 1e-3
    default_stop_time = 200.0

    def define(self):
        self.parameters_of(SineSum)      # offset, a[1..4], T[1..4], phi[1..4], step_time, step_value
        self.output("y", "1", "reference value r(t)", depends=())
        self.output("dy", "1/s", "first time derivative of r", depends=())
        self.output("d2y", "1/s2", "second time derivative of r", depends=())

    def setup(self):
        self.model = self.make_core(SineSum)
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
        self.parameters_of(RandomLevelsCore, "low", "high", "hold", "seed")
        self.output("y", "1", "current level", depends=())

    def validate(self):
        return [] if self.high >= self.low else [
            f"invalid parameters: high = {self.high} must be >= low = {self.low}"]

    def setup(self):
        self.model = self.make_core(RandomLevelsCore, start_time=self._time)
        self.y = self.model.level(self._time)

    def step(self, t, h):
        self.y = self.model.level(t + h)
