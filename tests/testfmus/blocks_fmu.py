"""Test facades: gain, discrete integrator, step counter.

They are deliberately trivial so that loops built from them have closed-form
answers (see ``tests/test_master.py``).
"""
from aicosim.facade import AicoSlave


class TestGain(AicoSlave):
    """y = k * u (direct feedthrough)."""

    description = "Test block: static gain y = k*u (feedthrough)"

    def define(self):
        self.parameter("k", 1.0, "1", "gain", low=-1e6, high=1e6)
        self.input("u", 0.0, "1", "input")
        self.output("y", "1", "k*u", depends=("u",))

    def setup(self):
        self.y = self.k * self.u

    def step(self, t, h):
        self.y = self.k * self.u


class TestIntegrator(AicoSlave):
    """Forward-Euler integrator x(t+h) = x(t) + h*u(t) (state output)."""

    description = "Test block: forward-Euler integrator x(t+h) = x(t) + h*u(t)"

    def define(self):
        self.parameter("x0", 0.0, "1", "initial state")
        self.input("u", 0.0, "1", "derivative input")
        self.output("x", "1", "state", depends=())

    def setup(self):
        self.x = self.x0

    def step(self, t, h):
        self.x = self.x + h * self.u


class TestCounter(AicoSlave):
    """Counts its steps; outputs the count, the last step's start time and size."""

    description = "Test block: counts doStep calls (for multi-rate tests)"

    def define(self):
        self.input("u", 0.0, "1", "a sampled input")
        self.output("n", "1", "number of steps taken", depends=())
        self.output("t_last", "s", "start time of the last step", depends=())
        self.output("h_last", "s", "size of the last step", depends=())
        self.output("u_seen", "1", "input value seen at the last step", depends=())

    def setup(self):
        self.n = 0.0
        self.t_last = -1.0
        self.h_last = 0.0
        self.u_seen = self.u

    def step(self, t, h):
        self.n += 1.0
        self.t_last = t
        self.h_last = h
        self.u_seen = self.u


class TestUnitSource(AicoSlave):
    """Constant outputs in deg, degC and s (for unit-conversion tests)."""

    description = "Test block: constant outputs angle (deg), temp (degC), period (s)"

    def define(self):
        self.parameter("angle0", 0.0, "deg", "angle output")
        self.parameter("temp0", 0.0, "degC", "temperature output")
        self.parameter("period0", 1.0, "s", "period output")
        self.output("angle", "deg", "angle0", depends=())
        self.output("temp", "degC", "temp0", depends=())
        self.output("period", "s", "period0", depends=())

    def setup(self):
        self.angle, self.temp, self.period = self.angle0, self.temp0, self.period0

    def step(self, t, h):
        self.setup()


class TestUnitSink(AicoSlave):
    """Inputs in rad, K, s and 1/s and a parameter in s, echoed as outputs (feedthrough)."""

    description = "Test block: echoes its inputs angle (rad), temp (K), period (s), rate (1/s) and parameter tau (s)"

    def define(self):
        self.parameter("tau", 1.0, "s", "a time constant")
        self.input("angle", 0.0, "rad", "an angle")
        self.input("temp", 0.0, "K", "a temperature")
        self.input("period", 0.0, "s", "a period")
        self.input("rate", 0.0, "1/s", "a rate")
        for n, unit in (("angle", "rad"), ("temp", "K"), ("period", "s"), ("rate", "1/s")):
            self.output(f"{n}_seen", unit, f"the input {n}", depends=(n,))
        self.output("tau_seen", "s", "the parameter tau", depends=())

    def setup(self):
        self.angle_seen, self.temp_seen, self.period_seen = self.angle, self.temp, self.period
        self.rate_seen, self.tau_seen = self.rate, self.tau

    def step(self, t, h):
        self.setup()
