"""Lyapunov-function neural-network tracking (LNT) controller, Aftab & Shafiq 2015 (cores).

Reference: M.S. Aftab, M. Shafiq, "Neural networks for tracking of unknown SISO
discrete-time nonlinear dynamic systems", ISA Transactions 59 (2015) 363-374
(cited below as [LNT]; readings of the printed text in ``docs/models.md``, sections
``#reading-the-paper-text`` to ``#gdnn-baseline``).

What is here (numpy only, no FMI):

* :class:`LyapunovNetwork` -- the single-hidden-layer tanh network of [LNT]
  Sec. 3, Fig. 1, with the gradient-free weight updates of Theorem 1.
* :class:`LNT` -- the controller of [LNT] Sec. 4, Fig. 3: a controller network
  (NNC) and an estimator network (NNE), each a :class:`LyapunovNetwork`,
  coupled as in eqs. (9)-(13).
* :class:`LinearAdaptiveFilter` -- the controller "built with eqs. (9) and
  (11)" that [LNT] Fig. 4(b) compares against (Remark 4.2): the same coupling
  with the networks replaced by their closed form.

The network ([LNT] eqs. 2-6)
----------------------------
m inputs ``x_N(k), x_N(k-1), ..., x_N(k-m+1)``, n hidden neurons, one linear
output neuron::

    S_j(k)  = tanh(alpha * sum_i w1_ji(k) x_N(k-i+1))                  (3)
    u_N(k)  = sum_j w2_1j(k) S_j(k)                                     (2)
    e_N(k)  = u_N(k) - d_N(k)                                           (4)
    w2_1j(k) = delta_N(k) / (n S_j(k-1))                                (5)
    w1_ji(k) = phi_j^-1( delta_N(k) / (n w2_1j(k)) ) / (m x_N(k-i+1))   (6)
    delta_N(k) = sqrt(beta) e_N(k-1) + d_N(k)

with ``phi_j^-1(v) = atanh(v)/alpha``.  The dump drops the minus sign of eq.
(4) (``docs/models.md#reading-the-paper-text``); ``e_N = u_N - d_N`` is the only reading
under which eqs. (7)-(8) follow.  Within sample k the weights are first
updated from ``delta_N(k)`` ((5), then (6), which uses the new ``w2_1j(k)``)
and the output is then computed with the new weights ((3), (2)); that is the
order of the paper's proof of Lemma 1.

Algebra the code does *not* use but the tests check: (6) gives
``alpha sum_i w1_ji(k) x_N(k-i+1) = atanh(S_j(k-1))``, so ``S_j(k) =
S_j(k-1)`` (the hidden layer never changes) and ``u_N(k) = delta_N(k)``
exactly (Lemma 1, eq. 8).  The excitation ``x``, the slope ``alpha`` and the
initial weights cancel out of the update; they act on the controller only
through the networks' outputs before the first update (the state at k = -1,
below).  The implementation nevertheless
runs the network and both updates; the identities then hold to rounding,
which is what the tests measure.

The arithmetic is on plain Python floats (``math.tanh``, ``math.atanh``, sums in
the order of their index; numpy's cost per call on 4-element arrays was most of
the controller's time, issue 18).  With the constant excitation, eq. (6) gives
every tap of row j the same weight ``w1_j = atanh(v_j) / (alpha m x)``, so eq.
(3) for such a row is evaluated as ``tanh(w1_j (alpha m x))``; the random
initial rows are summed tap by tap.

Numerical guards (defined behaviour, reported once through ``warn_once``,
counted in ``counts``):

* ``|S_j(k-1)| < S_MIN`` (vanishing divisor of eq. 5): ``S_j(k-1)`` is
  replaced by ``+-S_MIN`` (sign kept, + for an exact zero), which bounds
  ``|w2_1j| <= |delta| / (n S_MIN)``.
* ``|w2_1j(k)| < W2_MIN`` (vanishing divisor of eq. 6; happens when
  ``delta_N(k) = 0``): row j of ``w1`` is held at its previous value.
  Since eq. (6) would reproduce ``S_j(k-1)`` anyway, this is the limit of (6).
* ``|delta / (n w2_1j)| >= 1`` (atanh outside (-1, 1); happens when a hidden
  neuron is saturated, ``S_j = +-1.0`` in floating point, e.g. for a large
  ``x``): the argument is clipped to ``+-(1 - 2**-53)``, the largest double
  below 1, so ``atanh`` stays finite (about 18.7).
* a non-finite ``delta`` raises :class:`~aicosim.core.ModelError` (the loop
  diverged); nothing silently becomes NaN.

The coupled controller ([LNT] Sec. 4, Fig. 3, eqs. 9-13)
--------------------------------------------------------
The NNE's desired response is the NNC's output, ``d_E = u_C``; the NNC's
desired response is the NNE's output, ``d_C = u_E``; the NNC learns from the
closed-loop error ``e_C(k) = e(k) = r(k) - y(k)`` ("The weights of the neural
network controller are updated by ... e_N(k) = e(k) = r(k) - y(k)"); the NNE
from its own error ``e_E(k) = u_E(k) - u_C(k)`` (eq. 4 with ``d_E = u_C``)::

    delta_E(k) = sqrt(beta_E) e_E(k-1) + u_C(.)      ->  NNE  ->  u_E(k)
    delta_C(k) = sqrt(beta_C) e_C(k-1) + u_E(.)      ->  NNC  ->  u_C(k) = u(k)

Each network's output equals its ``delta`` (Lemma 1), so ``u_E`` depends on
``u_C`` and ``u_C`` on ``u_E`` with unit gain, inside one sample: an algebraic
loop whose loop gain is exactly 1, i.e. eqs. (9) and (11) taken at the same
``k`` do not determine ``u`` at all (substituting one into the other leaves
only the constraint ``sqrt(beta_C) e_C(k-1) + sqrt(beta_E) e_E(k-1) = 0``).
It must be broken by a one-sample delay on one of the two paths.  ``ordering``
chooses where:

``0`` estimator first (default)
    The NNE steps first with ``d_E(k) = u_C(k-1)``; the NNC then uses the
    NNE's fresh ``d_C(k) = u_E(k)``.  Reason, from Fig. 3 and its text: "This
    scheme employs the ... estimator (NNE) to generate the desired trajectory
    d_N(k) = u_E(k) for the controller (NNC) to compute the control input
    u_C(k) = u(k)" -- the NNC consumes ``u_E(k)`` of the same sample, so the
    NNE is evaluated first, and the only NNC output it can see is the
    previous one.  With this ordering ``e_E(k) = u_E(k) - u_C(k) =
    -sqrt(beta_C) e_C(k-1)``, which is eq. (12) (the dump lost its minus
    sign); eq. (10) then does not hold.
``1`` controller first
    The NNC steps first with ``d_C(k) = u_E(k-1)``; the NNE then learns
    ``d_E(k) = u_C(k)``.  Then ``e_E(k) = sqrt(beta_E) e_E(k-1)`` (eq. 10 and
    Lemma 1 for the NNE, exactly), ``e_E -> 0`` whatever the plant does, and
    eq. (12) does not hold.
``2`` parallel
    Both networks use the other's previous output (a Jacobi step).

``e_C(k-1)`` in ``delta_C(k)`` is read literally: the error of the previous
sample, ``r(k-1) - y(k-1)``.  So ``u(k)`` is a function of the controller's
state (no direct feedthrough from ``r(k)``, ``y(k)``).

State at k = -1 (assumption; the paper only says the weights are initialised
at random in [-1, 1]): both networks hold their random initial weights,
``S_j(-1)`` and ``u_N(-1)`` are what these weights give, ``e_E(-1) =
u_E(-1) - u_C(-1)`` and ``e_C(-1) = 0`` (nothing measured yet).  The random
initial weights therefore act only through the initial outputs
``u_C(-1), u_E(-1)`` and through ``S_j(-1)``.
"""
from __future__ import annotations

import math

import numpy as np

from aicosim.core import Core, ModelError, Param

__all__ = ["LyapunovNetwork", "LNT", "LinearAdaptiveFilter", "ORDERINGS", "ORDER_CHOICES", "S_MIN", "W2_MIN",
           "ATANH_MAX"]

#: Ways to break the NNC-NNE algebraic loop inside one sample (see module docstring).
ORDERINGS = {0: "estimator first (NNE with u_C(k-1), then NNC with u_E(k))",
             1: "controller first (NNC with u_E(k-1), then NNE with u_C(k))",
             2: "parallel (both with the other's output of sample k-1)"}
#: Their short names (the allowed values of the ``ordering`` parameter).
ORDER_CHOICES = {0: "estimator_first", 1: "controller_first", 2: "parallel"}
assert set(ORDER_CHOICES) == set(ORDERINGS)

#: Smallest |S_j(k-1)| used as the divisor of eq. (5).
S_MIN = 1e-12
#: Smallest |w2_1j(k)| used as the divisor of eq. (6); below it row j of w1 is held.
W2_MIN = 1e-250
#: Largest |argument| of atanh in eq. (6): the largest double below 1.
ATANH_MAX = 1.0 - 2.0 ** -53
#: Largest |S_j(k-1)| for the unguarded path (16 units in the last place below 1).
S_SAFE = 1.0 - 2.0 ** -49


def _max_abs(values: list) -> float:
    """``max |v|`` of floats, exactly (|.|, min and max round nothing; +0.0 for zeros).

    A non-finite value takes numpy's path, which propagates NaN (Python's ``min``/``max``
    would depend on where the NaN sits).  The smallest and the largest value are the ends of
    ``sorted(values)``, which compares floats without the rich comparison that ``min`` and
    ``max`` call per element (half their time on 16 values).
    """
    if not math.isfinite(sum(values)):
        return float(np.max(np.abs(values)))
    v = sorted(values)
    lo, hi = v[0], v[-1]
    return abs(hi) if hi >= -lo else -lo


class LyapunovNetwork:
    """One single-hidden-layer tanh network with the updates of [LNT] Theorem 1.

    Parameters
    ----------
    m, n : int
        Input and hidden neurons (Fig. 1).
    alpha : float
        Slope of the activation ``tanh(alpha .)`` (eq. 3).
    x : float
        Constant excitation ``x_N(k) = x`` on every input tap (Sec. 5: x(k) = 0.5).
    w_init : float
        Initial weights are uniform in ``[-w_init, w_init]``.
    rng : numpy.random.Generator
        Source of the initial weights (``w1`` row by row, then ``w2``).
    owner : aicosim.core.Core
        Receives the guard warnings.
    name : str
        "NNC" or "NNE", used in messages.

    State, on plain Python floats (a network has a few weights; numpy's per-call cost on
    4-element arrays was most of the controller's time, issue 18): ``w2`` (list of n),
    ``rows`` (row j of ``w1``: a float when every tap of the row has that weight, as eq. (6)
    gives with a constant excitation, else the list of its m weights; ``uniform`` when every
    row is a float), ``S`` (hidden
    outputs at the current sample), ``S0`` (hidden outputs of the initial weights,
    ``S(-1)``), ``u`` (network output), ``delta`` (last learning signal).  ``w1`` is the
    n x m numpy array of the weights (a copy, for inspection).
    """

    def __init__(self, m: int, n: int, alpha: float, x: float, w_init: float,
                 rng: np.random.Generator, owner: Core, name: str):
        self.m, self.n, self.alpha, self.name = int(m), int(n), float(alpha), name
        self.owner = owner
        w1 = rng.uniform(-w_init, w_init, (self.n, self.m))
        self.w2 = rng.uniform(-w_init, w_init, self.n).tolist()
        self.rows = w1.tolist()                   # random initial weights: a list per row
        self.uniform = False                      # every row a float (after an unguarded update)
        self.ax = self.alpha * float(x)           # alpha x_N: eq. (3) as tanh(sum_i w1_ji (alpha x_i))
        # alpha m x_N and its inverse: eq. (6) with phi^-1(v) = atanh(v)/alpha and x_N(k-i+1) = x,
        # w1_ji = atanh(v_j) / (alpha m x); eq. (3) for such a row: alpha sum_i w1_ji x = w1_j (alpha m x)
        self.amx = self.alpha * self.m * float(x)
        self.inv_amx = 1.0 / self.amx
        self.dmin = self.n * W2_MIN               # |delta| below it: some |w2_1j| < W2_MIN
        self.four = self.n == 4                   # four hidden neurons ([LNT] Sec. 5): update written out
        self.S = self._forward()
        self.S0 = list(self.S)
        self.u = self._output()                   # output of the initial weights, u_N(-1)
        self.delta = math.nan

    @property
    def w1(self) -> np.ndarray:
        """The input weights ``w1_ji`` as an n x m array (a copy)."""
        return np.array([[r] * self.m if r.__class__ is float else r for r in self.rows])

    def _forward(self) -> list:
        """Eq. (3): ``S_j = tanh(alpha sum_i w1_ji x_i)`` for every row, summed over i in order."""
        ax, amx, tanh = self.ax, self.amx, math.tanh
        S = []
        for r in self.rows:
            if r.__class__ is float:
                S.append(tanh(r * amx))           # the m equal taps of a row of eq. (6)
            else:
                z = 0.0
                for w in r:
                    z += w * ax
                S.append(tanh(z))
        return S

    def _output(self) -> float:
        """Eq. (2): ``u_N = sum_j w2_1j S_j``, summed over j in order."""
        u = 0.0
        for w, s in zip(self.w2, self.S):
            u += w * s
        return u

    def update(self, delta: float) -> float:
        """One sample: weights from ``delta`` (eqs. 5, 6), then the output (eqs. 3, 2).

        Returns ``u_N(k)``.  ``self.S`` holds ``S(k-1)`` on entry and ``S(k)`` on exit.
        The fast path, one pass over the neurons, is taken when no guard can fire: every
        ``|S_j(k-1)|`` in ``[S_MIN, S_SAFE]`` (then the atanh argument, ``S_j(k-1)`` up
        to two roundings, stays below 1) and ``|delta| >= n W2_MIN`` (then no
        ``|w2_1j| = |delta| / (n |S_j|)`` is below ``W2_MIN``).  With four hidden neurons
        (the paper's networks) that pass is written out neuron by neuron: the same operations
        in the same order, so the same numbers (``tests/test_lnt_cores.py``).
        """
        if not math.isfinite(delta):
            raise ModelError(f"{self.name}: learning signal delta became {delta}; the loop diverged")
        dn = delta / self.n
        if abs(delta) >= self.dmin and self.four:
            s1, s2, s3, s4 = self.S
            if (S_MIN <= abs(s1) <= S_SAFE and S_MIN <= abs(s2) <= S_SAFE and S_MIN <= abs(s3) <= S_SAFE
                    and S_MIN <= abs(s4) <= S_SAFE):
                inv_amx, amx, atanh, tanh = self.inv_amx, self.amx, math.atanh, math.tanh
                w1, w2, w3, w4 = dn / s1, dn / s2, dn / s3, dn / s4            # eq. (5)
                a1 = atanh(dn / w1) * inv_amx                                 # eq. (6)
                a2 = atanh(dn / w2) * inv_amx
                a3 = atanh(dn / w3) * inv_amx
                a4 = atanh(dn / w4) * inv_amx
                s1, s2, s3, s4 = tanh(a1 * amx), tanh(a2 * amx), tanh(a3 * amx), tanh(a4 * amx)  # eq. (3)
                self.w2, self.rows, self.S = [w1, w2, w3, w4], [a1, a2, a3, a4], [s1, s2, s3, s4]
                self.uniform = True
                self.delta = delta
                self.u = u = 0.0 + w1 * s1 + w2 * s2 + w3 * s3 + w4 * s4        # eq. (2)
                return u
        elif abs(delta) >= self.dmin:
            inv_amx, amx, atanh, tanh = self.inv_amx, self.amx, math.atanh, math.tanh
            w2, rows, S = [], [], []
            u = 0.0
            for s in self.S:
                if not S_MIN <= abs(s) <= S_SAFE:
                    break                                    # a guard may fire: the careful path
                w = dn / s                                   # eq. (5): delta / (n S_j(k-1))
                a = atanh(dn / w) * inv_amx                  # eq. (6): atanh(delta / (n w2_1j)) / (alpha m x)
                s = tanh(a * amx)                            # eq. (3) with the new row (m equal taps)
                u += w * s                                   # eq. (2)
                w2.append(w)
                rows.append(a)
                S.append(s)
            else:
                self.w2, self.rows, self.S = w2, rows, S
                self.uniform = True
                self.delta = delta
                self.u = u
                return u
        self._guarded_update(dn)
        # eqs. (3), (2): forward pass with the new weights
        self.S = self._forward()
        self.u = u = self._output()
        self.delta = delta
        return u

    def _guarded_update(self, dn: float) -> None:
        """Eqs. (5), (6) neuron by neuron with the guards of the module docstring."""
        S, w2, rows = self.S, self.w2, self.rows
        small = held = clipped = False
        for j in range(self.n):
            s = S[j]
            if abs(s) < S_MIN:
                s = -S_MIN if s < 0 else S_MIN
                small = True
            w2[j] = dn / s                                   # eq. (5)
            if abs(w2[j]) < W2_MIN:
                held = True                                  # eq. (6) is 0/0: hold row j of w1
                continue
            v = dn / w2[j]                                   # eq. (6)
            if v > ATANH_MAX:
                v, clipped = ATANH_MAX, True
            elif v < -ATANH_MAX:
                v, clipped = -ATANH_MAX, True
            rows[j] = math.atanh(v) * self.inv_amx
        self.uniform = all(r.__class__ is float for r in rows)
        if small:
            self.owner.warn_once(f"{self.name}.small_S",
                                 f"{self.name}: a hidden output |S_j(k-1)| fell below {S_MIN:g}; eq. (5) "
                                 f"divides by it, so it is replaced by +-{S_MIN:g}")
        if held:
            self.owner.warn_once(f"{self.name}.small_w2",
                                 f"{self.name}: |w2_1j(k)| fell below {W2_MIN:g} (delta = 0); eq. (6) "
                                 "divides by it, so row j of w1 is held at its previous value")
        if clipped:
            self.owner.warn_once(f"{self.name}.atanh",
                                 f"{self.name}: the atanh argument of eq. (6) reached +-1 (a saturated "
                                 f"hidden neuron); it is clipped to +-{ATANH_MAX!r}")

    def weights(self) -> list:
        """Every weight, ``w2`` then ``w1`` (a row of equal taps once: the same largest value)."""
        if self.uniform:
            return self.w2 + self.rows
        w = list(self.w2)
        for r in self.rows:
            if r.__class__ is float:
                w.append(r)
            else:
                w += r
        return w

    def max_abs_weight(self) -> float:
        """Largest absolute weight of the network."""
        return _max_abs(self.weights())

    def hidden_drift(self) -> float:
        """max_j |S_j(k) - S_j(-1)|: how far the hidden layer moved from its initial outputs."""
        return _max_abs([a - b for a, b in zip(self.S, self.S0)])


class LNT(Core):
    """The LNT controller of [LNT] Fig. 3: NNC and NNE coupled as in eqs. (9)-(13).

    Call :meth:`sample` once per sample k with ``e_C(k-1) = r(k-1) - y(k-1)``
    (0 for the first sample); it returns ``u(k) = u_C(k)``.  After the call
    ``u_C``, ``u_E``, ``e_E`` (= ``u_E - u_C``), ``delta_C`` and ``delta_E``
    are those of sample k.  See the module docstring for the ordering and
    the state at k = -1.
    """

    m = Param(4, "1", "input neurons of each network (taps of the excitation x_N)", low=1, high=64)
    n = Param(4, "1", "hidden neurons of each network", low=1, high=64)
    alpha = Param(1.0, "1", "activation slope alpha in tanh(alpha .), eq. (3)", low=0.0, low_open=True)
    x = Param(0.5, "1", "constant excitation input x_N(k) of both networks (Sec. 5)", low=0.0, low_open=True)
    beta_C = Param(2.8, "1", "NNC learning parameter beta_C > 0 (eq. 17, Theorem 2)", low=0.0, low_open=True)
    beta_E = Param(0.985, "1", "NNE learning parameter, 0 < beta_E < 1 (Theorem 2)",
                   low=0.0, high=1.0, low_open=True, high_open=True)
    w_init = Param(1.0, "1", "initial weights uniform in [-w_init, w_init]", low=0.0, low_open=True)
    seed = Param(1, "1", "random seed of the initial weights", low=0)
    ordering = Param(0, "1", "how the NNC-NNE algebraic loop is broken in one sample", choices=ORDER_CHOICES)
    u_E_max = Param(1e6, "1", "divergence bound of the estimator: |u_E| beyond it is reported once as the NNE "
                    "diverging", low=0.0, low_open=True)

    def __init__(self, **values):
        super().__init__(**values)
        m, n, alpha, x, w_init = self.m, self.n, self.alpha, self.x, self.w_init
        rng = np.random.default_rng(self.seed)
        self.nnc = LyapunovNetwork(m, n, alpha, x, w_init, rng, self, "NNC")
        self.nne = LyapunovNetwork(m, n, alpha, x, w_init, rng, self, "NNE")
        self.sC, self.sE = math.sqrt(self.beta_C), math.sqrt(self.beta_E)
        # state at k = -1
        self.u_C = self.nnc.u
        self.u_E = self.nne.u
        self.u_C0, self.u_E0 = self.u_C, self.u_E
        self.e_E = self.u_E - self.u_C
        self.delta_C = self.delta_E = math.nan
        self.k = -1

    @property
    def initial_outputs(self) -> tuple[float, float]:
        """``(u_C(-1), u_E(-1))``: the outputs of the two networks' initial weights."""
        return self.u_C0, self.u_E0

    def sample(self, e_C_prev: float) -> float:
        """Sample k: both networks learn and output; returns ``u(k) = u_C(k)``."""
        eE_prev = self.e_E
        if self.ordering == 0:
            self.delta_E = self.sE * eE_prev + self.u_C          # d_E(k) = u_C(k-1)
            u_E = self.nne.update(self.delta_E)
            self.delta_C = self.sC * e_C_prev + u_E              # d_C(k) = u_E(k)
            u_C = self.nnc.update(self.delta_C)
        elif self.ordering == 1:
            self.delta_C = self.sC * e_C_prev + self.u_E         # d_C(k) = u_E(k-1)
            u_C = self.nnc.update(self.delta_C)
            self.delta_E = self.sE * eE_prev + u_C               # d_E(k) = u_C(k)
            u_E = self.nne.update(self.delta_E)
        else:
            self.delta_E = self.sE * eE_prev + self.u_C          # d_E(k) = u_C(k-1)
            self.delta_C = self.sC * e_C_prev + self.u_E         # d_C(k) = u_E(k-1)
            u_E = self.nne.update(self.delta_E)
            u_C = self.nnc.update(self.delta_C)
        self.u_C, self.u_E = u_C, u_E
        if not abs(u_E) <= self.u_E_max:
            self.model_diverged("u_E", u_E, "u_E_max", self.u_E_max, "NNE output")
        self.e_E = u_E - u_C                                    # eq. (4) for the NNE, d_E = u_C
        self.k += 1
        return u_C

    def max_abs_weight(self) -> float:
        """Largest absolute weight of the two networks (the ``w_max`` output)."""
        a, b = self.nnc, self.nne
        if a.uniform and b.uniform:
            return _max_abs(a.w2 + a.rows + b.w2 + b.rows)
        return _max_abs(a.weights() + b.weights())

    def hidden_drift(self) -> float:
        """max_j |S_j(k) - S_j(-1)| over both hidden layers (the ``s_drift`` output)."""
        a, b = self.nnc, self.nne
        return _max_abs([x - y for x, y in zip(a.S + b.S, a.S0 + b.S0)])


class LinearAdaptiveFilter(Core):
    """The controller "built with eqs. (9) and (11)" ([LNT] Remark 4.2, Fig. 4b).

    ``u_E(k) = sqrt(beta_E) e_E(k-1) + u_C(.)`` (9) and ``u_C(k) =
    sqrt(beta_C) e_C(k-1) + u_E(.)`` (11), with the same ``ordering`` and the
    same timing as :class:`LNT` (``e_E = u_E - u_C``, ``e_C(k-1) = r(k-1) -
    y(k-1)``); ``u_C0``, ``u_E0`` are the outputs at k = -1.  This is the
    closed form of the LNT networks (Lemma 1), without the networks.
    """

    beta_C = Param(0.65, "1", "NNC learning parameter beta_C > 0", low=0.0, low_open=True)
    beta_E = Param(0.985, "1", "NNE learning parameter, 0 < beta_E < 1",
                   low=0.0, high=1.0, low_open=True, high_open=True)
    ordering = Param(0, "1", "how the eq. (9)-(11) algebraic loop is broken in one sample", choices=ORDER_CHOICES)
    u_C0 = Param(0.0, "1", "u_C at k = -1")
    u_E0 = Param(0.0, "1", "u_E at k = -1")
    u_E_max = Param(1e6, "1", "divergence bound of the estimator: |u_E| beyond it is reported once as the "
                    "estimator (eq. 9) diverging", low=0.0, low_open=True)

    def __init__(self, **values):
        super().__init__(**values)
        self.sC, self.sE = math.sqrt(self.beta_C), math.sqrt(self.beta_E)
        self.u_C, self.u_E = self.u_C0, self.u_E0
        self.e_E = self.u_E - self.u_C
        self.k = -1

    def sample(self, e_C_prev: float) -> float:
        eE_prev = self.e_E
        if self.ordering == 0:
            u_E = self.sE * eE_prev + self.u_C                   # (9) with u_C(k-1)
            u_C = self.sC * e_C_prev + u_E                       # (11) with u_E(k)
        elif self.ordering == 1:
            u_C = self.sC * e_C_prev + self.u_E                  # (11) with u_E(k-1)
            u_E = self.sE * eE_prev + u_C                        # (9) with u_C(k)
        else:
            u_E = self.sE * eE_prev + self.u_C
            u_C = self.sC * e_C_prev + self.u_E
        if not math.isfinite(u_C):
            raise ModelError(f"linear adaptive filter: u became {u_C}; the loop diverged")
        self.u_C, self.u_E = u_C, u_E
        if not abs(u_E) <= self.u_E_max:
            self.model_diverged("u_E", u_E, "u_E_max", self.u_E_max, "estimator output, eq. 9")
        self.e_E = u_E - u_C
        self.k += 1
        return u_C
