"""MIMO U-model, its Newton-Raphson inverse and the U-model learning feedforward controller (cores).

Ali, Al-Sunni, Shafiq & Bakhashwain, "U-model based learning feedforward control of MIMO
nonlinear systems", Electr. Eng. 91 (2010) 405-415 ([A10]).

Model ([A10] eqs 4-8)
---------------------
For ``p`` inputs and ``p`` outputs the U-model of degree ``M`` is ([A10] eqs 4-5)::

    Y_m(t) = A0(t) + A1 U(t-1) + A2 U^2(t-1) + ... + AM U^M(t-1) = F(U(t-1)),

with ``U^j`` the element-wise j-th power and ``A_j`` ``p x p`` matrices.  ``A0`` comes from a
radial-basis-function network ([A10] eq. 6, ``A0 = W Phi``).  Readings (the dump garbles eq. 6):

* The RBF input is the vector of the last ``ny`` measured outputs ``x = [Y(t-1); ...; Y(t-ny)]``
  ("A0 is a function of past inputs and outputs", Sec. 2.1; the robot's RBF is "2 input 2
  output", i.e. ``ny = 1`` for ``p = 2``).
* Gaussian basis functions ``phi_i(x) = exp(-|x - c_i|^2 / (2 width^2))``; the centres ``c_i``
  lie evenly on the segment from ``centre_low`` to ``centre_high`` (the same values for every
  lag), so a neuron count, a width and two corner vectors are all the parameters.
* Optional extension, **not in the paper** (``a0_linear``): ``A0 = W Phi(x) + L x``.  With
  ``ny = 2`` and ``M = 4`` the U-model then contains the heat exchanger of [A10] eqs 39-41
  exactly; it is used for the "well-identified model" comparison.

Learning ([A10] eqs 7-8, 17-38)
-------------------------------
All parameters ``theta = {W, L, A_1..A_M}`` are updated by normalised LMS ([A10] eqs 7-8)::

    W   <- W   + mu(t) Err(t) Phi^T,     A_j <- A_j + mu(t) Err(t) (U^j(t-1))^T,

``Err(t) = Y(t) - Y_m(t)`` the a-priori model error, ``mu(t) = mubar(t) eta(t)`` and
``eta(t) = 1 / (eps + |Psi|^2)`` ([A10] eq. 27) with ``Psi = [Phi; x; U; U^2; ...; U^M]`` the
whole regressor.  ``mubar`` is the normalised rate reported as "the learning rate":

* ``constant``: ``mubar = mu`` (paper: 0.05);
* ``adaptive``: ``mubar(t) = min(fraction * 2 / |y'(tau)|, mu_max)`` -- eq. (38), read as
  ``mu(t) < 2 eta(t) / y'(tau)`` (the dump lost the fraction bar; it is what eq. 36 and the
  small-gain condition (N) < 1 of eq. 35 give), with ``y'(tau) = sum_j j A_j u^(j-1)(t-1)``
  (eq. 37) evaluated with the current model at ``U(t-1)``.  For ``p > 1`` we read ``|y'|`` as the
  spectral norm of the U-model Jacobian (eq. 37 is SISO); for ``p = 1`` it is ``|y'|``.  The paper
  sets ``fraction = 0.95``.  ``mu_max`` (default 1, the projection step of nLMS) is our guard
  for ``y' -> 0``, where eq. (38) allows any rate; it is not in the paper.

The quantity ``Delta(t) = |1 - mubar(t) |y'(tau)||`` (the loop gain of [A10] Fig. 3, whose
maximum over the run is (N) of eq. 35) is reported every sample.  ``|y'|`` (an SVD for ``p > 1``),
the bound ``2/|y'|`` and ``Delta`` are evaluated when read: with the constant rate they are
diagnostics only (the Jacobian of the sample is kept, so the value read is that sample's).

Cost: for ``p = 2`` (every loop) :class:`UModelLFFC` computes a sample on Python floats with the
operations and summation order of the vectorised equations (:meth:`UModelLFFC._step_arrays`,
which stays as the reference and serves other ``p``), numpy kept where its numbers are not those
of float arithmetic; Newton-Raphson for ``p = 2`` is written out likewise.

Control ([A10] eqs 9-16, Fig. 2)
--------------------------------
The feedforward ``U_ff`` solves ``F(U) = R`` (eq. 10) by multivariable Newton-Raphson
(eqs 11-16)::

    U_{k+1} = U_k + J(U_k)^{-1} (R - F(U_k)),    J = sum_j j A_j diag(U^(j-1)).

Eq. (16) prints ``E(t) - Y_m(t)`` where eq. (15) has ``R(t) - Y_m(t)``; we use eq. (15)
(``Y_m`` here is ``F(U_k)``, the model output at the iterate).  When ``J`` is singular
(smallest/largest singular value below ``sing_tol``) the paper's remedies are selectable
(Remark after eq. 16): ``pinv`` (Moore-Penrose pseudo-inverse), ``previous`` (the inverse of the
last non-singular Jacobian, from an earlier iteration or sample; the pseudo-inverse if there has
been none), ``regularise`` (``J + delta I``); ``none`` stops the run with a ModelError (to show
the remedy is needed).  Safeguards beyond the paper, all documented parameters: iterates are
kept in ``[u_min, u_max]`` (projection), an optional backtracking line search halves a step that
does not reduce ``|R - F|``, and when the warm start (last sample's solution) does not converge
the solver restarts from the points of a lattice over the range, nearest to the warm start first.  The result is the best
iterate found; non-convergence is counted and reported.

The U-model regressor at time ``t`` uses ``Y(t)`` (just measured), so the inverse computed at
sample ``k`` predicts ``y(k+1)``: ``F(U_ff(k)) = r(k)`` makes the model's next output equal the
present reference (one-step delay of the U-model, [A10] Sec. 2.1).  The applied input is
``U(k) = clip(U_ff(k) + U_fb(k), u_min, u_max)`` ([A10] Fig. 2: feedforward plus the feedback
controller's output); the U-model learns from the ``U(k)`` applied.
"""
from __future__ import annotations

import itertools
import math

import numpy as np

from aicosim.controllers.lffc_pid import P_MAX
from aicosim.core import Core, ModelError, Param, per_channel

__all__ = ["RBFNetwork", "UModel", "NewtonRaphsonInverse", "UModelLFFC", "REMEDIES", "parse_numbers",
           "initial_numbers", "P_MAX", "M_MAX", "N_RBF_MAX", "NY_MAX"]

M_MAX = 5        # largest degree M of the U-model
N_RBF_MAX = 8    # largest number of RBF neurons
NY_MAX = 3       # largest number of past outputs in the RBF input

#: singular-Jacobian remedies ([A10] Remark after eq. 16), by code
REMEDIES = {0: "pinv", 1: "previous", 2: "regularise", 3: "none"}


def parse_numbers(text: str, count: int, what: str) -> np.ndarray | None:
    """Whitespace/comma/semicolon separated numbers; ``None`` for an empty string."""
    text = (text or "").strip()
    if not text:
        return None
    try:
        vals = [float(s) for s in text.replace(",", " ").replace(";", " ").split()]
    except ValueError:
        raise ValueError(f"{what}: {text!r} is not a list of numbers") from None
    if len(vals) != count:
        raise ValueError(f"{what}: expected {count} numbers, got {len(vals)}")
    if not all(math.isfinite(v) for v in vals):
        raise ValueError(f"{what}: numbers must be finite")
    return np.array(vals)


def initial_numbers(A_init: str, W_init: str, L_init: str, p: int, M: int, n_rbf: int, ny: int):
    """The initial ``A``, ``W``, ``L`` given as strings (``None`` where empty); ``ValueError`` naming the one
    whose count (``M*p*p``, ``p*n_rbf``, ``p*ny*p``) or numbers are wrong."""
    return (parse_numbers(A_init, M * p * p, "A_init"), parse_numbers(W_init, p * n_rbf, "W_init"),
            parse_numbers(L_init, p * ny * p, "L_init"))


class RBFNetwork:
    """Gaussian RBF features ``phi_i(x) = exp(-|x - c_i|^2 / (2 width^2))`` ([A10] eq. 6)."""

    def __init__(self, centres: np.ndarray, width: float):
        self.centres = np.atleast_2d(np.asarray(centres, dtype=float))
        self.width = float(width)
        self._k = 1.0 / (2.0 * self.width * self.width)

    @staticmethod
    def line_centres(n: int, low: np.ndarray, high: np.ndarray, lags: int) -> np.ndarray:
        """``n`` centres evenly on the segment low..high, repeated for each lag."""
        low, high = np.asarray(low, float), np.asarray(high, float)
        s = np.array([0.5]) if n == 1 else np.linspace(0.0, 1.0, n)
        c = low[None, :] + s[:, None] * (high - low)[None, :]
        return np.tile(c, (1, lags))

    def features(self, x: np.ndarray) -> np.ndarray:
        d = self.centres - x[None, :]
        return np.exp(-self._k * np.einsum("ij,ij->i", d, d))


class UModel:
    """MIMO U-model ``F(U) = W Phi(x) + L x + sum_j A_j U^j`` ([A10] eqs 4-6) with nLMS (eqs 7-8).

    The parameters are kept as nested lists of floats (``[i][k]`` for ``W`` and ``L``,
    ``[j][i][k]`` for ``A``: the per-sample work of :class:`UModelLFFC` reads and updates them
    element by element); ``W``, ``L`` and ``A`` are numpy copies of them.  The methods below are
    the vectorised form of the equations; :class:`UModelLFFC` computes the same numbers on floats
    (``tests/test_lffc_cores.py`` checks that both agree bit for bit).
    """

    def __init__(self, p: int, M: int, rbf: RBFNetwork, n_x: int, a0_linear: bool,
                 W: np.ndarray, L: np.ndarray, A: np.ndarray):
        self.p, self.M, self.rbf, self.n_x, self.a0_linear = p, M, rbf, n_x, bool(a0_linear)
        self.W = np.array(W, dtype=float).reshape(p, rbf.centres.shape[0])
        self.L = np.array(L, dtype=float).reshape(p, n_x)
        self.A = np.array(A, dtype=float).reshape(M, p, p)
        self._j = np.arange(1, M + 1, dtype=float)

    W = property(lambda self: np.array(self.Wl), lambda self, v: setattr(self, "Wl", np.asarray(v, float).tolist()),
                 doc="RBF weights W (p x n_rbf), a numpy copy of ``Wl``")
    L = property(lambda self: np.array(self.Ll), lambda self, v: setattr(self, "Ll", np.asarray(v, float).tolist()),
                 doc="linear part L of A0 (p x n_x), a numpy copy of ``Ll``")
    A = property(lambda self: np.array(self.Al), lambda self, v: setattr(self, "Al", np.asarray(v, float).tolist()),
                 doc="A_1..A_M (M x p x p), a numpy copy of ``Al``")

    # ---------------------------------------------------------- evaluation
    def a0(self, x: np.ndarray, phi: np.ndarray | None = None) -> np.ndarray:
        if phi is None:
            phi = self.rbf.features(x)
        a0 = self.W @ phi
        if self.a0_linear:
            a0 = a0 + self.L @ x
        return a0

    def powers(self, U: np.ndarray) -> np.ndarray:
        """``[U, U^2, ..., U^M]`` as an ``(M, p)`` array."""
        return np.asarray(U, float)[None, :] ** self._j[:, None]

    def poly(self, U: np.ndarray) -> np.ndarray:
        """``sum_j A_j U^j``."""
        return np.einsum("jik,jk->i", self.A, self.powers(U))

    def output(self, x: np.ndarray, U: np.ndarray) -> np.ndarray:
        return self.a0(x) + self.poly(U)

    def jacobian(self, U: np.ndarray) -> np.ndarray:
        """``dF/dU = sum_j j A_j diag(U^(j-1))`` ([A10] eqs 13, 37)."""
        d = self._j[:, None] * np.asarray(U, float)[None, :] ** (self._j[:, None] - 1.0)   # (M, p)
        return np.einsum("jik,jk->ik", self.A, d)

    # ------------------------------------------------------------ learning
    def regressor(self, x: np.ndarray, U: np.ndarray, phi: np.ndarray | None = None) -> np.ndarray:
        """``Psi = [Phi; x (if a0_linear); U; U^2; ...; U^M]``."""
        if phi is None:
            phi = self.rbf.features(x)
        parts = [phi]
        if self.a0_linear:
            parts.append(np.asarray(x, float))
        parts.append(self.powers(U).ravel())
        return np.concatenate(parts)

    def update(self, err: np.ndarray, mu_raw: float, x: np.ndarray, U: np.ndarray,
               phi: np.ndarray | None = None) -> None:
        """One LMS step of eqs (7)-(8) with raw rate ``mu_raw`` (already normalised)."""
        if mu_raw == 0.0:
            return
        if phi is None:
            phi = self.rbf.features(x)
        g = mu_raw * np.asarray(err, float)
        self.W = self.W + np.outer(g, phi)
        if self.a0_linear:
            self.L = self.L + np.outer(g, x)
        self.A = self.A + g[None, :, None] * self.powers(U)[:, None, :]


def _solve_small(J, b):
    """Solve ``J h = b`` (lists, p <= 4) by Gaussian elimination with partial pivoting."""
    p = len(b)
    if p == 1:
        return [b[0] / J[0][0]]
    if p == 2:
        det = J[0][0] * J[1][1] - J[0][1] * J[1][0]
        return [(J[1][1] * b[0] - J[0][1] * b[1]) / det, (J[0][0] * b[1] - J[1][0] * b[0]) / det]
    a = [row[:] + [b[i]] for i, row in enumerate(J)]
    for c in range(p):
        piv = max(range(c, p), key=lambda r: abs(a[r][c]))
        a[c], a[piv] = a[piv], a[c]
        for r in range(c + 1, p):
            f = a[r][c] / a[c][c]
            for k in range(c, p + 1):
                a[r][k] -= f * a[c][k]
    h = [0.0] * p
    for r in range(p - 1, -1, -1):
        h[r] = (a[r][p] - sum(a[r][k] * h[k] for k in range(r + 1, p))) / a[r][r]
    return h


def _sumsq(v) -> float:
    s = 0.0
    for a in v:
        s += a * a
    return s


def _maxabs(v) -> float:
    m = 0.0
    for a in v:
        if not -m <= a <= m:             # also true for NaN
            m = abs(a) if a == a else math.inf
    return m


def _singular_ratio(J) -> float:
    """Smallest over largest singular value of ``J`` (0 for a zero matrix; NaN if not finite)."""
    p = len(J)
    if p == 1:
        v = abs(J[0][0])
        return 1.0 if v > 0.0 else (0.0 if v == 0.0 else math.nan)
    if p == 2:
        a, b, c, d = J[0][0], J[0][1], J[1][0], J[1][1]
        fro2 = a * a + b * b + c * c + d * d
        if not math.isfinite(fro2):
            return math.nan
        if fro2 == 0.0:
            return 0.0
        det = abs(a * d - b * c)
        # s1^2 + s2^2 = fro2, s1 s2 = det
        disc = math.sqrt(max(0.0, fro2 * fro2 - 4.0 * det * det))
        s1 = math.sqrt(0.5 * (fro2 + disc))
        s2 = det / s1
        return s2 / s1
    s = np.linalg.svd(np.array(J), compute_uv=False)
    if not np.all(np.isfinite(s)):
        return math.nan
    return float(s[-1] / s[0]) if s[0] > 0.0 else 0.0


try:      # the singular values alone, without np.linalg.svd's checks and error-state set-up (~3 us
    # instead of ~9 us for 2 x 2; np.linalg.norm(J, 2) takes ~24 us); the same LAPACK call, the same numbers
    from numpy.linalg import _umath_linalg

    def _svd_values(a: np.ndarray) -> np.ndarray:
        """Singular values of the finite matrix ``a``, largest first (``np.linalg.svd(a, compute_uv=False)``)."""
        return _umath_linalg.svd(a, signature="d->d")
except (ImportError, AttributeError):       # another numpy: the public function
    def _svd_values(a: np.ndarray) -> np.ndarray:
        """Singular values of the finite matrix ``a``, largest first."""
        return np.linalg.svd(a, compute_uv=False)


class NewtonRaphsonInverse(Core):
    """Solve ``F(U) = R`` for a :class:`UModel` by Newton-Raphson ([A10] eqs 10-16).

    Parameters are described in the module docstring; ``max_iter`` is the budget of Newton
    iterations per call, shared by the warm start and the restarts.  ``solve`` returns
    ``(U, converged, iterations, residual)`` with the residual ``max_i |R_i - F_i(U)|``.
    ``counts`` (from :class:`~aicosim.core.Core`) holds ``singular Jacobian: <remedy>``,
    ``not converged`` and ``restarts`` totals.  The inner loop works on Python floats (the
    systems are tiny; numpy's per-call overhead would dominate).
    """

    def __init__(self, u_min: np.ndarray, u_max: np.ndarray, tol: float = 1e-10, max_iter: int = 30,
                 remedy: str = "pinv", sing_tol: float = 1e-10, reg: float = 1e-3,
                 line_search: bool = True, restarts: bool = True, grid: int = 5):
        super().__init__()
        if remedy not in REMEDIES.values():
            raise ValueError(f"unknown remedy {remedy!r}")
        self.u_min = [float(v) for v in u_min]
        self.u_max = [float(v) for v in u_max]
        self.tol, self.max_iter, self.remedy = float(tol), int(max_iter), remedy
        self.sing_tol, self.reg = float(sing_tol), float(reg)
        self.line_search, self.restarts, self.grid = bool(line_search), bool(restarts), int(grid)
        self.J_prev: list | None = None       # last non-singular Jacobian
        self.singular_events = 0               # singular Jacobians met (all remedies)
        self.last_iterations = 0

    # ------------------------------------------------------------ pieces
    def _starts(self, U0):
        """The warm start, then (``restarts``) the centre and the points of a ``grid``-per-axis
        lattice of the range, nearest to the warm start first (so that a restart finds the root
        nearest to the last solution where it can)."""
        p = len(U0)
        U0 = [min(max(U0[i], self.u_min[i]), self.u_max[i]) for i in range(p)]
        yield U0
        if not self.restarts:
            return
        n = self.grid
        centre = [0.5 * (self.u_min[i] + self.u_max[i]) for i in range(p)]
        pts = [centre]
        if n > 1:
            axes = [[self.u_min[i] + (self.u_max[i] - self.u_min[i]) * j / (n - 1) for j in range(n)]
                    for i in range(p)]
            pts += [[axes[i][j] for i, j in enumerate(idx)] for idx in itertools.product(range(n), repeat=p)]
        span = [max(self.u_max[i] - self.u_min[i], 1e-300) for i in range(p)]

        def dist(pt):
            return sum(((pt[i] - U0[i]) / span[i]) ** 2 for i in range(p))

        seen = []
        for pt in sorted(pts, key=dist):
            if pt != U0 and pt not in seen:
                seen.append(pt)
                yield pt

    @staticmethod
    def _poly(A, U):
        """``sum_j A_j U^j`` with ``A`` as nested lists ``[j][i][k]``."""
        if len(U) == 2:                                   # unrolled: the common case
            u1, u2 = U
            p1, p2 = 1.0, 1.0
            o1 = o2 = 0.0
            for Aj in A:
                p1 *= u1
                p2 *= u2
                r1, r2 = Aj
                o1 += r1[0] * p1 + r1[1] * p2
                o2 += r2[0] * p1 + r2[1] * p2
            return [o1, o2]
        p = len(U)
        out = [0.0] * p
        Up = [1.0] * p
        for Aj in A:
            for k in range(p):
                Up[k] *= U[k]
            for i in range(p):
                row = Aj[i]
                acc = 0.0
                for k in range(p):
                    acc += row[k] * Up[k]
                out[i] += acc
        return out

    @staticmethod
    def _jac(A, U):
        """``sum_j j A_j diag(U^(j-1))`` as nested lists."""
        if len(U) == 2:
            u1, u2 = U
            d1, d2 = 1.0, 1.0                              # U^(j-1)
            a = b = c = d = 0.0
            j = 0
            for Aj in A:
                j += 1
                r1, r2 = Aj
                a += j * r1[0] * d1
                b += j * r1[1] * d2
                c += j * r2[0] * d1
                d += j * r2[1] * d2
                d1 *= u1
                d2 *= u2
            return [[a, b], [c, d]]
        p = len(U)
        J = [[0.0] * p for _ in range(p)]
        Up = [1.0] * p
        for j, Aj in enumerate(A, start=1):
            for i in range(p):
                row, Ji = Aj[i], J[i]
                for k in range(p):
                    Ji[k] += j * row[k] * Up[k]
            for k in range(p):
                Up[k] *= U[k]
        return J

    def direction(self, J, res):
        """Newton correction ``H`` for Jacobian ``J`` and residual ``R - F`` (eqs 14-16 + remedy)."""
        ratio = _singular_ratio(J)
        if ratio > self.sing_tol:
            self.J_prev = [row[:] for row in J]
            return _solve_small(J, res)
        self.singular_events += 1
        key = f"singular Jacobian: {self.remedy}"
        self.counts[key] = self.counts.get(key, 0) + 1
        if self.remedy == "none":
            raise ModelError(f"U-model Jacobian {J} is singular (smallest/largest singular value "
                             f"{ratio:.3g} <= {self.sing_tol:g}) and no remedy is selected "
                             "(choose pinv, previous or regularise)")
        if self.remedy == "previous" and self.J_prev is not None:
            return _solve_small(self.J_prev, res)
        if self.remedy == "regularise":
            Jr = [[J[i][k] + (self.reg if i == k else 0.0) for k in range(len(J))] for i in range(len(J))]
            if _singular_ratio(Jr) > 0.0:
                return _solve_small(Jr, res)
        Jn = np.array(J, dtype=float)
        if not np.all(np.isfinite(Jn)):
            return [math.nan] * len(res)
        return list(np.linalg.pinv(Jn, rcond=self.sing_tol) @ np.array(res))

    def _newton(self, A, a0, R, U, budget):
        p = len(U)
        lo, hi = self.u_min, self.u_max
        F = self._poly(A, U)
        res = [R[i] - a0[i] - F[i] for i in range(p)]
        merit = _sumsq(res)
        nres = _maxabs(res)
        it = 0
        while nres > self.tol and it < budget:
            it += 1
            H = self.direction(self._jac(A, U), res)
            if not all(math.isfinite(v) for v in H):
                break
            step = 1.0
            while True:
                Un = [min(max(U[i] + step * H[i], lo[i]), hi[i]) for i in range(p)]
                Fn = self._poly(A, Un)
                rn = [R[i] - a0[i] - Fn[i] for i in range(p)]
                mn = _sumsq(rn)
                if not self.line_search or mn < merit or step < 1e-4:
                    break
                step *= 0.5
            if self.line_search and not mn < merit:
                # no decrease of |R - F|^2 along the Newton direction: this start has stalled
                # (at the range boundary or at a local minimum of the residual)
                break
            U, res, merit = Un, rn, mn
            nres = _maxabs(res)
        return U, nres, it

    def solve(self, model: UModel, x: np.ndarray, R: np.ndarray, U0: np.ndarray):
        U, ok, total, res = self.solve_floats(model.Al, model.a0(x).tolist(), [float(v) for v in R],
                                              [float(v) for v in U0])
        return np.array(U), ok, total, res

    def _newton2(self, A, a0, R, U, budget):
        """:meth:`_newton` for p = 2 with the model evaluation, the Jacobian and a regular Newton step
        written out on floats (the same operations in the same order as ``_poly``, ``_jac``,
        ``_singular_ratio`` and ``_solve_small``); a singular Jacobian goes to :meth:`direction`."""
        Af = [(r1[0], r1[1], r2[0], r2[1]) for r1, r2 in A]
        lo1, lo2 = self.u_min
        hi1, hi2 = self.u_max
        c1, c2 = R[0] - a0[0], R[1] - a0[1]           # res = R - a0 - F, evaluated left to right
        tol, sing_tol, line_search = self.tol, self.sing_tol, self.line_search
        isfinite, sqrt = math.isfinite, math.sqrt

        def residual(u1, u2):
            p1, p2 = 1.0, 1.0
            o1 = o2 = 0.0
            for a11, a12, a21, a22 in Af:             # sum_j A_j U^j (eq. 4)
                p1 *= u1
                p2 *= u2
                o1 += a11 * p1 + a12 * p2
                o2 += a21 * p1 + a22 * p2
            return c1 - o1, c2 - o2

        u1, u2 = U
        e1, e2 = residual(u1, u2)
        merit = e1 * e1 + e2 * e2
        nres = _maxabs((e1, e2))
        it = 0
        while nres > tol and it < budget:
            it += 1
            # J = sum_j j A_j diag(U^(j-1)) (eq. 13)
            d1, d2 = 1.0, 1.0
            a = b = c = d = 0.0
            j = 0
            for a11, a12, a21, a22 in Af:
                j += 1
                a += j * a11 * d1
                b += j * a12 * d2
                c += j * a21 * d1
                d += j * a22 * d2
                d1 *= u1
                d2 *= u2
            # H = J^-1 (R - F) (eqs 14-16) when J is regular (s_min/s_max > sing_tol, _singular_ratio)
            fro2 = a * a + b * b + c * c + d * d
            ratio = math.nan
            if isfinite(fro2):
                if fro2 == 0.0:
                    ratio = 0.0
                else:
                    det = abs(a * d - b * c)
                    disc = sqrt(max(0.0, fro2 * fro2 - 4.0 * det * det))
                    s1 = sqrt(0.5 * (fro2 + disc))
                    ratio = det / s1 / s1
            if ratio > sing_tol:
                self.J_prev = [[a, b], [c, d]]
                det = a * d - b * c
                h1, h2 = (d * e1 - b * e2) / det, (a * e2 - c * e1) / det
            else:
                h1, h2 = self.direction([[a, b], [c, d]], [e1, e2])
            if not (isfinite(h1) and isfinite(h2)):
                break
            step = 1.0
            while True:
                n1 = u1 + step * h1                    # projected on [lo, hi] (min(max(., lo), hi))
                n1 = lo1 if n1 < lo1 else (hi1 if n1 > hi1 else n1)
                n2 = u2 + step * h2
                n2 = lo2 if n2 < lo2 else (hi2 if n2 > hi2 else n2)
                p1, p2 = 1.0, 1.0                      # residual(n1, n2), written out
                o1 = o2 = 0.0
                for a11, a12, a21, a22 in Af:
                    p1 *= n1
                    p2 *= n2
                    o1 += a11 * p1 + a12 * p2
                    o2 += a21 * p1 + a22 * p2
                f1, f2 = c1 - o1, c2 - o2
                mn = f1 * f1 + f2 * f2
                if not line_search or mn < merit or step < 1e-4:
                    break
                step *= 0.5
            if line_search and not mn < merit:
                break                                  # this start has stalled (see _newton)
            u1, u2, e1, e2, merit = n1, n2, f1, f2, mn
            nres = _maxabs((e1, e2))
        return [u1, u2], nres, it

    def solve_floats(self, A: list, a0: list, R: list, U0: list):
        """:meth:`solve` for the model given as ``A`` (nested lists ``[j][i][k]``) and ``A0`` (``a0``, floats)
        at the targets ``R`` from ``U0``; ``U`` is returned as a list."""
        best = None
        total = 0
        newton = self._newton2 if len(U0) == 2 else self._newton
        for n, start in enumerate(self._starts(U0)):
            budget = self.max_iter - total
            if n > 0:
                if budget <= 0:
                    break
                self.counts["restarts"] = self.counts.get("restarts", 0) + 1
            U, nres, it = newton(A, a0, R, start, max(budget, 0))
            total += it
            if best is None or nres < best[1]:
                best = (U, nres)
            if nres <= self.tol:
                self.last_iterations = total
                return U, True, total, nres
        self.last_iterations = total
        self.counts["not converged"] = self.counts.get("not converged", 0) + 1
        return best[0], False, total, best[1]


class UModelLFFC(Core):
    """The U-model learning feedforward controller of [A10] Fig. 2 (see the module docstring).

    ``step(r, y, u_fb)`` is one sample: model error and learning with ``(Y(t), U(t-1))``,
    feedforward from the Newton-Raphson inverse, applied input ``clip(U_ff + u_fb)``.  A
    prediction ``|y_m| > y_m_max`` is reported once as the model diverging
    (``docs/models.md#divergence-bounds-of-internal-models``).
    """

    p = Param(2, "1", "number of inputs = outputs in use", low=1, high=P_MAX)
    M = Param(3, "1", "degree of the U-model in U(t-1) (eq. 4)", low=1, high=M_MAX)
    n_rbf = Param(2, "1", "number of RBF neurons for A0 (eq. 6)", low=1, high=N_RBF_MAX)
    width = Param(1.0, "1", "Gaussian width of the RBF neurons", low=0.0, low_open=True)
    centre_low = Param((0.0,) * P_MAX, "1", "first RBF centre, per output channel (centres evenly from low to high)")
    centre_high = Param((1.0,) * P_MAX, "1", "last RBF centre, per output channel")
    ny = Param(1, "1", "number of past outputs in the RBF input x = [Y(t-1); ...]", low=1, high=NY_MAX)
    a0_linear = Param(False, None, "add L x to A0 (extension, not in the paper)")
    rate = Param(0, "1", "learning-rate rule", choices={0: "constant mu", 1: "adaptive, eq. 38"})
    mu = Param(0.05, "1", "constant normalised learning rate (paper: 0.05)", low=0.0)
    fraction = Param(0.95, "1", "adaptive rate as a fraction of the eq. 38 bound (paper: 0.95)",
                     low=0.0, high=1.0, low_open=True, high_open=True)
    mu_max = Param(1.0, "1", "cap of the adaptive normalised rate (guard for y' -> 0)",
                   low=0.0, high=2.0, low_open=True, high_open=True)
    eps = Param(1e-6, "1", "nLMS regularisation of eta = 1/(eps + |Psi|^2)", low=0.0, low_open=True)
    u_min = Param((-10.0,) * P_MAX, "1", "lower limit of the applied input")
    u_max = Param((10.0,) * P_MAX, "1", "upper limit of the applied input")
    u_scale = Param(1.0, "1", "the U-model works on U / u_scale", low=0.0, low_open=True)
    seed = Param(1, "1", "seed of the random initial weights", low=0)
    init_scale = Param(0.1, "1", "initial weights uniform in +-init_scale", low=0.0)
    A_init = Param("", None, "initial A_1..A_M (M*p*p numbers, row-major; empty: random)")
    W_init = Param("", None, "initial RBF weights W (p*n_rbf numbers, row-major; empty: random)")
    L_init = Param("", None, "initial L of a0_linear (p*ny*p numbers, row-major; empty: zero)")
    ff_from_reference = Param(True, None,
                              "evaluate A0 on the desired output history in the inverse (true) or on the measured one")
    nr_tol = Param(1e-10, "1", "Newton-Raphson tolerance on max|R - F(U)|", low=0.0, low_open=True)
    nr_max_iter = Param(30, "1", "Newton-Raphson iterations per sample (all starts)", low=1, high=100000)
    remedy = Param(0, "1", "singular-Jacobian remedy (Remark after eq. 16)", choices=dict(REMEDIES))
    sing_tol = Param(1e-10, "1", "Jacobian singular when s_min/s_max <= sing_tol", low=0.0)
    reg = Param(1e-3, "1", "regularisation delta added to the Jacobian's diagonal", low=0.0, low_open=True)
    line_search = Param(True, None, "halve Newton steps that do not reduce |R - F|^2")
    restarts = Param(True, None, "restart from the centre and a lattice of the range if needed")
    grid = Param(5, "1", "restart lattice points per input axis", low=1, high=9)
    y_m_max = Param(1e6, "1", "divergence bound of the U-model: a prediction |y_m[i]| beyond it is reported once "
                    "as the model diverging", low=0.0, low_open=True)

    def __init__(self, *, learn: bool = True, **values):
        super().__init__(**values)
        p, M, n_rbf = self.p, self.M, self.n_rbf
        A_init, W_init, L_init = initial_numbers(self.A_init, self.W_init, self.L_init, p, M, n_rbf, self.ny)
        self.learn = bool(learn)
        lo, hi = per_channel(self.centre_low, p), per_channel(self.centre_high, p)
        rbf = RBFNetwork(RBFNetwork.line_centres(n_rbf, lo, hi, self.ny), self.width)
        n_x = self.ny * p
        rng = np.random.default_rng(self.seed)
        W = rng.uniform(-self.init_scale, self.init_scale, (p, n_rbf)) if W_init is None else W_init
        A = rng.uniform(-self.init_scale, self.init_scale, (M, p, p)) if A_init is None else A_init
        L = np.zeros((p, n_x)) if L_init is None else L_init
        self.model = UModel(p=p, M=M, rbf=rbf, n_x=n_x, a0_linear=self.a0_linear, W=W, L=L, A=A)
        self.u_min, self.u_max = per_channel(self.u_min, p), per_channel(self.u_max, p)
        self.inverse = NewtonRaphsonInverse(
            self.u_min / self.u_scale, self.u_max / self.u_scale, tol=self.nr_tol, max_iter=self.nr_max_iter,
            remedy=REMEDIES[self.remedy], sing_tol=self.sing_tol, reg=self.reg, line_search=self.line_search,
            restarts=self.restarts, grid=self.grid)
        # fast path: the per-sample work on floats, with the sums in the order numpy's einsum uses
        # for these shapes (p = 2; RBF inputs of at most 6 elements), see _step_floats
        self.fast = p == 2 and n_x <= 6
        self._centres = rbf.centres.tolist()
        self._jcol = self.model._j[:, None]
        # state (lists of floats)
        self.started = False
        self.x = [0.0] * n_x              # regressor of the last prediction: [Y(t-1); ...]
        self.x_ff = [0.0] * n_x           # desired-output history for the inverse: [R(t-1); ...]
        self.u_prev = [0.0] * p           # U(t-1) / u_scale, the (scaled) input applied last
        self.u_ff = np.clip(np.zeros(p), self.u_min, self.u_max).tolist()
        self.u = list(self.u_ff)
        self._phi = None                  # Phi(x) and [U^j(t-1)] of the last prediction (y_next)
        self._P = None
        # diagnostics of the last sample
        self.y_m = [0.0] * p
        self.y_next = [0.0] * p
        self.err = [0.0] * p
        self.mubar = 0.0
        self._dy = 0.0                     # |y'(tau)|, eq. (37); None: to be formed from _J when read
        self._J = None                     # the Jacobian of eq. (37) at U(t-1), (a, b, c, d) row-major
        self._rated = False                # a learning sample has been made (loop_gain defined)
        self.eta = 0.0
        self.nr_iterations = 0
        self.nr_residual = 0.0
        self.converged = True

    # |y'| and what follows from it.  With the constant rate they are diagnostics only, and the spectral
    # norm (an SVD, the costliest piece of a sample after Newton-Raphson) is taken only when one of them is
    # read (an importer that records them reads them every sample, and gets the same numbers).
    @property
    def dy(self) -> float:
        """``|y'(tau)|`` of eq. (37) at ``U(t-1)``: the spectral norm of the U-model Jacobian (p > 1)."""
        if self._dy is None:
            a, b, c, d = self._J
            self._dy = float(_svd_values(np.array([[a, b], [c, d]]))[0])
        return self._dy

    @dy.setter
    def dy(self, value: float) -> None:
        self._dy = value

    @property
    def mu_bound(self) -> float:
        """The eq. (38) bound ``2/|y'|`` on the normalised rate (inf for ``y' = 0``)."""
        dy = self.dy
        return 2.0 / dy if dy > 0.0 else math.inf

    @property
    def loop_gain(self) -> float:
        """``|1 - mubar |y'||``, the loop gain of [A10] Fig. 3 (0 before the first learning sample)."""
        return abs(1.0 - self.mubar * self.dy) if self._rated else 0.0

    def rate_for(self, U: np.ndarray, psi: np.ndarray) -> tuple[float, float, float, float]:
        """(mubar, bound 2/|y'|, |y'|, eta) for the regressor ``psi`` at input ``U`` (eqs 27, 37, 38)."""
        J = self.model.jacobian(U)
        dy = float(abs(J[0, 0])) if self.p == 1 else float(np.linalg.norm(J, 2))
        return self._rate(dy, float(psi @ psi))

    def _rate(self, dy: float, psi2: float) -> tuple[float, float, float, float]:
        """:meth:`rate_for` from ``|y'|`` and ``|Psi|^2``."""
        bound = 2.0 / dy if dy > 0.0 else math.inf
        eta = 1.0 / (self.eps + psi2)
        if self.rate == 0:                  # constant
            mubar = self.mu
        else:
            mubar = min(self.fraction * bound, self.mu_max)
        return mubar, bound, dy, eta

    def step(self, r, y, u_fb) -> list:
        """One sample ([A10] Sec. 3.3, see the class docstring); returns the applied input ``u``."""
        p = self.p
        r, y, u_fb = list(map(float, r[:p])), list(map(float, y[:p])), list(map(float, u_fb[:p]))
        if not all(map(math.isfinite, r + y + u_fb)):
            raise ModelError(f"non-finite input to the LFFC: r={np.array(r)}, y={np.array(y)}, u_fb={np.array(u_fb)}")
        if self.fast:
            self._step_floats(r, y, u_fb)
        else:
            self._step_arrays(np.array(r), np.array(y), np.array(u_fb))
        big = _maxabs(self.y_next)                # p floats; NaN gives inf
        if not big <= self.y_m_max:
            self.model_diverged("y_m", big, "y_m_max", self.y_m_max, "U-model prediction, largest |element|")
        if self.inverse.counts:
            for k, n in self.inverse.counts.items():
                if k not in self.counts:
                    self.warn(f"Newton-Raphson: {k} (first at this sample; totals at the end)")
                self.counts[k] = n
        return self.u

    def _step_arrays(self, r: np.ndarray, y: np.ndarray, u_fb: np.ndarray) -> None:
        """One sample in the vectorised form of the equations (any ``p``; the reference of :meth:`_step_floats`)."""
        m = self.model
        if not self.started:
            self.started = True
            x = np.tile(y, self.ny)               # the plant is taken to rest at the first sample
            self.x_ff = x.tolist()
            self.y_m = y.tolist()
            self.err = [0.0] * self.p
        else:
            x, U = np.array(self.x), np.array(self.u_prev)
            # 1-2: model output for this sample and the mismatch (a priori error)
            phi = m.rbf.features(x)
            y_m = m.a0(x, phi) + m.poly(U)
            err = y - y_m
            # 3: nLMS update (eqs 7-8) at the rate of eq. (38) or the constant rate
            psi = m.regressor(x, U, phi)
            self.mubar, _, self.dy, self.eta = self.rate_for(U, psi)
            self._rated = True
            if self.learn:
                m.update(err, self.mubar * self.eta, x, U, phi)
            if not (np.all(np.isfinite(m.A)) and np.all(np.isfinite(m.W)) and np.all(np.isfinite(m.L))):
                raise ModelError("U-model parameters diverged (non-finite); lower the learning rate")
            self.y_m, self.err = y_m.tolist(), err.tolist()
            # new regressor: [Y(t); Y(t-1); ...]
            x = np.concatenate([y, x[:-self.p]]) if self.ny > 1 else y.copy()
        self.x = x.tolist()
        # 4: feedforward by Newton-Raphson on F(U) = R (eqs 10-16), warm-started; A0 from the
        # desired output history (feedforward) or from the measured one (one-step-ahead inverse)
        x_inv = np.array(self.x_ff) if self.ff_from_reference else x
        U, ok, it, res = self.inverse.solve(m, x_inv, r, np.array(self.u_ff) / self.u_scale)
        if self.ff_from_reference:
            # desired output for the next sample is r(k): shift it into the desired history
            self.x_ff = (np.concatenate([r, x_inv[:-self.p]]) if self.ny > 1 else r.copy()).tolist()
        u_ff = U * self.u_scale
        u = np.clip(u_ff + u_fb, self.u_min, self.u_max)
        self.u_ff, self.converged, self.nr_iterations, self.nr_residual = u_ff.tolist(), ok, it, res
        self.u = u.tolist()
        u_prev = u / self.u_scale
        self.u_prev = u_prev.tolist()
        # the model's prediction of the next output for the input just chosen
        self.y_next = m.output(x, u_prev).tolist()

    def _rbf_args(self, x: list) -> list:
        """``-|x - c_i|^2 / (2 width^2)`` for each centre; the squares summed as numpy's einsum sums them for
        up to 6 elements (two interleaved partial sums, even and odd indices, then added)."""
        k = -self.model.rbf._k
        out = []
        for c in self._centres:
            s0 = s1 = 0.0
            for i, (ci, xi) in enumerate(zip(c, x)):
                d = ci - xi
                if i & 1:
                    s1 += d * d
                else:
                    s0 += d * d
            out.append(k * (s0 + s1))
        return out

    def _poly2(self, P: list) -> list:
        """``sum_j A_j U^j`` for p = 2 from the powers ``P[j] = U^(j+1)``, in einsum's order (each row's
        two products added, then summed over j)."""
        o1 = o2 = 0.0
        for (r1, r2), (q1, q2) in zip(self.model.Al, P):
            o1 += r1[0] * q1 + r1[1] * q2
            o2 += r2[0] * q1 + r2[1] * q2
        return [o1, o2]

    def _step_floats(self, r: list, y: list, u_fb: list) -> None:
        """:meth:`_step_arrays` for p = 2 on floats: the same operations on the same numbers.

        numpy is kept where its result is not that of plain float arithmetic: ``exp`` and
        ``U**j`` (SIMD implementations that differ from ``math`` in the last bit), the products
        ``W Phi``, ``L x`` and ``|Psi|^2`` (BLAS, with fused multiply-adds) and the spectral norm
        (LAPACK's SVD).  ``Y_m(t)`` is the prediction ``y_next`` of the last sample (the same
        model at the same ``x`` and ``U(t-1)``), with its ``Phi(x)`` and powers of ``U(t-1)``.
        """
        m = self.model
        p, ny = 2, self.ny
        if not self.started:
            self.started = True
            x = y * ny                            # the plant is taken to rest at the first sample
            self.x_ff = list(x)
            self.y_m = list(y)
            self.err = [0.0, 0.0]
        else:
            x, U, phi, P = self.x, self.u_prev, self._phi, self._P
            # 1-2: model output for this sample (the last prediction) and the a priori error
            y_m = self.y_next
            err = [y[0] - y_m[0], y[1] - y_m[1]]
            # 3: nLMS update (eqs 7-8) at the rate of eq. (38) or the constant rate;
            # Psi = [Phi; x (a0_linear); U; U^2; ...] (eq. 27), J = sum_j j A_j diag(U^(j-1)) (eq. 37)
            psi = phi + x + [v for row in P for v in row] if m.a0_linear else phi + [v for row in P for v in row]
            psi = np.array(psi)
            d1, d2 = [1.0], [1.0]                 # j U^(j-1), U^0 = 1 and U^1 = U exactly as numpy's pow
            for j in range(1, m.M):
                q1, q2 = P[j - 1]
                d1.append((j + 1.0) * q1)
                d2.append((j + 1.0) * q2)
            a = b = c = dd = 0.0
            for (r1, r2), e1, e2 in zip(m.Al, d1, d2):
                a += r1[0] * e1
                b += r1[1] * e2
                c += r2[0] * e1
                dd += r2[1] * e2
            if self.rate == 0:                    # |y'| only for the diagnostics: formed when read
                self._J, self._dy = (a, b, c, dd), None
                self.mubar = self.mu
                self.eta = 1.0 / (self.eps + float(psi @ psi))
            else:
                dy = float(_svd_values(np.array([[a, b], [c, dd]]))[0])
                self.mubar, _, self.dy, self.eta = self._rate(dy, float(psi @ psi))
            self._rated = True
            mu_raw = self.mubar * self.eta
            if self.learn and mu_raw != 0.0:
                g1, g2 = mu_raw * err[0], mu_raw * err[1]
                z = 0.0                           # sum of (v - v) over the new values: 0 iff all are finite
                for rows, v in ((m.Wl, phi), (m.Ll, x)) if m.a0_linear else ((m.Wl, phi),):
                    w1, w2 = rows
                    for k, vk in enumerate(v):
                        a, b = w1[k] + g1 * vk, w2[k] + g2 * vk
                        w1[k], w2[k] = a, b
                        z += (a - a) + (b - b)
                for (r1, r2), (q1, q2) in zip(m.Al, P):
                    a, b, c, d = r1[0] + g1 * q1, r1[1] + g1 * q2, r2[0] + g2 * q1, r2[1] + g2 * q2
                    r1[0], r1[1], r2[0], r2[1] = a, b, c, d
                    z += (a - a) + (b - b) + (c - c) + (d - d)
                if z != 0.0:
                    raise ModelError("U-model parameters diverged (non-finite); lower the learning rate")
            self.y_m, self.err = list(y_m), err
            # new regressor: [Y(t); Y(t-1); ...]
            x = y + x[:-p] if ny > 1 else list(y)
        self.x = x
        # 4: feedforward by Newton-Raphson on F(U) = R (eqs 10-16), warm-started; A0 from the
        # desired output history (feedforward) or from the measured one (one-step-ahead inverse).
        # Phi of the inverse's history and of the new regressor in one exp.
        x_inv = self.x_ff if self.ff_from_reference else x
        n = len(self._centres)
        if self.ff_from_reference:
            e = np.exp(self._rbf_args(x_inv) + self._rbf_args(x))
            phi_inv, phi = e[:n].copy(), e[n:].copy()
        else:
            phi_inv = phi = np.exp(self._rbf_args(x))
        W = np.array(m.Wl)
        a0_inv, a0 = (W @ phi_inv).tolist(), (W @ phi).tolist()
        if m.a0_linear:
            L = np.array(m.Ll)
            b_inv, b = (L @ np.array(x_inv)).tolist(), (L @ np.array(x)).tolist()
            a0_inv = [a0_inv[0] + b_inv[0], a0_inv[1] + b_inv[1]]
            a0 = [a0[0] + b[0], a0[1] + b[1]]
        s = self.u_scale
        U, ok, it, res = self.inverse.solve_floats(m.Al, a0_inv, r, [self.u_ff[0] / s, self.u_ff[1] / s])
        if self.ff_from_reference:
            # desired output for the next sample is r(k): shift it into the desired history
            self.x_ff = r + x_inv[:-p] if ny > 1 else list(r)
        u_ff = [U[0] * s, U[1] * s]
        lo, hi = self.u_min, self.u_max
        u = [min(max(u_ff[i] + u_fb[i], float(lo[i])), float(hi[i])) for i in range(p)]   # clip
        self.u_ff, self.converged, self.nr_iterations, self.nr_residual = u_ff, ok, it, res
        self.u = u
        self.u_prev = [u[0] / s, u[1] / s]
        # the model's prediction of the next output for the input just chosen, with what the next
        # sample reuses (Phi(x), the powers of U(t-1))
        self._P = P = (np.array(self.u_prev)[None, :] ** self._jcol).tolist()
        self._phi = phi.tolist()
        F = self._poly2(P)
        self.y_next = [a0[0] + F[0], a0[1] + F[1]]
