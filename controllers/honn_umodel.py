"""HONN plant model, its U-model regrouping and the Newton-Raphson inverse in IMC [SB11].

[SB11] M. Shafiq, N.R. Butt, "Utilizing higher-order neural networks in U-model based
controllers for stable nonlinear plants", IJCAS 9(3) (2011) 489-496.

Three pieces, each usable alone, and the controller that combines them:

:class:`HONN`
    The higher-order neural network of eqs. (1)-(2) with the correlation terms
    (6)-(8): ``z = w_0 + sum_i w_i x_i + sum_{i1<=i2} w_{i1 i2} x_i1 x_i2 + ...`` up to
    order N, ``y_M = phi(z)`` with the linear activation ``phi(z) = z`` (the premise of
    the U-model conversion, Sec. 3.1: "Consider phi(z) = z").  One weight per
    multiset ``{i1 <= ... <= ij}``, ``j = 0..N``: C(n + N, N) weights (20 for n = N = 3,
    the 20 terms of eq. (18)).  Learning by the steepest-descent rules (4)-(5) on
    ``E = (y - y_M)^2 / 2`` (eq. 3): ``w <- w + eta (y - y_M) phi'(z) v`` with
    ``phi' = 1``.

:meth:`HONN.regroup`
    The U-model coefficients ``alpha_j`` of eqs. (13)-(16): the HONN output written
    as a polynomial ``y_M = sum_j alpha_j u^j`` in its first input ``x_1 = u``
    (``u(t-1)`` in the paper).  Derived for any N and n from the terms, not written
    out for N = 3: a term ``w_S prod_{i in S} x_i`` in which index 1 occurs m times
    contributes ``w_S prod_{i in S, i != 1} x_i`` to ``alpha_m``.  For N = 3 and
    x = [u(t-1), u(t-2), u(t-3)] this is eq. (20); the printed eq. (20) shifts the
    weight indices (it writes ``alpha_1 = w_0 + ...``, ``alpha_2 = w_1 + ...``,
    ``alpha_3 = w_111``), which the dump or the typesetting garbled; the regrouping
    here is checked against the HONN output to 1e-12 in the tests.

:func:`newton_umodel`
    The root of ``sum_j alpha_j u^j = U`` by Newton-Raphson, eq. (17)/(12), with the
    safeguards of Sec. 3.3: a step ``delta`` "in the direction of the solution" when
    the derivative vanishes (eqs. 21-22), the damping ``0 < mu < 1`` (eq. 24), a
    bounded number of iterations, and an odd order so that a real root exists
    (eq. 23 discussion).  Reading of "in the direction of the solution": the one of
    ``u +- delta`` with the smaller ``|residual|``.  The iterate is projected onto
    the input range ``[u_min, u_max]`` (the actuator range): see the function.

:class:`HONNUModelIMC`
    The IMC of Figs. 1 and 3, one sample at a time (timing below).

Timing (the U-model's assumption, and the loop's)
-------------------------------------------------
The HONN input vector is ``x(t) = [u(t-d), ..., u(t-d-n_u+1), y(t-d), ..., y(t-d-n_y+1)]``
with the delay ``d = 1`` of the paper (``x = [u(t-1), u(t-2), u(t-3)]`` for
``n_u = 3, n_y = 0``).  At sample k the controller reads ``r_k`` and ``y_k``, and

1. ``y_M(k) = w_{k-1} . v(x_k)``, the model output for the sample just read (it was
   the controller's ``y_M`` output after step k-1), and ``eps_k = y_k - y_M(k)``
   (Fig. 1, the mismatch; the identification error of Figs. 4 and 7);
2. learns: ``w_k = w_{k-1} + eta eps_k v(x_k)`` (eqs. 4-5);
3. ``U_k = r_k - eps_k`` (eq. 28);
4. regroups ``w_k`` with the known part of ``x_{k+d}`` into ``alpha_j`` and solves
   ``sum_j alpha_j u_k^j = U_k`` for ``u_k`` (eq. 17), so that the model output at
   ``t_{k+d}`` is ``U_k``;
5. applies ``u_k`` over ``[t_k, t_{k+1})`` and publishes ``y_M(k+1) = w_k . v(x_{k+1})``.

This is right only if the plant's output really responds to ``u_k`` first at
``t_{k+d}``.  A discrete plant ``y(t+1) = f(..., u(t))`` stepped after the controller
in the same sample (Gauss-Seidel, controller first) gives exactly ``d = 1``.  A
master that adds a sample on the connection (Jacobi) makes the true delay 2: the
plant output then does not depend on ``u(t-1)`` at all, the coefficients of the
polynomial in ``u(t-1)`` learn towards zero and the inverse is meaningless (the
tests show the collapse, and that ``delay = 2`` restores the scheme under Jacobi).

Input limit
-----------
``u`` is kept in ``[u_min, u_max]`` (the actuator range).  When the root of the
U-model polynomial lies outside, the projected iteration stops at the limit the
Newton step points beyond, and that limit is applied: the controller saturates,
reports it once (``warn_once``), counts it, and flags it (``limited``).  The model
is fed the applied (limited) input, so ``eps`` stays the true plant-model mismatch
(IMC has no integrator to wind up).  When no root exists anywhere (possible only
for an even order, or ``alpha_N = 0``) the iteration ends after ``max_iter``
iterations on the best iterate found (smallest ``|residual|``), flagged
``converged = False``.

Signal scaling (assumption)
---------------------------
The paper gives step size 0.3 and weights U(0, 1) but no scaling.  The plain
gradient rule is stable only while ``eta |v|^2 < 2``; with volts up to 220 V and
cubic terms (the DC motor) it diverges at the first sample.  So the HONN works on
``u / u_scale`` and ``y / y_scale`` (defaults 1: the paper's rule as printed); the
Newton-Raphson iteration runs in the scaled input and all published signals
(``u``, ``y_M``, ``eps``, ``U``) are in plant units.  The ``alpha_j`` are published in
scaled units (``y_M / y_scale = sum_j alpha_j (u / u_scale)^j``).
"""
from __future__ import annotations

import math
from itertools import combinations_with_replacement
from math import isfinite

import numpy as np

from aicosim.core import Core, ModelError, Param

#: Highest HONN order of the U-model controller (its FMU has outputs alpha0..alpha7).
MAX_ORDER = 7

__all__ = ["HONN", "honn_terms", "newton_umodel", "NewtonResult", "HONNUModelIMC"]


def honn_terms(n: int, order: int) -> np.ndarray:
    """Exponent matrix of the HONN terms, eqs. (2), (6)-(8).

    Row s gives the exponents ``(e_1, ..., e_n)`` of the monomial
    ``x_1^e_1 ... x_n^e_n`` of term s: first the bias ``w_0`` (all zeros), then the
    multisets ``i1 <= ... <= ij`` of order ``j = 1..N`` in lexicographic order (the
    order of eq. (18)).  C(n + N, N) rows.
    """
    rows = []
    for j in range(order + 1):
        for combo in combinations_with_replacement(range(n), j):
            e = [0] * n
            for i in combo:
                e[i] += 1
            rows.append(e)
    return np.array(rows, dtype=np.int64).reshape(len(rows), n)


class HONN(Core):
    """Higher-order neural network with linear activation, eqs. (1)-(8) of [SB11].

    Parameters
    ----------
    n : number of neural inputs (the length of x)
    order : network order N
    eta : step size of the gradient rules (4)-(5) (0.3 in the paper)
    seed : seed of the initial weights, drawn uniformly in ``[w_low, w_high]``
        ((0, 1) in the paper, Sec. 4.1)

    Evaluation (the cost of a sample): an input ``x_i`` enters as its *power row*
    ``[x_i^0, ..., x_i^N]`` (:meth:`power_row`, numpy's power, once per new input value: the
    U-model controller keeps the rows of its input histories); a term of eqs. (6)-(8) is the
    product of its factors ``x_i^e_i`` in the order of i, written out once per ``(n, N)``
    (:func:`_term_code`).  The products, sums and powers are those of a vectorised
    ``prod(x[None, :] ** E, axis=1)`` in its order (``tests/test_honn_cores.py`` checks equality);
    the weighted sums ``w . v`` stay numpy's dot.
    """

    def __init__(self, n: int, order: int, eta: float = 0.3, seed: int = 1,
                 w_low: float = 0.0, w_high: float = 1.0):
        super().__init__()
        if n < 1 or order < 1:
            raise ValueError("a HONN needs n >= 1 inputs and order N >= 1")
        self.n, self.order, self.eta = int(n), int(order), float(eta)
        self.E = honn_terms(self.n, self.order)              # (n_terms, n)
        self.m = self.E[:, 0].copy()                         # power of x_1 in each term
        rng = np.random.default_rng(seed)
        self.w = rng.uniform(w_low, w_high, size=len(self.E))
        self.last_gain = 0.0
        self._exponents = np.arange(self.order + 1, dtype=float)
        self._kernels = _term_code(self.n, self.order)

    def __getstate__(self):
        state = self.__dict__.copy()
        del state["_kernels"]                   # compiled functions: found again, not pickled
        return state

    def __setstate__(self, state):
        self.__dict__.update(state)
        self._kernels = _term_code(self.n, self.order)

    @property
    def n_terms(self) -> int:
        return len(self.E)

    def power_row(self, x: float) -> list:
        """``[x^0, x^1, ..., x^N]`` by numpy's power (bit for bit what the vectorised form uses)."""
        return np.power(x, self._exponents).tolist()

    def feature_list(self, rows) -> list:
        """The correlation terms v of eqs. (6)-(8) (``v_0 = 1``, the bias) from the power rows of x."""
        return self._kernels[0](*rows)

    def power_rows(self, x) -> list:
        """The power rows of every element of x (one numpy call: the same numbers as :meth:`power_row`)."""
        return (np.asarray(x, dtype=float)[:, None] ** self._exponents).tolist()

    def features(self, x) -> np.ndarray:
        """The correlation terms v of eqs. (6)-(8) (with v_0 = 1 for the bias)."""
        return np.array(self.feature_list(self.power_rows(x)))

    def output(self, x) -> float:
        """``y_M = phi(z) = z``, eqs. (1)-(2)."""
        return float(self.w.dot(self.features(x)))

    def learn(self, x, y: float) -> float:
        """One step of eqs. (4)-(5) on the pair (x, y); returns the a-priori error ``y - y_M``."""
        v = self.features(x)
        return self.learn_features(v, float(self.w.dot(v)), y)

    def learn_features(self, v: np.ndarray, z: float, y: float) -> float:
        """:meth:`learn` given the features ``v`` of x and the a-priori output ``z = w . v``."""
        e = float(y) - z
        self.w = self.w + self.eta * e * v          # phi'(z) = 1 for phi(z) = z
        self.last_gain = self.eta * float(v.dot(v))  # the rule contracts the error only if < 2
        return e

    def alpha_list(self, w: list, rows) -> list:
        """U-model coefficients ``alpha_0..alpha_N`` (:meth:`regroup`) from the weights as a list and the
        power rows of x (the first row is not used)."""
        return self._kernels[1](w, *rows)

    def regroup(self, x_rest) -> np.ndarray:
        """U-model coefficients ``alpha_0..alpha_N`` in ``x_1``, eqs. (13)-(16), (19)-(20).

        ``x_rest`` is the input vector whose first element is ignored (it is the
        unknown ``u``).  ``output(x) == sum_j alpha_j(x) x[0]**j`` for every x.
        """
        return np.array(self.alpha_list(self.w.tolist(), self.power_rows(x_rest)))


_TERM_CODE: dict = {}


def _term_code(n: int, order: int):
    """The terms of eqs. (6)-(8) and the coefficients of eqs. (13)-(16), written out for ``(n, N)``.

    Two functions, compiled once per ``(n, N)`` (kept here; a HONN pickles without them) from
    the exponent matrix of :func:`honn_terms`; ``P0, P1, ...`` are the power
    rows of ``x_1, x_2, ...``:

    * ``features(P0, ..., P{n-1})``: the list of terms, term s = the product of its factors
      ``P{i}[e_i]`` (``e_i > 0``) in the order of i (``P0[1]*P1[1]*P2[1]`` for ``x_1 x_2 x_3``;
      a skipped factor ``x_i^0 = 1`` is exact);
    * ``alpha(w, P0, ..., P{n-1})``: ``alpha_j = 0.0 + w_s * rest_s + ...`` over the terms s with
      ``x_1`` to the power j, in the order of s, where ``rest_s`` is the product of the factors
      of term s other than ``x_1`` (eqs. 13-16: the term ``w_S prod x_i`` with m factors ``x_1``
      adds ``w_S prod_{i != 1} x_i`` to ``alpha_m``).
    """
    key = (n, order)
    code = _TERM_CODE.get(key)
    if code is None:
        E = honn_terms(n, order).tolist()

        def product(factors):
            return "*".join(f"P{i}[{e}]" for i, e in factors) or "1.0"

        terms = [product([(i, e) for i, e in enumerate(row) if e]) for row in E]
        sums = [["0.0"] for _ in range(order + 1)]
        for s, row in enumerate(E):
            rest = [(i, e) for i, e in enumerate(row) if e and i]
            sums[row[0]].append(f"w[{s}]*({product(rest)})" if rest else f"w[{s}]")
        args = ", ".join(f"P{i}" for i in range(n))
        src = (f"def features({args}):\n    return [{', '.join(terms)}]\n"
               f"def alpha(w, {args}):\n    return [{', '.join(' + '.join(t) for t in sums)}]\n")
        scope: dict = {}
        exec(compile(src, f"<HONN terms n={n} N={order}>", "exec"), scope)
        code = _TERM_CODE[key] = (scope["features"], scope["alpha"])
    return code


class NewtonResult:
    """Outcome of :func:`newton_umodel`."""

    __slots__ = ("u", "residual", "iterations", "converged", "limited", "flat_steps")

    def __init__(self, u, residual, iterations, converged, limited, flat_steps):
        self.u, self.residual, self.iterations = u, residual, iterations
        self.converged, self.limited, self.flat_steps = converged, limited, flat_steps

    def __repr__(self):
        return (f"NewtonResult(u={self.u!r}, residual={self.residual:.3g}, iterations={self.iterations}, "
                f"converged={self.converged}, limited={self.limited}, flat_steps={self.flat_steps})")


def _poly(alpha, u):
    """Residual polynomial value and derivative by Horner (alpha_0 first)."""
    p = 0.0
    dp = 0.0
    for a in reversed(alpha):
        dp = dp * u + p
        p = p * u + a
    return p, dp


def newton_umodel(alpha, U: float, u0: float, *, mu: float = 0.8, delta: float = 1e-3,
                  deriv_tol: float = 1e-9, tol: float = 1e-10, max_iter: int = 50,
                  u_min: float = -math.inf, u_max: float = math.inf) -> NewtonResult:
    """Solve ``sum_j alpha_j u^j = U`` for u by safeguarded Newton-Raphson, [SB11] Sec. 3.3.

    Iteration (start ``u0``, the previous control: the root nearest to it is found,
    which keeps u smooth):

    * converged when ``|g(u)| <= tol``, ``g(u) = sum_j alpha_j u^j - U``;
    * eqs. (21)-(22): if ``|g'(u)| < deriv_tol`` (an extremum of the polynomial),
      ``u <- u +- delta``, the sign that gives the smaller ``|g|``;
    * eq. (24): otherwise ``u <- u - mu g(u)/g'(u)``, ``0 < mu <= 1`` (``mu = 1`` is the
      undamped eq. (17));
    * the iterate is projected onto ``[u_min, u_max]``; if it sits on a limit and the
      next step points further out, the iteration stops there (``limited``): the
      root is beyond the actuator range and the limit is the answer;
    * at most ``max_iter`` iterations; if none converged, the iterate with the
      smallest ``|g|`` is returned (``converged = False``).

    ``residual`` is ``g`` at the returned u.

    Cycles (cost only, the result is that of all ``max_iter`` iterations): the next iterate
    is a function of the iterate alone, so once an iterate repeats an earlier one, the
    iteration only revisits iterates already evaluated (none converged, was pinned or
    improves on the best) until ``max_iter``, and it ends there at once.  Two repeats are
    recognised: a fixed point (a Newton step below the rounding of u, with ``|g|`` still above
    ``tol``: coefficients so large that ``tol`` is below their rounding) and a projection onto
    a limit that was an iterate before.  A diverged model (``robot_uimc_load``) ends that way
    in most of its samples.  Taken only while no flat step (eq. 21) occurred, whose count
    would go on growing.
    """
    alpha = [float(a) for a in alpha]
    alpha[0] -= float(U)
    u = min(max(float(u0), u_min), u_max)
    best_u, best_g, best_abs = u, math.inf, math.inf
    flat = 0
    limits_visited = [u] if u == u_min or u == u_max else []
    coeffs = alpha[::-1]                              # Horner order, as in _poly
    cubic = len(coeffs) == 4
    if cubic:
        a3, a2, a1, a0 = coeffs
    for it in range(max_iter + 1):
        if cubic:                                     # N = 3 (the paper's): the loop below written out
            z = 0.0 * u                               # (its first pass: dg = 0*u + 0, so dg*u is 0*u again)
            g = z + a3
            dg = z + g
            g = g * u + a2
            dg = dg * u + g
            g = g * u + a1
            dg = dg * u + g
            g = g * u + a0
        else:
            g = dg = 0.0                              # _poly(alpha, u), inlined: the same operations
            for a in coeffs:
                dg = dg * u + g
                g = g * u + a
        if not isfinite(g):
            raise ModelError(f"Newton-Raphson: the U-model polynomial is {g} at u = {u!r} "
                             f"(coefficients {alpha}): the HONN weights have diverged")
        ag = abs(g)
        if ag < best_abs:
            best_u, best_g, best_abs = u, g, ag
        if ag <= tol:
            return NewtonResult(u, g, it, True, False, flat)
        if it == max_iter:
            break
        if abs(dg) < deriv_tol:                       # eqs. (21)-(22)
            flat += 1
            up = min(u + delta, u_max)
            dn = max(u - delta, u_min)
            u_new = up if abs(_poly(alpha, up)[0]) <= abs(_poly(alpha, dn)[0]) else dn
        else:                                         # eq. (24)
            u_new = u - mu * g / dg
            if u_new == u and not flat:               # a fixed point (docstring): the end is known
                return NewtonResult(best_u, best_g, max_iter, False, False, flat)
        if u_new > u_max or u_new < u_min:
            lim = u_max if u_new > u_max else u_min
            if u == lim:                              # pinned: the root is beyond the range
                return NewtonResult(u, g, it + 1, False, True, flat)
            if lim in limits_visited and not flat:    # a cycle (docstring): the end is known
                return NewtonResult(best_u, best_g, max_iter, False, False, flat)
            limits_visited.append(lim)
            u_new = lim
        u = u_new
    return NewtonResult(best_u, best_g, max_iter, False, False, flat)


class HONNUModelIMC(Core):
    """Adaptive IMC with a HONN plant model and its U-model inverse, Figs. 1 and 3 of [SB11].

    See the module docstring for the timing (``d``), the input limit and the
    scaling.  ``step(r, y)`` is one controller sample: it returns ``u_k`` and
    leaves ``eps``, ``U``, ``y_M`` (model output at the next sample), ``alpha`` and
    the Newton-Raphson outcome on the object.

    Parameters (declared below): the HONN order N (odd in the paper: an odd-order polynomial
    has a real root); n_u, n_y past inputs and outputs in x (3 and 0 in the paper); delay d, the
    lag of the first input, ``x_1 = u(t-d)`` (1 in the paper); eta, seed, w_low, w_high:
    learning, see :class:`HONN`; u_scale, y_scale: signal scaling of the HONN (assumption,
    module docstring); u_min, u_max: input limits (plant units); u_start, y_start: past inputs
    and outputs before the start; mu, delta, deriv_tol, tol, max_iter: Newton-Raphson, see
    :func:`newton_umodel` (tol in scaled output units); y_M_max, w_max: divergence bounds of the
    model output and the weights (a warning, once, when one is left: a model output of 1e41 is
    not a model; ``docs/models.md#divergence-bounds-of-internal-models``).
    """

    order = Param(3, "1", "HONN order N (odd: a real root exists)", low=1, high=MAX_ORDER)
    n_u = Param(3, "1", "number of past inputs u(t-d)..u(t-d-n_u+1) in x", low=1, high=20)
    n_y = Param(0, "1", "number of past outputs y(t-d)..y(t-d-n_y+1) in x", low=0, high=20)
    delay = Param(1, "1", "d: samples from u to its first effect on y (x_1 = u(t-d))", low=1, high=50)
    eta = Param(0.3, "1", "step size of the gradient rules (4)-(5)", low=0.0, low_open=True)
    seed = Param(1, "1", "seed of the initial weights", low=0)
    w_low = Param(0.0, "1", "initial weights uniform in [w_low, w_high]")
    w_high = Param(1.0, "1", "initial weights uniform in [w_low, w_high]")
    u_scale = Param(1.0, "1", "the HONN sees u/u_scale", low=0.0, low_open=True)
    y_scale = Param(1.0, "1", "the HONN models y/y_scale", low=0.0, low_open=True)
    u_min = Param(-10.0, "1", "input limit, lower (actuator range)")
    u_max = Param(10.0, "1", "input limit, upper (actuator range)")
    u_start = Param(0.0, "1", "past inputs before the start (clipped to the limits)")
    y_start = Param(0.0, "1", "past outputs before the start (n_y > 0)")
    mu = Param(0.8, "1", "Newton-Raphson damping, eq. (24) (1: undamped eq. 17)", low=0.0, low_open=True, high=1.0)
    delta = Param(1e-3, "1", "step when the derivative vanishes, eq. (21) (scaled u)", low=0.0, low_open=True)
    deriv_tol = Param(1e-9, "1", "|derivative| below which eq. (21) applies", low=0.0, low_open=True)
    tol = Param(1e-10, "1", "Newton-Raphson tolerance on the residual (scaled y)", low=0.0, low_open=True)
    max_iter = Param(50, "1", "Newton-Raphson iteration limit", low=1, high=10000)
    y_M_max = Param(1e6, "1", "divergence bound of the model output: |y_M| beyond it (plant units) is reported "
                    "once as the internal model diverging", low=0.0, low_open=True)
    w_max = Param(1e6, "1", "divergence bound of the HONN weights: max |w_i| beyond it is reported once as the "
                  "internal model diverging", low=0.0, low_open=True)

    def __init__(self, **values):
        super().__init__(**values)
        order, u_min, u_max, u_start, y_start = self.order, self.u_min, self.u_max, self.u_start, self.y_start
        self.d = self.delay
        self.honn = HONN(self.n_u + self.n_y, order, self.eta, self.seed, self.w_low, self.w_high)
        self.lo, self.hi = u_min / self.u_scale, u_max / self.u_scale
        # histories, newest first, scaled: uh[j] = u(k-1-j) before step k; yh[j] = y(k-1-j);
        # uph, yph: the HONN's power rows of the same values (a value's powers are computed once)
        honn = self.honn
        us = min(max(u_start / self.u_scale, self.lo), self.hi)
        self.uh = [us] * (self.d + self.n_u - 1)
        self.yh = [y_start / self.y_scale] * (self.d + self.n_y - 1)
        self.uph = [honn.power_row(us)] * len(self.uh)
        self.yph = [honn.power_row(self.yh[0])] * len(self.yh) if self.n_y else []
        if order % 2 == 0:
            self.warn(f"HONN order {order} is even: the U-model polynomial may have no real root "
                      "([SB11] Sec. 3.3 asks for an odd order)")
        self.u = min(max(us * self.u_scale, self.u_min), self.u_max)
        self.eps = 0.0
        self.U = 0.0
        self.result: NewtonResult | None = None
        # before the first step: the model output for the first sample read, t_0
        rows = self._rows_now()
        self.alpha = honn.alpha_list(honn.w.tolist(), rows)
        self._v = np.array(honn.feature_list(rows))   # features of x_k and y_M(k) / y_scale = w_{k-1} . v,
        self._z = float(honn.w.dot(self._v))          # kept from step k-1 for the learning at step k
        self.y_M = self._z * self.y_scale

    # Input vectors, from the histories (newest first, scaled): before step k, uh[j] = u(k-1-j) and
    # yh[j] = y(k-1-j); inside step k, after the output shift, yh[j] = y(k-j).  The HONN takes each
    # vector as the power rows of its elements (uph, yph).
    def _rows_now(self) -> list:
        """x_k = [u(k-d-i)..., y(k-d-i)...], the input vector of the sample k just read (before step k)."""
        d = self.d
        return self.uph[d - 1:d - 1 + self.n_u] + self.yph[d - 1:d - 1 + self.n_y]

    def _rows_next(self, row_k: list) -> list:
        """x_{k+1} given the row of u_k (inside step k, after the output shift): the vector of the published y_M."""
        d = self.d
        u_all = [row_k] + self.uph                  # u_all[j] = u(k-j)
        return u_all[d - 1:d - 1 + self.n_u] + self.yph[d - 1:d - 1 + self.n_y]

    def _rows_ahead(self) -> list:
        """x_{k+d} = [u_k, u_{k-1}, ..., y_k, y_{k-1}, ...] without u_k (the unknown: its row is not read)."""
        return [None] + self.uph[:self.n_u - 1] + self.yph[:self.n_y]

    def model_output(self, x) -> float:
        """HONN output in plant units for a scaled input vector."""
        return self.honn.output(x) * self.y_scale

    def step(self, r: float, y: float) -> float:
        honn, y_scale = self.honn, self.y_scale
        ys = float(y) / y_scale
        # 1.-2. eps and learning (eqs. 4-5) on x_k, whose features and model output w_{k-1} . v(x_k) the
        # previous step left (the published y_M); the HONN returns the a-priori error in scaled units
        e = honn.learn_features(self._v, self._z, ys)
        w = honn.w.tolist()
        # e finite means w_{k-1} . v was, so every w_{k-1} and v was finite and no new weight is NaN:
        # the largest |w| is non-finite exactly when a weight is
        w_big = max(max(w), -min(w))
        if not isfinite(e) or not isfinite(w_big):
            raise ModelError("HONN weights diverged (eta |v|^2 too large: scale u and y, "
                             "parameters u_scale / y_scale)")
        if not w_big <= self.w_max:
            self.model_diverged("w", w_big, "w_max", self.w_max, "largest |HONN weight|")
        if honn.last_gain >= 2.0:
            self.warn_once("rate", lambda: f"eta |v|^2 = {honn.last_gain:.3g} >= 2: the gradient rule (4)-(5) "
                                           "amplifies the error at this sample (scale u and y: u_scale, y_scale)")
        self.eps = e * y_scale
        # 3. U = r - eps (eq. 28)
        self.U = float(r) - self.eps
        # 4. shift the output history (y_k is now known), regroup, solve (eq. 17)
        if self.yh:
            self.yh = [ys] + self.yh[:-1]
            if self.n_y:
                self.yph = [honn.power_row(ys)] + self.yph[:-1]
        self.alpha = honn.alpha_list(w, self._rows_ahead())
        res = newton_umodel(self.alpha, self.U / y_scale, self.uh[0],   # warm start: u_{k-1}
                            mu=self.mu, delta=self.delta, deriv_tol=self.deriv_tol, tol=self.tol,
                            max_iter=self.max_iter, u_min=self.lo, u_max=self.hi)
        self.result = res
        if res.limited:
            self.warn_once("limited", lambda: f"the U-model root left the input range [{self.lo * self.u_scale:g}, "
                                              f"{self.hi * self.u_scale:g}]: the limit is applied")
        elif not res.converged:
            self.warn_once("no_root", lambda: f"Newton-Raphson did not converge in {self.max_iter} iterations "
                                              f"(|residual| = {abs(res.residual):.3g}): best iterate applied")
        if res.flat_steps:
            self.counts["flat_derivative"] = self.counts.get("flat_derivative", 0) + res.flat_steps
        u_k = res.u
        # 5. model output for t_{k+1} (= U_k for d = 1 when converged), then shift the input history
        row_k = honn.power_row(u_k)
        self._v = np.array(honn.feature_list(self._rows_next(row_k)))
        self._z = float(honn.w.dot(self._v))
        self.y_M = self._z * y_scale
        if not abs(self.y_M) <= self.y_M_max:
            self.model_diverged("y_M", self.y_M, "y_M_max", self.y_M_max, "HONN model output")
        self.uh = [u_k] + self.uh[:-1]
        self.uph = [row_k] + self.uph[:-1]
        # (in plant units the limits hold exactly, not only up to the rounding of the scaling)
        self.u = min(max(u_k * self.u_scale, self.u_min), self.u_max)
        return self.u
