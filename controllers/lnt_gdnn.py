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
        theta = rng.uniform(-self.w_init, self.w_init, n_ * m_ + 2 * n_ + 1).tolist()
        if not self.bias:
            theta[n_ * m_:n_ * m_ + n_] = [0.0] * n_
            theta[-1] = 0.0
        # the weights on plain Python floats (numpy's cost per call on a 4 x 4 network was most of
        # the controller's time, issue 18), neuron by neuron: (row j of W1, b1_j, w2_j); and b2
        self.neurons = [(theta[j * m_:(j + 1) * m_], theta[n_ * m_ + j], theta[n_ * m_ + n_ + j])
                        for j in range(n_)]
        self.b2 = theta[-1]
        # the gradient of u(k-i) for the last `delay` samples (zero before the first ones), as
        # ([(g1_j, S_j) for each j], z): du/dW1_ji = g1_j z_i, du/db1_j = g1_j, du/dw2_j = S_j,
        # du/db2 = 1 (see sample)
        self.ring: list = [([(0.0, 0.0)] * n_, (0.0,) * m_)] * self.delay
        self.slot = 0
        self.n_r = m_ - m_ // 2 if self.inputs == 0 else 0
        self.z = [float(self.x)] * m_ if self.inputs == 1 else [0.0] * m_
        self.four = m_ == 4         # four inputs ([LNT] Sec. 5: m = n = 4): the sums over i written out
        self.u = 0.0
        self.k = -1

    @property
    def W1(self) -> list[list[float]]:
        """The input weights ``W1_ji``, row j for hidden neuron j (copies)."""
        return [list(row) for row, _, _ in self.neurons]

    @property
    def b1(self) -> list[float]:
        """The hidden biases ``b1_j`` (a copy)."""
        return [b for _, b, _ in self.neurons]

    @property
    def w2(self) -> list[float]:
        """The output weights ``w2_j`` (a copy)."""
        return [w for _, _, w in self.neurons]

    @property
    def theta(self) -> np.ndarray:
        """All weights as one vector (a copy): ``W1`` row-major, ``b1``, ``w2``, ``b2``."""
        return np.array([w for row in self.W1 for w in row] + self.b1 + self.w2 + [self.b2])

    @property
    def rows(self) -> list[np.ndarray]:
        """The stored gradients ``du/dtheta`` (ordered as :attr:`theta`) by ring slot (copies)."""
        return [self._flat(g) for g in self.ring]

    def _flat(self, grad) -> np.ndarray:
        gs, z = grad
        g1, S = [g for g, _ in gs], [s for _, s in gs]
        bias = 1.0 if self.bias else 0.0
        return np.array([g * zi for g in g1 for zi in z] + [g * bias for g in g1] + S + [bias])

    def _shifted(self, z: list, r: float, y: float) -> list:
        """The inputs of sample k from those of k-1 (a new list; inputs = 1: ``z`` itself, constant)."""
        if self.inputs == 1:
            return z
        nr, scale = self.n_r, self.scale
        # z = [r(k), r(k-1), ..., y(k), y(k-1), ...] / scale
        return [r / scale] + z[0:nr - 1] + [y / scale] + z[nr:-1]

    def _forward(self, z: list) -> tuple[list, float]:
        """Hidden outputs ``S_j = tanh(alpha (sum_i W1_ji z_i + b1_j))`` and ``u = sum_j w2_j S_j + b2``
        (sums in index order)."""
        alpha, tanh = self.alpha, math.tanh
        S = []
        u = 0.0
        for row, b, w in self.neurons:
            a = 0.0
            for wi, zi in zip(row, z):
                a += wi * zi
            s = tanh((a + b) * alpha)
            S.append(s)
            u += w * s
        return S, u + self.b2

    def sample(self, r: float, y: float) -> float:
        """Sample k: learn from ``e(k) = r(k) - y(k)``, then return ``u(k)``.

        One pass over the hidden neurons j does, for each: the update of its weights
        ``w(k+1) = w(k) + eta e(k) sgn(J_p) du(k-d)/dw`` (none in the first d samples: the
        stored gradients are zero and ``c = 0``), its output ``S_j = tanh(alpha (sum_i W1_ji
        z_i + b1_j))`` with the new weights and inputs, its term ``w2_j S_j`` of ``u`` and
        its gradient factor ``g1_j = alpha (1 - S_j^2) w2_j`` (``du/dW1_ji = g1_j z_i``,
        ``du/db1_j = g1_j``, ``du/dw2_j = S_j``, ``du/db2 = 1``).  With four inputs the loop
        over i is written out (the same operations in the same order, so the same numbers:
        ``tests/test_lnt_cores.py``); its row of ``W1`` is then a tuple.
        """
        e = r - y
        if not math.isfinite(e):
            raise ModelError(f"GDNN: tracking error became {e}; the loop diverged")
        self.k += 1
        slot = self.slot
        gs, zg = self.ring[slot]                          # du(k-d)/dw, stored d samples ago
        c = self.eta * self.sign * e if self.k >= self.delay else 0.0
        z = self.z
        if self.n_r:                                      # taps (inputs = 0): z(k) as in _shifted
            nr, scale = self.n_r, self.scale
            self.z = z = [r / scale] + z[0:nr - 1] + [y / scale] + z[nr:-1]
        alpha, tanh, bias = self.alpha, math.tanh, self.bias
        neurons, grads = [], []
        u = 0.0
        if self.four:
            z1, z2, z3, z4 = z
            d1, d2, d3, d4 = zg
            for ((q1, q2, q3, q4), b, w), (g, sg) in zip(self.neurons, gs):     # q: row j of W1
                gc = g * c
                q1 += gc * d1                             # W1_ji += c du/dW1_ji = c g1_j z_i(k-d)
                q2 += gc * d2
                q3 += gc * d3
                q4 += gc * d4
                a = 0.0 + q1 * z1 + q2 * z2 + q3 * z3 + q4 * z4     # sum_i W1_ji z_i
                if bias:
                    b += gc                               # b1_j += c du/db1_j
                w += sg * c                               # w2_j += c du/dw2_j
                s = tanh((a + b) * alpha)
                u += w * s
                neurons.append(((q1, q2, q3, q4), b, w))
                grads.append((((1.0 - s * s) * w) * alpha, s))   # (g1_j, S_j) of u(k)
            return self._finish(u, neurons, grads, slot, z, c)
        for (row, b, w), (g, sg) in zip(self.neurons, gs):
            gc = g * c
            new = []
            a = 0.0
            for wi, zgi, zi in zip(row, zg, z):
                wi += gc * zgi                            # W1_ji += c du/dW1_ji
                a += wi * zi                              # sum_i W1_ji z_i
                new.append(wi)
            if bias:
                b += gc                                   # b1_j += c du/db1_j
            w += sg * c                                   # w2_j += c du/dw2_j
            s = tanh((a + b) * alpha)
            u += w * s
            neurons.append((new, b, w))
            grads.append((((1.0 - s * s) * w) * alpha, s))   # (g1_j, S_j) of u(k)
        return self._finish(u, neurons, grads, slot, z, c)

    def _finish(self, u: float, neurons: list, grads: list, slot: int, z: list, c: float) -> float:
        """The end of :meth:`sample`: the output bias, the checks, the new state."""
        if self.bias:
            self.b2 += c                                  # b2 += c du/db2
        u += self.b2
        if not math.isfinite(u):
            raise ModelError(f"GDNN: output became {u}; the weights diverged")
        if not abs(u) <= self.output_max:
            self.model_diverged("u", u, "output_max", self.output_max, "GDNN output")
        self.neurons = neurons
        self.ring[slot] = (grads, z)                      # z is never changed in place
        self.slot = (slot + 1) % self.delay
        self.u = u
        return u

    def output_at(self, r: float, y: float) -> float:
        """The output the current weights give for inputs ``r``, ``y`` (no learning, state unchanged)."""
        return self._forward(self._shifted(self.z, r, y))[1]

    def max_abs_weight(self) -> float:
        """Largest absolute weight (exact; a non-finite weight propagates as NaN or inf)."""
        w = [self.b2]
        for row, b, v in self.neurons:
            w.extend(row)
            w.append(b)
            w.append(v)
        return _max_abs(w)
