"""Test facades that misbehave on purpose: raise, emit NaN, refuse parameters."""
import numpy as np

from aicosim.core import Core, ModelError
from aicosim.facade import AicoSlave


class TestRamp(AicoSlave):
    """y(t) = slope * t, with an optional fault: NaN or an exception from ``fault_time`` on."""

    description = "Test block: ramp y = slope*t with injectable faults"

    def define(self):
        self.parameter("slope", 1.0, "1/s", "ramp slope")
        self.parameter("fault_time", -1.0, "s", "time from which the fault acts (<0: never)")
        self.parameter("fault", 0, "1", "kind of fault", choices={0: "none", 1: "NaN output",
                                                                 2: "Python exception", 3: "ModelError",
                                                                 4: "Inf output"})
        self.output("y", "1", "slope*t", depends=())

    def setup(self):
        self.y = 0.0

    def step(self, t, h):
        t1 = t + h
        if self.fault and self.fault_time >= 0 and t1 >= self.fault_time - 1e-12:
            if self.fault == 1:
                self.y = float("nan")
                return
            if self.fault == 2:
                raise ZeroDivisionError("injected test exception")
            if self.fault == 3:
                raise ModelError("injected model error: state left its domain")
            if self.fault == 4:
                self.y = float("inf")
                return
        self.y = self.slope * t1


class _Walk(Core):
    """A seeded random walk: state in numpy, so FMU state must capture it."""

    def __init__(self, seed, sigma):
        super().__init__()
        self.rng = np.random.default_rng(seed)
        self.sigma = sigma
        self.x = np.zeros(3)

    def step(self, u):
        self.x = 0.9 * self.x + self.sigma * self.rng.standard_normal(3) + u
        if abs(self.x[0]) > 50:
            self.warn_once("big", f"walk is large: {self.x[0]:.3g}")
        return self.x


class TestWalk(AicoSlave):
    """Seeded random walk with numpy state (for FMU-state and reproducibility tests)."""

    description = "Test block: seeded random walk with numpy state"

    def define(self):
        self.parameter("seed", 1, "1", "random seed", low=0)
        self.parameter("sigma", 0.1, "1", "noise level", low=0.0)
        self.input("u", 0.0, "1", "drift input")
        self.output_vector("x", 3, "1", "walk state", depends=())

    def setup(self):
        self.model = _Walk(self.seed, self.sigma)
        self.x[:] = self.model.x

    def step(self, t, h):
        self.x[:] = self.model.step(self.u)


class TestRanged(AicoSlave):
    """Has parameters with ranges, to test the checks at initialisation."""

    description = "Test block: parameters with ranges"

    def define(self):
        self.parameter("a", 1.0, "1", "must be in (0, 10]", low=0.0, high=10.0, low_open=True)
        self.parameter("n", 3, "1", "must be 1..5", low=1, high=5)
        self.parameter("flag", False, None, "a boolean")
        self.input("u", 0.0, "1", "input")
        self.output("y", "1", "a*u", depends=("u",))

    def validate(self):
        return [] if self.n <= 4 or self.a < 5 else ["invalid parameters: n = 5 needs a < 5"]

    def setup(self):
        self.y = self.a * self.u

    def step(self, t, h):
        self.y = self.a * self.u


class TestForgetful(AicoSlave):
    """Keeps its state on the facade, declared nowhere: the FMU state must hold it all the same.

    ``y = u(k) + u(k-1) + u(k-2) + (t - t_on)``, where the input history is a facade array
    updated in place and ``t_on``, the time ``u`` first exceeded 0.5, is an attribute that only
    exists from then on (a restored state from before must remove it).
    """

    description = "Test block: state kept in undeclared facade attributes (for the FMU state tests)"

    def define(self):
        self.input("u", 0.0, "1", "input")
        self.output("y", "1", "sum of the last three inputs plus the time since u first exceeded 0.5",
                    depends=())

    def setup(self):
        self._hist = np.zeros(3)
        self.y = 0.0

    def step(self, t, h):
        self._hist[1:] = self._hist[:-1]
        self._hist[0] = self.u
        if self.u > 0.5 and not hasattr(self, "_t_on"):
            self._t_on = t
        self.y = float(self._hist.sum()) + (t - self._t_on if hasattr(self, "_t_on") else 0.0)
