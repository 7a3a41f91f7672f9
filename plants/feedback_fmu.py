"""Stabilising output feedback as a visible component of a loop.

LNT Sec. 5, Example 1: ``u_new(k) = lambda3 * (u(k) - K y(k))`` (the arm is
stabilised by output feedback before the LNT controller sees it); LNT Sec. 6.3
uses the same form per MA3000 joint, ``Delta = u - K theta`` with K = 10.
``form = 1`` gives the other common form ``gain * K * (u - y)`` (same closed-loop
pole, DC gain 1 instead of 1/K; ``docs/models.md#ma3000-arm``).
"""
from aicosim.facade import AicoSlave


class OutputFeedback(AicoSlave):
    """u_new = gain*(u - K*y) (form 0) or gain*K*(u - y) (form 1); direct feedthrough."""

    description = ("Stabilising output feedback u_new = gain*(u - K*y) (LNT Sec. 5 Ex. 1 with gain = "
                   "lambda3; Sec. 6.3 Delta = u - K*theta), or gain*K*(u - y)")

    def define(self):
        self.parameter("gain", 1.0, "1", "overall gain (lambda3 in LNT eq. 19)")
        self.parameter("K", 3.0, "1", "output feedback gain K")
        self.parameter("form", 0, "1", "feedback form", choices={0: "gain*(u - K*y)", 1: "gain*K*(u - y)"})
        self.input("u", 0.0, "1", "controller output u")
        self.input("y", 0.0, "1", "measured plant output y")
        self.output("u_new", "1", "input applied to the plant", depends=("u", "y"))

    def _compute(self):
        if self.form == 0:
            return self.gain * (self.u - self.K * self.y)
        return self.gain * self.K * (self.u - self.y)

    def setup(self):
        self.u_new = self._compute()

    def step(self, t, h):
        self.u_new = self._compute()
