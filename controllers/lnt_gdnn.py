"""Gradient-descent neural-network (GDNN) direct inverse controller: the baseline of [LNT] Sec. 5.

[LNT] (Aftab & Shafiq 2015) compares its controller with a "conventional
gradient descent neural network (GDNN) controller" with learning rate eta
(0.001 in Ex. 1, 0.0001 in Ex. 2) and random initial weights, citing the
backpropagation texts [27-29] and nothing else.  ``docs/models.md#gdnn-baseline``
pins the standard reading, *specialised learning* (Psaltis, Sideris &
Yamamura 1988; Saerens & Soquet 1991): the network is the controller, it is
trained online on the plant output error backpropagated through the plant,
and the plant Jacobian is replaced by its sign::

    E(k)   = 1/2 e(k)^2,  e(k) = r(k) - y(k)
    w(k+1) = w(k) + eta e(k) sgn(J_p) du(k-d)/dw,     sgn(J_p) = +1

(``d = 1`` is the usual one-step credit assignment; ``delay`` makes it a
parameter because the arm has relative degree two.)

Network: the same single-hidden-layer shape as the LNT networks (m inputs,
n hidden ``tanh(alpha .)`` neurons, one linear output), plus (optionally)
a bias on every hidden neuron and on the output, initial weights uniform in
``[-w_init, w_init]``.  Its input set is not given in the paper; ``inputs``
chooses:

``0`` taps
    ``[r(k), r(k-1), ..., y(k), y(k-1), ...] / scale`` -- the first
    ``m - m//2`` entries are reference taps, the rest output taps (m = 4:
    ``r(k), r(k-1), y(k), y(k-1)``).  A textbook inverse controller would take
    ``r(k+1)`` first; this one only sees ``r(k)`` (assumption, ``docs/models.md#gdnn-baseline``).
``1`` constant
    every input is the constant ``x`` (the LNT's excitation); the network
    then learns its output level directly, like an adaptive integral action.

Within sample k: the weights are updated with ``e(k)`` and the stored
gradient of ``u(k-d)``, then ``u(k)`` is computed from the current inputs
(direct feedthrough), and its gradient is stored.
"""
from __future__ import annotations

import math

import numpy as np

from aicosim.controllers.lnt import _max_abs
from aicosim.core import Core, ModelError, Param

__all__ = ["GDNN", "GDNN_INPUTS"]

#: The network input sets (the ``inputs`` parameter): taps of r and y, or the constant excitation x.
GDNN_INPUTS = {0: "taps", 1: "constant"}


class GDNN(Core):
    """Online specialised-learning GDNN controller (see the module docstring)."""

    m = Param(4, "1", "input neurons", low=1, high=64)
    n = Param(4, "1", "hidden neurons", low=1, high=64)
    alpha = Param(1.0, "1", "activation slope alpha in tanh(alpha .)", low=0.0, low_open=True)
    eta = Param(1e-3, "1", "learning rate eta (LNT: 0.001 Ex. 1, 0.0001 Ex. 2)", low=0.0)
    w_init = Param(1.0, "1", "initial weights uniform in [-w_init, w_init]", low=0.0, low_open=True)
    seed = Param(1, "1", "random seed of the initial weights", low=0)
    inputs = Param(0, "1", "network input set", choices=GDNN_INPUTS)
    x = Param(0.5, "1", "constant excitation (inputs = 1)")
    scale = Param(1.0, "1", "input taps are divided by scale (inputs = 0)", low=0.0, low_open=True)
    jacobian_sign = Param(1, "1", "sign of the plant Jacobian dy/du", choices={1: "positive", -1: "negative"})
    delay = Param(1, "1", "credit delay d: e(k) trains the gradient of u(k-d)", low=1, high=100000)
    bias = Param(True, None, "bias on the hidden neurons and the output")
    output_max = Param(1e6, "1", "divergence bound of the network: |u| beyond it is reported once as the weights "
                       "diverging", low=0.0, low_open=True)

    def __init__(self, **values):
        super().__init__(**values)
        if self.inputs == 0 and self.m < 2:
            raise ValueError("inputs = 0 (taps) needs m >= 2 (at least one r and one y tap)")
        self.sign = 1.0 if self.jacobian_sign >= 0 else -1.0
        n_, m_ = self.n, self.m
        rng = np.random.default_rng(self.seed)
        self.nw = n_ * m_ + 2 * n_ + 1
        self.theta = rng.uniform(-self.w_init, self.w_init, self.nw)
        if not self.bias:
            self.theta[n_ * m_:n_ * m_ + n_] = 0.0
            self.theta[-1] = 0.0
        # gradient of u with respect to theta, and a ring of the last `delay` of them
        self.g = np.zeros(self.nw)
        self.ring = np.zeros((self.delay, self.nw))
        self.slot = 0
        self.n_r = m_ - m_ // 2 if self.inputs == 0 else 0
        self.z = np.full(m_, self.x) if self.inputs == 1 else np.zeros(m_)
        self.h = np.empty(n_)
        self.S = np.empty(n_)
        self.tmp = np.empty(n_)
        self.absw = np.empty(self.nw)
        self.step_w = np.empty(self.nw)
        self.u = 0.0
        self.k = -1
        self._bind()

    # Views into theta, g and ring are rebuilt after a copy: copy.deepcopy (FMU state
    # save/restore) copies a view as an independent array, which would cut it off its base.
    _VIEWS = ("W1", "b1", "w2", "b2", "gW1", "gb1", "gw2", "gb2", "rows")

    def _bind(self) -> None:
        self.W1, self.b1, self.w2, self.b2 = self._views(self.theta)
        self.gW1, self.gb1, self.gw2, self.gb2 = self._views(self.g)
        self.rows = [self.ring[i] for i in range(self.delay)]

    def __getstate__(self):
        return {k: v for k, v in self.__dict__.items() if k not in self._VIEWS}

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._bind()

    def _views(self, vec):
        n_, m_ = self.n, self.m
        nm = n_ * m_
        return (vec[:nm].reshape(n_, m_), vec[nm:nm + n_], vec[nm + n_:nm + 2 * n_], vec[nm + 2 * n_:])

    def _shift_inputs(self, r: float, y: float) -> None:
        if self.inputs == 1:
            return
        z, nr = self.z, self.n_r
        # z = [r(k), r(k-1), ..., y(k), y(k-1), ...] / scale
        for i in range(nr - 1, 0, -1):
            z[i] = z[i - 1]
        z[0] = r / self.scale
        for i in range(self.m - 1, nr, -1):
            z[i] = z[i - 1]
        z[nr] = y / self.scale

    def sample(self, r: float, y: float) -> float:
        """Sample k: learn from ``e(k) = r(k) - y(k)``, then return ``u(k)``."""
        e = r - y
        if not math.isfinite(e):
            raise ModelError(f"GDNN: tracking error became {e}; the loop diverged")
        self.k += 1
        row = self.rows[self.slot]
        if self.k >= self.delay:                          # gradient of u(k-d) is stored
            np.multiply(row, self.eta * self.sign * e, out=self.step_w)
            self.theta += self.step_w
        self._shift_inputs(r, y)
        # forward pass
        np.matmul(self.W1, self.z, out=self.h)
        self.h += self.b1
        self.h *= self.alpha
        np.tanh(self.h, out=self.S)
        u = float(np.dot(self.w2, self.S)) + float(self.b2[0])
        if not math.isfinite(u):
            raise ModelError(f"GDNN: output became {u}; the weights diverged")
        if not abs(u) <= self.output_max:
            self.model_diverged("u", u, "output_max", self.output_max, "GDNN output")
        # gradient du/dtheta
        self.gw2[:] = self.S
        np.multiply(self.S, self.S, out=self.tmp)
        np.subtract(1.0, self.tmp, out=self.tmp)
        np.multiply(self.tmp, self.w2, out=self.gb1)
        self.gb1 *= self.alpha
        np.outer(self.gb1, self.z, out=self.gW1)
        if self.bias:
            self.gb2[0] = 1.0
        else:
            self.gb1[:] = 0.0
        row[:] = self.g
        self.slot = (self.slot + 1) % self.delay
        self.u = u
        return u

    def output_at(self, r: float, y: float) -> float:
        """The output the current weights give for inputs ``r``, ``y`` (no learning, state unchanged)."""
        z = self.z.copy()
        saved = self.z
        self.z = z
        try:
            self._shift_inputs(r, y)
        finally:
            self.z = saved
        h = self.alpha * (self.W1 @ z + self.b1)
        return float(np.dot(self.w2, np.tanh(h))) + float(self.b2[0])

    def max_abs_weight(self) -> float:
        """Largest absolute weight (on plain floats, exact; a non-finite weight: numpy, which keeps NaN)."""
        w = self.theta.tolist()
        if not math.isfinite(sum(w)):
            np.abs(self.theta, out=self.absw)
            return float(np.maximum.reduce(self.absw))
        return _max_abs(w)
