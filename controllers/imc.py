"""Adaptive internal model control with an adaptive FIR inverse ([S05], cores, no FMI).

[S05] M. Shafiq, "Internal model control structure using adaptive inverse control
strategy", ISA Transactions 44 (2005) 353-362 (plant readings in ``docs/models.md#arma-simulation-plant`` and the sections after it).

The scheme of [S05] Fig. 2, one sample ``k`` at a time:

* **Internal model** ([S05] eq. 1): the ARMA model
  ``A(q) yhat(k) = B(q) u(k-d)`` with ``A(q) = 1 + a_1 q^-1 + ... + a_n q^-n`` and
  ``B(q) = b_0 + b_1 q^-1 + ... + b_m q^-m``.  It runs in parallel with the plant,
  driven by the control only (an IMC internal model, not a one-step predictor):
  ``yhat(k) = -sum_i a_i yhat(k-i) + sum_j b_j u(k-d-j)`` with the current estimates.
* **Identification** ([S05] Appendix A, eqs. A1-A4): the estimates
  ``alpha = [a_1..a_n, b_0..b_m]`` come from robust recursive least squares on the
  filtered signals ``F(q) u_f = D(q) u``, ``F(q) y_f = D(q) y`` (see :class:`RobustRLS`).
* **Approximate inverse** ([S05] Appendix B, eq. B1): an FIR filter
  ``Q(q) = q_0 + q_1 q^-1 + ... + q_p q^-p`` trained by NLMS so that
  ``y_1(k) = W^T phi(k)``, ``phi(k) = [y(k), ..., y(k-p)]``, tracks ``u(k-L)``
  (see :class:`NLMSInverse`).
* **Control** ([S05] Sec. 3): ``u(k) = Q(q) [r(k) - y(k) + yhat(k)]``, so that
  ``y(k) ~ r(k-L)`` (the closed loop is approximately a pure delay of L samples).
* **Stability watch** ([S05] Sec. 4, eqs. 6-7): the closed-loop characteristic
  polynomial ``D(z) = A(z) Ahat(z) + z^-d Q(z) [Ahat(z) B(z) - A(z) Bhat(z)]``
  needs the true ``A``, ``B``; :func:`closed_loop_polynomial` computes it when they
  are given (simulation), :func:`condition7_margin` evaluates eq. (7) on the unit
  circle.

Readings of the garbled text (the dump drops Greek letters and minus signs):

* Appendix A prints ``alpha(k) = alpha(k-1) - Gamma(k-1) X_f E_f / (1 + X_f^T Gamma(k-1) X_f)``,
  ``E_f = alpha^T(k-1) X_f - y_f``, ``Gamma(k) = (1/.)[Gamma(k-1) - Psi(k)]``,
  ``Psi = Gamma X_f X_f^T Gamma / (. + X_f^T Gamma X_f)``, ``Gamma(0) = delta I``,
  "where 0 < . <= 1 and 0 < . < 2".  We read the first lost letter as the
  forgetting factor ``lambda`` (in both places of the covariance update: the
  exponentially weighted RLS of Goodwin and Sin) and the second as a gain
  ``mu`` in ``(0, 2)`` multiplying the parameter step (the normalised-gain RLS
  of the same book); ``lambda = mu = 1`` is ordinary RLS.  The parameter
  step keeps the printed denominator ``1 + X^T Gamma X``.
* "Robust" is read as what keeps RLS alive in a long run with forgetting and
  poor excitation: the covariance is kept symmetric, its trace is bounded by
  ``cov_max`` (scaled down when it exceeds it), and optionally reset to
  ``delta I`` every ``reset_every`` samples.
* Appendix B: ``W(k) = W(k-1) + mu phi(k) eps(k) / (epsilon + phi^T(k) phi(k))``,
  ``eps(k) = u(k-L) - y_1(k)``, ``0 < mu < 1``, ``epsilon > 0``.  The inverse
  is trained on the plant output ``y`` as printed; ``inverse_input = 1``
  trains it on ``yhat`` instead (the criterion of Sec. 3, ``||z^-L - Phat_1 Q||``,
  is stated for the model).
* ``y_1(k)`` uses ``W(k-1)`` (the a-priori error of NLMS); the control at ``k``
  uses the updated ``W(k)``.
* The control is clipped to ``[u_min, u_max]`` (the actuator range), and the
  clipped value is what enters the internal model, the RLS regressor and the
  NLMS target: the model must see the input the plant really got.
"""
from __future__ import annotations

import math
from functools import partial
from operator import mul

import numpy as np

from aicosim.core import Core, ModelError, Param

__all__ = ["DisturbanceFilter", "RobustRLS", "NLMSInverse", "AdaptiveIMC", "random_initial_estimates",
           "closed_loop_polynomial", "max_root_modulus", "condition7_margin", "N_MAX", "M_MAX", "P_MAX"]

N_MAX = 4       # largest order n of A(q)
M_MAX = 4       # largest order m of B(q)
P_MAX = 30      # largest order p of the FIR inverse Q(q)


def _plain_sum_of_products(x, y) -> float:
    """``sum_i x_i y_i`` in index order, each product rounded, then each sum: the C loop
    ``dot += y[i] * x[i]`` of OpenBLAS's ``ddot`` below its SIMD kernel (for fewer than 16 elements,
    what ``ndarray.dot`` of two float vectors computes)."""
    s = 0.0
    for a, b in zip(x, y):
        s += a * b
    return s


def _plain_sum(x) -> float:
    """``sum_i x_i`` in index order (numpy's sum of fewer than 8 numbers)."""
    s = 0.0
    for a in x:
        s += a
    return s


if sum([1e16, 1.0, -1e16], 0.0) == 0.0:      # Python < 3.12: sum() of floats adds in order, in C
    def _dot(x, y) -> float:
        return sum(map(mul, x, y), 0.0)

    def _sum(x) -> float:
        return sum(x, 0.0)

    _dot.__doc__, _sum.__doc__ = _plain_sum_of_products.__doc__, _plain_sum.__doc__
else:                                         # 3.12 compensates sum(): the loops, slower, same numbers
    _dot, _sum = _plain_sum_of_products, _plain_sum

#: below this many elements ``ndarray.dot`` (OpenBLAS ``ddot``) is :func:`_dot` (a plain sum in order)
SHORT_DOT = 16


def _blas_dot(x, y) -> float:
    """``ndarray.dot`` of ``x`` and ``y`` as float arrays (OpenBLAS ``ddot``, for 16 elements or more)."""
    return float(np.dot(x, y))


def dot_for(n: int):
    """The dot product of two lists of ``n`` floats that is numpy's to the bit: :func:`_dot` below
    :data:`SHORT_DOT` elements, else :func:`_blas_dot`."""
    return _dot if n < SHORT_DOT else _blas_dot


class DisturbanceFilter:
    """``F(q) x_f(k) = D(q) x(k)`` ([S05] eqs. A1-A2), direct form, one sample at a time.

    ``D = [d_0, ..., d_nd]``; ``F = [1, f_1, ..., f_nf]`` (monic; its roots, in
    ``z``, must lie inside the unit circle: the paper's "Hurwitz" for a
    discrete filter).  ``D = F = [1]`` is the identity.

    Cost (issue 18): the FMU's filter has at most 3 and 2 coefficients, so the delay lines are
    lists and the sums :func:`dot_for` theirs (numpy's ``ddot`` of so few elements, to the bit).
    """

    def __init__(self, D, F):
        D, F = np.asarray(D, dtype=float), np.asarray(F, dtype=float)
        if F[0] != 1.0:
            raise ModelError(f"disturbance filter F must be monic, got f_0 = {F[0]}")
        self.identity = D.size == 1 and F.size == 1 and D[0] == 1.0
        self.D = D.tolist()
        self.F1 = F[1:].tolist()                # f_1, ..., f_nf
        self.x = [0.0] * len(self.D)            # x(k), x(k-1), ...
        self.xf = [0.0] * len(self.F1)          # x_f(k-1), x_f(k-2), ...
        self.dot_D, self.dot_F = dot_for(len(self.D)), dot_for(len(self.F1))

    def __call__(self, value: float) -> float:
        if self.identity:
            return value
        x = self.x
        x.insert(0, value)
        x.pop()
        out = self.dot_D(self.D, x)
        xf = self.xf
        if xf:
            out -= self.dot_F(self.F1, xf)
            xf.insert(0, out)
            xf.pop()
        return out


class RobustRLS(Core):
    """Robust recursive least squares for ``A(q) y(k) = B(q) u(k-d)`` ([S05] Appendix A).

    Regressor ([S05] eq. A3) ``X_f(k) = [-y_f(k-1) .. -y_f(k-n), u_f(k-d) .. u_f(k-d-m)]``;
    parameters ``alpha = [a_1 .. a_n, b_0 .. b_m]``.  Update ([S05] eq. A4, read
    as stated in the module docstring)::

        E_f(k)     = alpha(k-1)^T X_f(k) - y_f(k)
        alpha(k)   = alpha(k-1) - mu Gamma(k-1) X_f E_f / (1 + X_f^T Gamma(k-1) X_f)
        Gamma(k)   = (1/lambda) [Gamma(k-1) - Gamma X_f X_f^T Gamma / (lambda + X_f^T Gamma X_f)]

    followed by the robustness guards: symmetrisation, ``trace(Gamma) <= cov_max``,
    and a reset to ``delta I`` every ``reset_every`` samples (0: never).

    ``alpha`` is a list of floats (a new one at every update), ``Gamma`` a numpy matrix.
    """

    def __init__(self, n: int, m: int, d: int, lam: float = 1.0, mu: float = 1.0, delta: float = 100.0,
                 cov_max: float = 1e4, reset_every: int = 0, filter_D=(1.0,), filter_F=(1.0,),
                 alpha0=None):
        super().__init__()
        if n < 0 or m < 0 or d < 1:
            raise ModelError(f"RLS orders must be n >= 0, m >= 0, d >= 1 (got n={n}, m={m}, d={d})")
        self.n, self.m, self.d = int(n), int(m), int(d)
        self.lam, self.mu, self.delta = float(lam), float(mu), float(delta)
        self.cov_max, self.reset_every = float(cov_max), int(reset_every)
        npar = self.n + self.m + 1
        self.alpha = [0.0] * npar if alpha0 is None else np.array(alpha0, dtype=float).tolist()
        if len(self.alpha) != npar:
            raise ModelError(f"alpha0 has {len(self.alpha)} elements, expected n + m + 1 = {npar}")
        self.Gamma = self.delta * np.eye(npar)
        self.dot = dot_for(npar)
        self.fu = DisturbanceFilter(filter_D, filter_F)
        self.fy = DisturbanceFilter(filter_D, filter_F)
        self.minus_yf = [0.0] * self.n                # -y_f(k-1) .. -y_f(k-n)
        self.uf = [0.0] * (self.d + self.m)           # u_f(k-1) .. u_f(k-d-m)
        self.k = 0
        self.error = 0.0                              # last a-priori error E_f(k)

    def regressor(self) -> list[float]:
        """``X_f(k) = [-y_f(k-1) .. -y_f(k-n), u_f(k-d) .. u_f(k-d-m)]`` ([S05] eq. A3)."""
        return self.minus_yf + self.uf[self.d - 1:]

    def update(self, y: float, u_prev: float) -> list[float]:
        """One sample: ``u_prev = u(k-1)`` (the control held over the last interval), ``y = y(k)``.

        Cost (issue 18): the state is small (n + m + 1 <= 9 parameters in the FMU), so the vectors
        are lists and their dot products plain sums in order (:func:`dot_for`: numpy's ``ddot`` of
        so few elements, to the bit); the covariance stays a numpy matrix: ``Gamma X_f`` is
        OpenBLAS's ``dgemv``, whose fused multiply-adds plain Python cannot reproduce, and the
        rank-one update of eq. A4 is elementwise (IEEE, the same numbers in any form).
        """
        fu, fy = self.fu, self.fy
        uf = self.uf
        uf.insert(0, u_prev if fu.identity else fu(u_prev))     # u_f(k-1), eq. A1
        uf.pop()
        yf = y if fy.identity else fy(y)                         # y_f(k), eq. A2
        X = self.minus_yf + uf[self.d - 1:]                       # eq. A3
        G = self.Gamma
        GXa = G.dot(X)
        GX = GXa.tolist()
        xgx = self.dot(X, GX)
        alpha = self.alpha
        e = self.dot(alpha, X) - yf                               # E_f(k), eq. A4
        step = self.mu / (1.0 + xgx)
        self.alpha = new = [a - step * g * e for a, g in zip(alpha, GX)]    # eq. A4
        # eq. A4, Psi(k); np.outer(GX, GX) is GX[:, None] * GX
        G = (G - GXa[:, None] * GXa / (self.lam + xgx)) / self.lam
        # robust RLS: G is symmetrised.  G is symmetric to the bit (so is every update of a
        # symmetric G), so 0.5 (G + G^T) = G exactly unless 2 G_ij overflows: it is done only
        # when the sum of squares of G is not finite (one dot instead of three array passes)
        g = G.ravel()
        if not math.isfinite(float(g.dot(g))):
            G = 0.5 * (G + G.T)
        tr = _trace(G)
        if not math.isfinite(tr):
            raise ModelError("RLS covariance became non-finite")
        if tr > self.cov_max:
            G *= self.cov_max / tr
            self.counts["covariance bound"] = self.counts.get("covariance bound", 0) + 1
        self.k += 1
        if self.reset_every > 0 and self.k % self.reset_every == 0:
            G = self.delta * np.eye(G.shape[0])
        self.Gamma = G
        if self.n:
            mf = self.minus_yf
            mf.insert(0, -yf)
            mf.pop()
        self.error = e
        if not all(map(math.isfinite, new)):
            raise ModelError("RLS estimates became non-finite")
        return new

    @property
    def a(self) -> list[float]:
        return self.alpha[:self.n]

    @property
    def b(self) -> list[float]:
        return self.alpha[self.n:]


def _trace(G: np.ndarray) -> float:
    """``numpy.trace(G)``: numpy adds fewer than 8 numbers in order (its pairwise summation starts at
    8), so below that a plain sum of the diagonal in order is the same number, at a fifth of the cost."""
    return _sum(G.diagonal().tolist()) if G.shape[0] < 8 else float(G.trace())


class NLMSInverse(Core):
    """Adaptive FIR approximate inverse trained by NLMS ([S05] Appendix B, eq. B1).

    ``y_1(k) = W^T phi(k)``, ``phi(k) = [x(k) .. x(k-p)]`` (``x`` is the plant
    output ``y``, or ``yhat``), ``eps(k) = u(k-L) - y_1(k)``,
    ``W(k) = W(k-1) + mu phi eps / (epsilon + phi^T phi)``.
    """

    def __init__(self, p: int, mu: float = 0.5, epsilon: float = 1e-6, w0=None):
        super().__init__()
        self.p = int(p)
        self.mu, self.epsilon = float(mu), float(epsilon)
        self.W = np.zeros(self.p + 1) if w0 is None else np.array(w0, dtype=float)
        if self.W.size != self.p + 1:
            raise ModelError(f"w0 has {self.W.size} taps, expected p + 1 = {self.p + 1}")
        self.phi = np.zeros(self.p + 1)
        self.error = 0.0
        self.ww = float(self.W.dot(self.W))       # sum of q_i^2 after the last update

    @property
    def largest(self) -> float:
        """``max |q_i|`` after the last update (NaN when a tap is)."""
        return np.abs(self.W).max()

    def update(self, x: float, target: float) -> np.ndarray:
        """Push ``x(k)`` into phi and adapt towards ``target = u(k-L)``."""
        phi = self.phi
        phi[1:] = phi[:-1]
        phi[0] = x
        W = self.W
        e = target - float(W.dot(phi))                            # eps(k) = u(k-L) - y_1(k)
        self.W = W = W + (self.mu / (self.epsilon + float(phi.dot(phi)))) * e * phi   # eq. B1
        self.error = e
        # W^T W is one dot where max |q_i| is two array passes: while it is finite, every tap is
        self.ww = ww = float(W.dot(W))
        if not math.isfinite(ww) and not math.isfinite(self.largest):
            raise ModelError("NLMS inverse taps became non-finite")
        return W

    def within(self, bound: float) -> bool:
        """``max |q_i| <= bound``; ``W^T W <= bound^2 / 4`` decides it without the taps' maximum
        (a sum of squares rounded by at most a few ulp cannot hide a tap beyond the bound)."""
        return self.ww <= 0.25 * bound * bound or self.largest <= bound


class AdaptiveIMC(Core):
    """The controller of [S05] Fig. 2: RLS internal model, NLMS inverse, IMC control law.

    Per sample ``k`` (:meth:`step` with ``r(k)``, ``y(k)``):

    1. RLS update with ``y(k)`` and the regressor of past filtered signals;
    2. internal model output ``yhat(k)`` (parallel model, current estimates);
    3. NLMS update of ``Q`` with ``phi(k) = [y(k)..y(k-p)]`` towards ``u(k-L)``;
    4. ``u(k) = Q(q)[r(k) - y(k) + yhat(k)]``, clipped to ``[u_min, u_max]``.

    Step 4 uses the ``Q`` of step 3; ``yhat(k)`` depends on ``u(k-d)`` and older
    only (``d >= 1``), so there is no algebraic loop inside the sample.

    Divergence bounds (``docs/models.md#divergence-bounds-of-internal-models``): ``|yhat| >
    yhat_max`` or a tap ``|q_i| > q_max`` is reported once (:meth:`Core.model_diverged`); a
    non-finite value or ``|yhat| > 1e12`` stops the run.
    """

    n = Param(2, "1", "order n of A(q)", low=0, high=N_MAX)
    m = Param(1, "1", "order m of B(q)", low=0, high=M_MAX)
    d = Param(1, "1", "plant delay d in samples (eq. 1)", low=1, high=200)
    p = Param(10, "1", "order p of the FIR inverse Q(q)", low=0, high=P_MAX)
    L = Param(5, "1", "delay L of the inverse: y tracks r(k-L) (samples, L >= d)", low=1, high=500)
    lam = Param(1.0, "1", "RLS forgetting factor lambda (App. A)", low=0.0, high=1.0, low_open=True)
    mu_rls = Param(1.0, "1", "RLS step gain in (0, 2) (App. A)", low=0.0, high=2.0, low_open=True, high_open=True)
    delta = Param(1000.0, "1", "initial covariance Gamma(0) = delta I (App. A)", low=0.0, low_open=True)
    cov_max = Param(1e6, "1", "bound on trace(Gamma) (robust RLS)", low=0.0, low_open=True)
    reset_every = Param(0, "1", "covariance reset to delta I every N samples (0: never)", low=0)
    filter_D = Param((1.0, 0.0, 0.0), "1",
                     "disturbance filter numerator D(q) = D1 + D2 q^-1 + D3 q^-2 (eqs. A1-A2)")
    filter_F = Param((0.0, 0.0), "1", "disturbance filter denominator F(q) = 1 + F1 q^-1 + F2 q^-2 (eqs. A1-A2)")
    mu = Param(0.5, "1", "NLMS learning rate mu, 0 < mu < 1 (App. B)", low=0.0, high=1.0, low_open=True,
               high_open=True)
    epsilon = Param(1e-6, "1", "NLMS regulariser epsilon > 0 (App. B)", low=0.0, low_open=True)
    inverse_input = Param(0, "1", "signal the inverse is trained on",
                          choices={0: "plant output y (App. B)", 1: "internal model output yhat"})
    u_min = Param(-1e9, "1", "lower end of the actuator range")
    u_max = Param(1e9, "1", "upper end of the actuator range")
    seed = Param(1, "1", "seed of the random initial estimates and taps", low=0)
    init_scale = Param(0.1, "1", "initial estimates and taps uniform in +-init_scale", low=0.0)
    init_gain = Param(0.0, "1", "added to the initial tap q_0 (prior static inverse gain; "
                      "0: the paper's purely random start)")
    adapt_model = Param(True, None, "adapt the internal model (RLS on)")
    adapt_inverse = Param(True, None, "adapt the inverse (NLMS on)")
    plant_known = Param(False, None, "true plant given in plant_a/plant_b/plant_d (diagnosis of D(z) only)")
    plant_a = Param((0.0,) * N_MAX, "1", "true a_i for the diagnosis of D(z)")
    plant_b = Param((0.0,) * (M_MAX + 1), "1", "true b_j (plant_b[j+1] = b_j) for D(z)")
    plant_d = Param(1, "1", "true plant delay for D(z)", low=1, high=200)
    diag_every = Param(1, "1", "evaluate rho, rho_model, margin7 every N samples (0: never)", low=0)
    yhat_max = Param(1e6, "1", "divergence bound of the internal model: |yhat| beyond it is reported once as the "
                     "model diverging", low=0.0, low_open=True)
    q_max = Param(1e6, "1", "divergence bound of the inverse: a tap |q_i| beyond it is reported once as the "
                  "inverse diverging", low=0.0, low_open=True)

    def __init__(self, *, alpha0=None, w0=None, **values):
        """``alpha0`` (n + m + 1) and ``w0`` (p + 1), keywords that are not FMU parameters, replace the
        random initial estimates and taps drawn from ``seed`` (:func:`random_initial_estimates`)."""
        super().__init__(**values)
        n, m, d, p, L = self.n, self.m, self.d, self.p, self.L
        if L < 1:
            raise ModelError(f"inverse delay L must be >= 1 (got {L})")
        rand_alpha, rand_w = random_initial_estimates(n, m, p, self.seed, self.init_scale, self.init_gain)
        alpha0 = rand_alpha if alpha0 is None else alpha0
        w0 = rand_w if w0 is None else w0
        D = np.trim_zeros(self.filter_D, "b")
        F = np.trim_zeros(np.concatenate(([1.0], self.filter_F)), "b")
        self.rls = RobustRLS(n=n, m=m, d=d, lam=self.lam, mu=self.mu_rls, delta=self.delta, cov_max=self.cov_max,
                             reset_every=self.reset_every, filter_D=D, filter_F=F, alpha0=alpha0)
        self.inv = NLMSInverse(p=p, mu=self.mu, epsilon=self.epsilon, w0=w0)
        self.uh = [0.0] * max(self.L, self.d + self.m)     # u(k-1), u(k-2), ...
        self.yh = [0.0] * self.n                            # yhat(k-1) .. yhat(k-n)
        self.v = np.zeros(self.p + 1)                       # v(k) .. v(k-p), v = r - y + yhat
        self.u = 0.0
        self.yhat = 0.0
        self.rh = [0.0] * self.L                           # r(k-1) .. r(k-L) as of the next sample
        self.r_delayed = 0.0                                # r(k+1-L): the target of the next y
        self.k = 0                                          # samples taken
        # closed-loop diagnosis ([S05] Sec. 4, eq. 7): the true plant (A, B, d) if known
        self.plant = ((np.concatenate(([1.0], self.plant_a)), np.trim_zeros(self.plant_b, "b"), self.plant_d)
                      if self.plant_known else None)
        self._plant_B_delayed = _delayed(*self.plant[1:]) if self.plant is not None else None   # z^-d B
        self._diagnosis: tuple[float, float, float] | None = None
        self._diagnosed = (self.rls.alpha, self.inv.W)      # diagnosed once at construction

    def model_output(self) -> float:
        """``yhat(k) = -sum a_i yhat(k-i) + sum b_j u(k-d-j)`` ([S05] eq. 1, parallel model)."""
        alpha, n, d = self.rls.alpha, self.n, self.d
        return -_dot(alpha[:n], self.yh) + _dot(alpha[n:], self.uh[d - 1:d + self.m])

    def step(self, r: float, y: float) -> tuple[float, float]:
        """One sample (steps 1-4 of the class docstring).

        Cost (issue 18): plain floats; the short delay lines (u, yhat, r) are lists and their sums
        :func:`_dot`, the inverse's (p + 1 taps) numpy arrays and ``ndarray.dot`` (BLAS):
        bit-identical results either way.
        """
        if not (math.isfinite(r) and math.isfinite(y)):
            raise ModelError(f"non-finite input r = {r}, y = {y}")
        uh = self.uh
        if self.adapt_model:
            self.rls.update(y, uh[0])
        yhat = self.model_output()
        if not math.isfinite(yhat) or abs(yhat) > 1e12:
            raise ModelError(f"internal model output diverged (yhat = {yhat:g}): estimated A(q) unstable?")
        if not abs(yhat) <= self.yhat_max:
            self.model_diverged("yhat", yhat, "yhat_max", self.yhat_max, "internal model output")
        inv = self.inv
        if self.adapt_inverse:
            inv.update(y if self.inverse_input == 0 else yhat, uh[self.L - 1])
            if not inv.within(self.q_max):
                self.model_diverged("q", inv.largest, "q_max", self.q_max, "largest |tap| of the inverse Q")
        v = self.v
        v[1:] = v[:-1]
        v[0] = r - y + yhat
        u = float(inv.W.dot(v))
        if u > self.u_max or u < self.u_min:
            self.counts["control limit"] = self.counts.get("control limit", 0) + 1
            u = min(self.u_max, max(self.u_min, u))
        if not math.isfinite(u):
            raise ModelError("control became non-finite")
        if self.n:
            yh = self.yh
            yh.insert(0, yhat)
            yh.pop()
        uh.insert(0, u)
        uh.pop()
        self.u, self.yhat = u, yhat
        rh = self.rh
        rh.insert(0, float(r))
        rh.pop()
        # after this sample the plant output is y(k+1), whose target is r(k+1-L) = rh[L-1]
        self.r_delayed = rh[-1]
        self.k += 1
        if self.diag_every > 0 and self.k % self.diag_every == 0:
            # the diagnosis of this sample is computed when it is read (see diagnose); RLS and
            # NLMS replace alpha and W by new arrays at every update, so these references
            # keep the estimates and taps of this sample
            self._diagnosed = (self.rls.alpha, inv.W)
            self._diagnosis = None
        return u, yhat

    # ------------------------------------------------------------ diagnosis
    def model_poles_modulus(self) -> float:
        """Largest modulus of the roots of ``Ahat(z)`` (0 for n = 0)."""
        return max_root_modulus(np.concatenate(([1.0], self.rls.a)))

    @property
    def rho(self) -> float:
        """Largest |root| of ``D(z)`` at the last diagnosed sample (see :meth:`diagnose`)."""
        return self.diagnose()[0]

    @property
    def rho_model(self) -> float:
        """Largest |pole| of ``Ahat`` at the last diagnosed sample (see :meth:`diagnose`)."""
        return self.diagnose()[1]

    @property
    def margin7(self) -> float:
        """Margin of [S05] eq. (7) at the last diagnosed sample (see :meth:`diagnose`)."""
        return self.diagnose()[2]

    def diagnose(self) -> tuple[float, float, float]:
        """``(rho, rho_model, margin7)`` of the last diagnosed sample ([S05] Sec. 4, eqs. 6-7).

        ``rho`` is the largest |root| of ``D(z)`` (:func:`closed_loop_polynomial`) with the
        true plant when it is known, else with the model in its place (``D = Ahat^2``);
        ``rho_model`` the largest |pole| of ``Ahat``; ``margin7`` the margin of eq. (7)
        (:func:`condition7_margin`; with a plant delay other than the model's, ``z^-d B``
        is compared with ``z^-dhat Bhat``).

        The diagnosed samples are the construction and every ``diag_every``-th sample.  The
        roots (LAPACK's eigenvalues of the companion matrices: 14 x 14 for D(z) in
        ``imc_nmp_sim``) and the two FFTs of the unit-circle scan cost several times the control
        law (``python benchmarks/imc_cost.py``), so they are computed only when read (the FMU's
        outputs ``rho``, ``rho_model``, ``margin7`` are evaluated when an importer reads them),
        from the estimates and taps of the last diagnosed sample, and kept until the next one:
        the values are those an evaluation at that sample gives.  A loop that records them pays
        for them at every diagnosed sample (``docs/models.md#plant-models-inside-controllers``).

        What that costs (issue 18, us on the 2-core machine): LAPACK ``dgeev`` of the D(z)
        companion matrix (about 27 for 14 x 14 with the true plant; 3-8 for the 4 x 4 of
        ``Ahat^2``, whose double roots converge slowly) and of ``Ahat`` (1.4), the 512-point FFTs
        (about 2.7 for one, 3.7 for both in one call), the polynomial products (about 5 with the
        true plant); numpy's own calls are made directly (:func:`_convolve`,
        :func:`_unit_circle_moduli`, the eigenvalue ufunc), so what is left around them is
        array construction.  Each of these is the computation of the formulas above: a cheaper
        algorithm (closed-form roots, ``rho = rho_model`` for ``D = Ahat^2``) would change the
        recorded values.
        """
        if self._diagnosis is not None:
            return self._diagnosis
        alpha, W = self._diagnosed
        Ahat = np.array([1.0] + alpha[:self.n])
        Bhat = np.array(alpha[self.n:])
        rho_model = max_root_modulus(Ahat)
        if self.plant is None:
            # the model in the plant's place: Ahat B - A Bhat is zero to the bit, so D(z) is
            # A Ahat = Ahat^2 and the right side of eq. (7) is zero: what the general formulas give
            AA = _convolve(Ahat, Ahat)
            rho = max_root_modulus(AA)
            (lhs,) = _unit_circle_moduli(AA)
            margin7 = float(lhs.min())
        else:
            A, B, dp = self.plant
            AA = _convolve(A, Ahat)
            diff = _sub(_convolve(Ahat, self._plant_B_delayed), _convolve(A, _delayed(Bhat, self.d)))
            QD = _convolve(W, diff)
            rho = max_root_modulus(_add(AA, QD))                     # closed_loop_polynomial
            if dp == self.d:                                          # condition7_margin
                QD = _convolve(W, _sub(_convolve(Ahat, B), _convolve(A, Bhat)))
            # else eq. (7) compares z^-d B with z^-dhat Bhat: Q times the diff of D(z) itself
            lhs, rhs = _unit_circle_moduli(AA, QD)
            margin7 = float((lhs - rhs).min())
        self._diagnosis = (rho, rho_model, margin7)
        return self._diagnosis


def random_initial_estimates(n: int, m: int, p: int, seed: int, scale: float, gain: float = 0.0):
    """Random initial estimates ``alpha0`` (n + m + 1) and inverse taps ``w0`` (p + 1).

    [S05] Secs. 5-6: "initial parameters are chosen randomly": uniform in
    ``[-scale, scale]`` from ``numpy.random.default_rng(seed)``, estimates first; ``gain``
    is added to ``q_0`` (a prior static inverse gain, 0 for the paper's purely random start).
    """
    rng = np.random.default_rng(seed)
    alpha0 = rng.uniform(-scale, scale, n + m + 1)
    w0 = rng.uniform(-scale, scale, p + 1)
    w0[0] += gain
    return alpha0, w0


def _add(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Sum of two coefficient sequences of different lengths."""
    if x.size < y.size:
        x, y = y, x
    out = x.copy()
    out[:y.size] += y
    return out


def _sub(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``_add(x, -y)``, without the array ``-y`` (``x - y`` is ``x + (-y)`` in IEEE arithmetic)."""
    if x.size < y.size:
        out = -y
        out[:x.size] += x
        return out
    out = x.copy()
    out[:y.size] -= y
    return out


def _convolve(a: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``numpy.convolve(a, v)`` of two non-empty float arrays: what it calls (``correlate`` of the longer
    with the reversed shorter), without its argument handling (issue 18)."""
    if v.size > a.size:
        a, v = v, a
    return _correlate(a, v[::-1], "full")


try:        # numpy.convolve's own kernel (private: a numpy without it uses numpy.convolve)
    from numpy._core.multiarray import correlate as _correlate

    if not np.array_equal(_convolve(np.array([1.0, 2.0, 3.0]), np.array([0.5, -1.5])),
                          np.convolve([1.0, 2.0, 3.0], [0.5, -1.5])):
        raise ImportError
except Exception:  # noqa: BLE001
    def _convolve(a: np.ndarray, v: np.ndarray) -> np.ndarray:   # noqa: F811
        return np.convolve(a, v)


def _delayed(c: np.ndarray, d: int) -> np.ndarray:
    out = np.zeros(c.size + d)
    out[d:] = c
    return out


def closed_loop_polynomial(A, B, d: int, Ahat, Bhat, dhat: int, Q) -> np.ndarray:
    """Coefficients (in powers of ``z^-1``) of ``D(z)`` of [S05] Sec. 4.

    Plant ``P_1 = z^-d B/A``, model ``Phat_1 = z^-dhat Bhat/Ahat``; the denominator of
    ``1 + Q (P_1 - Phat_1)`` ([S05] eq. 6) is ``A Ahat + Q (z^-d Ahat B - z^-dhat A Bhat)``,
    which for ``dhat = d`` is the paper's ``D(z) = A Ahat + z^-d Q (Ahat B - A Bhat)``.
    ``A = [1, a_1..]``, ``B = [b_0..]`` and so on.  The closed loop of [S05] eq. (6) is
    stable iff every root of ``D`` lies inside the unit circle.
    """
    A, B, Ahat, Bhat, Q = (np.asarray(x, dtype=float) for x in (A, B, Ahat, Bhat, Q))
    diff = _add(np.convolve(Ahat, _delayed(B, d)), -np.convolve(A, _delayed(Bhat, dhat)))
    return _add(np.convolve(A, Ahat), np.convolve(Q, diff))


def max_root_modulus(coeffs_in_zinv) -> float:
    """Largest |z| with ``sum_i c_i z^-i = 0`` (``c_0 != 0``); 0 for a constant.

    ``sum c_i z^-i = 0`` iff ``sum c_i z^(N-i) = 0``: the roots are the eigenvalues
    of the companion matrix of ``c`` (what ``numpy.roots`` computes, without its checks).
    """
    c = np.asarray(coeffs_in_zinv, dtype=float).tolist()
    while c and c[-1] == 0.0:                       # trailing zeros: lower degree
        c.pop()
    N = len(c) - 1
    if N < 1:
        return 0.0
    c0 = c[0]
    if c0 == 0.0:
        raise ModelError("leading coefficient of the characteristic polynomial is zero")
    if N == 1:
        return abs(c[1] / c0)
    row = [-x / c0 for x in c[1:]]
    comp = _subdiagonal(N)
    comp[0] = row
    if _raw_eigvals is not None and math.isfinite(sum(row)):
        # numpy.linalg.eigvals without its checks and error-state context (the same LAPACK dgeev),
        # then what it returns: real roots when every imaginary part is 0, whose |z| is exact;
        # numpy.abs of complex roots (its hypot, not Python's).  The public function, which
        # raises numpy's errors, takes every matrix or result that is not finite
        w = _raw_eigvals(comp)
        mods = (list(map(abs, w.real.tolist())) if w.imag.tolist().count(0.0) == N   # every root real
                else np.abs(w).tolist())
        if math.isfinite(sum(mods)):                # not NaN: a dgeev that did not converge
            return max(mods)
    return float(np.max(np.abs(np.linalg.eigvals(comp))))


_N_FFT = 512                    # frequencies of condition7_margin: n_fft/2 + 1 in [0, pi]


def _unit_circle_moduli(*polys: np.ndarray) -> np.ndarray:
    """``|sum_i c_i e^{-j w i}|`` at the ``_N_FFT/2 + 1`` frequencies of :func:`condition7_margin`, a row
    for each polynomial ``c``: ``numpy.abs(numpy.fft.rfft(c, _N_FFT))``.

    Cost (issue 18): the transforms are one call of numpy's pocketfft ufunc (what ``rfft`` calls,
    without its argument handling) on the polynomials zero-padded to one length: the same 512
    inputs as ``rfft``'s own padding, transformed row by row; the moduli one ``numpy.abs`` of the
    rows (elementwise: the same numbers; ``tests/test_imc_core.py`` checks both).
    """
    sizes = [c.size for c in polys]
    if _raw_rfft is None or max(sizes) > _N_FFT:
        return np.array([np.abs(np.fft.rfft(c, _N_FFT)) for c in polys])
    stack = np.zeros((len(polys), max(sizes)))
    for i, c in enumerate(polys):
        stack[i, :sizes[i]] = c
    return np.abs(_raw_rfft(stack, 1.0, out=np.empty((len(polys), _N_FFT // 2 + 1), complex)))


try:        # the ufunc behind numpy.fft.rfft of an even length (private: a numpy without it uses rfft)
    from numpy.fft import _pocketfft_umath

    _raw_rfft = _pocketfft_umath.rfft_n_even
    if not np.array_equal(_raw_rfft(np.arange(3.0), 1.0, out=np.empty(_N_FFT // 2 + 1, complex)),
                          np.fft.rfft(np.arange(3.0), _N_FFT)):
        _raw_rfft = None
except Exception:  # noqa: BLE001
    _raw_rfft = None
_SUBDIAGONAL: dict[int, np.ndarray] = {}


def _subdiagonal(N: int) -> np.ndarray:
    """A new N x N matrix with ones below the diagonal: the companion matrix without its first row."""
    m = _SUBDIAGONAL.get(N)
    if m is None:
        m = _SUBDIAGONAL[N] = np.eye(N, k=-1)
    return m.copy()


try:        # the ufunc behind numpy.linalg.eigvals (private: a numpy without it uses the public function)
    from numpy.linalg import _umath_linalg

    _raw_eigvals = partial(_umath_linalg.eigvals, signature="d->D")
    _raw_eigvals(np.eye(2))
except Exception:  # noqa: BLE001
    _raw_eigvals = None


def condition7_margin(A, B, d: int, Ahat, Bhat, Q, n_fft: int = _N_FFT) -> float:
    """``min_w |A Ahat| - |z^-d Q (Ahat B - A Bhat)|`` on the unit circle ([S05] eq. 7).

    Evaluated at ``n_fft/2 + 1`` frequencies in ``[0, pi]`` (an FFT of the coefficients:
    ``sum_i c_i e^{-j w i}``).  Positive: the sufficient stability condition (7) holds.
    """
    A, B, Ahat, Bhat, Q = (np.asarray(x, dtype=float) for x in (A, B, Ahat, Bhat, Q))
    lhs = np.abs(np.fft.rfft(np.convolve(A, Ahat), n_fft))
    diff = _add(np.convolve(Ahat, B), -np.convolve(A, Bhat))
    rhs = np.abs(np.fft.rfft(np.convolve(Q, diff), n_fft))
    return float(np.min(lhs - rhs))
