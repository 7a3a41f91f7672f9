"""Shafiq & Butt 2011 [SB11]: the algorithm cores, without FMI.

HONN (eqs. 1-8), the U-model regrouping (eqs. 13-16, 19-20), the safeguarded
Newton-Raphson inverse (eqs. 17, 21-24), the IMC's timing (Figs. 1, 3), the
backstepping baseline (eqs. 35-37) and the three plants (eqs. 32-34, 38), each
against an independent computation (numpy/scipy) or a closed-form property.
"""
from __future__ import annotations

import math

import numpy as np
from bits import same
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from aicosim.core import ModelError
from aicosim.controllers.honn_backstepping import AdaptiveBackstepping, phi_eq38
from aicosim.controllers.honn_umodel import HONN, HONNUModelIMC, honn_terms, newton_umodel
from aicosim.plants.honn_plants import (DCMotorSpeed, Hammerstein, ScalarNonlinear, dc_motor_coefficients,
                                dc_motor_coefficients_as_printed, hammerstein_x, scalar_rhs)

from aicosim.experiments.honn import MOTOR, cores         # MOTOR: docs/models.md#dc-motor-speed-model candidate set
from aicosim.reproducing import Context


@pytest.fixture(scope="module")
def eq34(tmp_path_factory):
    """The numbers of the experiment ``honn.cores`` (docs/reproduction.md), computed once and asserted below."""
    return cores(Context({}, {}, tmp_path_factory.mktemp("honn_cores"), None))


# ----------------------------------------------------------------------------- HONN and U-model
def test_honn_terms_are_the_20_terms_of_eq18_in_its_order():
    E = honn_terms(3, 3)
    names = ["".join(str(i + 1) * e for i, e in enumerate(row)) or "0" for row in E]
    assert names == ["0", "1", "2", "3", "11", "12", "13", "22", "23", "33",
                     "111", "112", "113", "122", "123", "133", "222", "223", "233", "333"]
    h = HONN(3, 3, seed=4)
    x = np.array([0.3, -0.7, 1.1])
    v = h.features(x)
    expect = [math.prod(x[int(c) - 1] for c in n) if n != "0" else 1.0 for n in names]
    np.testing.assert_allclose(v, expect, rtol=1e-15)
    assert 0.0 <= h.w.min() and h.w.max() <= 1.0          # U(0, 1), Sec. 4.1
    assert np.array_equal(HONN(3, 3, seed=4).w, h.w)      # the seed decides
    assert not np.array_equal(HONN(3, 3, seed=5).w, h.w)


@pytest.mark.parametrize("n, order", [(1, 1), (1, 4), (2, 2), (3, 3), (4, 3), (3, 5), (2, 7), (5, 4)])
def test_regrouping_reproduces_the_honn_output_exactly(n, order):
    """sum_j alpha_j(x_2..x_n) x_1^j == HONN(x), for any order and input count (eqs. 13-16)."""
    rng = np.random.default_rng(10 * n + order)
    h = HONN(n, order, seed=n + order)
    h.w = rng.normal(size=h.n_terms)
    worst = 0.0
    for _ in range(50):
        x = rng.uniform(-1.5, 1.5, size=n)
        alpha = h.regroup(x)
        assert alpha.shape == (order + 1,)
        poly = sum(alpha[j] * x[0] ** j for j in range(order + 1))
        ref = h.output(x)
        worst = max(worst, abs(poly - ref) / max(1.0, abs(ref)))
        # alpha does not depend on x_1
        x2 = x.copy()
        x2[0] = rng.uniform(-2, 2)
        np.testing.assert_array_equal(h.regroup(x2), alpha)
    assert worst <= 1e-12


def test_regrouping_for_n3_order3_matches_eq20_written_out():
    """Eq. (20) with the weight indices the printed version shifts (see the module docstring)."""
    h = HONN(3, 3, seed=2)
    names = ["0", "1", "2", "3", "11", "12", "13", "22", "23", "33",
             "111", "112", "113", "122", "123", "133", "222", "223", "233", "333"]
    w = dict(zip(names, h.w))
    u2, u3 = 0.4, -0.9                                  # u(t-2), u(t-3)
    a = h.regroup(np.array([123.0, u2, u3]))
    a0 = (w["0"] + w["2"] * u2 + w["3"] * u3 + w["22"] * u2 ** 2 + w["23"] * u2 * u3 + w["33"] * u3 ** 2
          + w["222"] * u2 ** 3 + w["223"] * u2 ** 2 * u3 + w["233"] * u2 * u3 ** 2 + w["333"] * u3 ** 3)
    a1 = (w["1"] + w["12"] * u2 + w["13"] * u3 + w["122"] * u2 ** 2 + w["123"] * u2 * u3
          + w["133"] * u3 ** 2)
    a2 = w["11"] + w["112"] * u2 + w["113"] * u3
    a3 = w["111"]
    np.testing.assert_allclose(a, [a0, a1, a2, a3], rtol=1e-14)


def test_gradient_rule_eqs4_5_and_its_contraction_factor():
    """w <- w + eta (y - y_M) v; the error on the same pair shrinks by (1 - eta |v|^2)."""
    h = HONN(3, 3, eta=0.3, seed=7)
    x = np.array([0.2, -0.1, 0.3])
    v = h.features(x)
    w0 = h.w.copy()
    y = 1.7
    e_prior = h.learn(x, y)
    np.testing.assert_allclose(h.w, w0 + 0.3 * (y - w0 @ v) * v, rtol=1e-15)
    e_post = y - h.output(x)
    np.testing.assert_allclose(e_post, (1 - 0.3 * (v @ v)) * e_prior, rtol=1e-12)
    assert h.last_gain == pytest.approx(0.3 * (v @ v))


def _vectorised(E, order, w, x):
    """Eqs. (6)-(8) and (13)-(16) as numpy arrays (powers, products along each term, bincount by the power
    of x_1): the reference of the HONN's written-out evaluation."""
    P = np.asarray(x, dtype=float)[:, None] ** np.arange(order + 1)[None, :]
    cols = np.arange(E.shape[1])[None, :]
    v = np.multiply.reduce(P[cols, E], axis=1)
    P[0, :] = 1.0
    rest = np.multiply.reduce(P[cols, E * (cols > 0)], axis=1)
    return v, np.bincount(E[:, 0], weights=w * rest, minlength=order + 1)


@pytest.mark.parametrize("n, order", [(1, 1), (3, 3), (4, 3), (2, 5), (3, 7)])
def test_written_out_terms_equal_the_vectorised_equations_bit_for_bit(n, order):
    """The HONN evaluates its terms from power rows, written out per (n, N): the same numbers as numpy's."""
    rng = np.random.default_rng(n * 10 + order)
    h = HONN(n, order, seed=order)
    h.w = rng.normal(size=h.n_terms)
    for _ in range(100):
        x = rng.normal(size=n) * rng.uniform(0.01, 30.0, size=n)
        v, alpha = _vectorised(h.E, order, h.w, x)
        assert same(h.features(x), v) and same(h.regroup(x), alpha)
        assert same(h.output(x), float(h.w @ v))


# ----------------------------------------------------------------------------- Newton-Raphson
def _g(alpha, u, U):
    return sum(a * u ** j for j, a in enumerate(alpha)) - U


@pytest.mark.parametrize("seed", range(6))
def test_newton_finds_a_root_of_the_cubic_within_tolerance(seed):
    rng = np.random.default_rng(seed)
    alpha = rng.uniform(-1, 1, size=4)
    alpha[3] = rng.uniform(0.2, 1.0)                    # odd order, alpha_N != 0: a real root exists
    U = rng.uniform(-2, 2)
    res = newton_umodel(alpha, U, 0.0, mu=0.8, tol=1e-12, max_iter=200)
    assert res.converged and not res.limited
    assert abs(res.residual) <= 1e-12 and abs(_g(alpha, res.u, U)) <= 1e-12
    a = alpha.copy()
    a[0] -= U
    real = [z.real for z in np.roots(a[::-1]) if abs(z.imag) < 1e-9]
    assert min(abs(res.u - z) for z in real) < 1e-9     # it is one of numpy's roots


def test_newton_damping_mu_slows_convergence_and_mu1_is_plain_newton():
    alpha, U = [0.3, 1.2, -0.4, 0.5], 1.0
    fast = newton_umodel(alpha, U, 0.0, mu=1.0, tol=1e-12)
    slow = newton_umodel(alpha, U, 0.0, mu=0.5, tol=1e-12, max_iter=200)
    assert fast.converged and slow.converged
    assert fast.u == pytest.approx(slow.u, abs=1e-10)
    assert fast.iterations <= 6 < 20 < slow.iterations  # quadratic vs linear (factor 1 - mu)


def test_newton_steps_by_delta_where_the_derivative_vanishes_eq21():
    # g(u) = u^3 - 1e-3 has g'(0) = 0: plain Newton would divide by zero at the start
    res = newton_umodel([0.0, 0.0, 0.0, 1.0], 1e-3, 0.0, mu=0.8, delta=1e-2, tol=1e-14, max_iter=200)
    assert res.flat_steps >= 1 and res.converged
    assert res.u == pytest.approx(0.1, rel=1e-10)


def test_newton_applies_the_input_limit_when_the_root_is_outside():
    # monotone cubic, root at u = 2: outside [-1, 1] -> the upper limit, flagged
    alpha = [0.0, 1.0, 0.0, 0.5]                         # u + 0.5 u^3 = 6 at u = 2
    res = newton_umodel(alpha, 6.0, 0.0, u_min=-1.0, u_max=1.0)
    assert res.limited and not res.converged and res.u == 1.0
    assert res.residual == pytest.approx(_g(alpha, 1.0, 6.0))
    low = newton_umodel(alpha, -6.0, 0.5, u_min=-1.0, u_max=1.0)
    assert low.limited and low.u == -1.0
    inside = newton_umodel(alpha, 6.0, 0.0, u_min=-3.0, u_max=3.0)
    assert inside.converged and inside.u == pytest.approx(2.0, abs=1e-10)


def test_newton_without_a_real_root_returns_its_best_iterate():
    # even order: 1 + u^2 = 0 has no real root; best |g| found is returned, not converged
    res = newton_umodel([1.0, 0.0, 1.0], 0.0, 0.3, max_iter=40)
    assert not res.converged and not res.limited and res.iterations == 40
    assert abs(res.residual) >= 1.0 and res.residual == pytest.approx(1.0 + res.u ** 2)
    # and it is the best of the iterates: the plain iteration from 0.3 never gets |g| lower
    u, best = 0.3, math.inf
    for _ in range(41):
        best = min(best, 1 + u * u)
        d = 2 * u
        u = u + 1e-3 if abs(d) < 1e-9 else u - 0.8 * (1 + u * u) / d
    assert abs(res.residual) == pytest.approx(best, rel=1e-12)


def _newton_all_iterations(alpha, U, u0, mu, delta, deriv_tol, tol, max_iter, u_min, u_max):
    """Sec. 3.3 as newton_umodel's docstring states it, every iteration run (no end by a repeat); also says
    whether an iterate repeated as a fixed point or on a limit (the repeats newton_umodel ends at)."""
    a = [float(c) for c in alpha]
    a[0] -= U

    def g_dg(u):                                        # Horner, alpha_N first (the order of the core)
        g = dg = 0.0
        for c in reversed(a):
            dg = dg * u + g
            g = g * u + c
        return g, dg
    u = min(max(u0, u_min), u_max)
    best, flat, seen, repeat = (u, math.inf), 0, [u], None
    for it in range(max_iter + 1):
        g, dg = g_dg(u)
        if abs(g) < abs(best[1]):
            best = (u, g)
        if abs(g) <= tol:
            return (u, g, it, True, False, flat), repeat
        if it == max_iter:
            break
        if abs(dg) < deriv_tol:
            flat += 1
            up, dn = min(u + delta, u_max), max(u - delta, u_min)
            u_new = up if abs(g_dg(up)[0]) <= abs(g_dg(dn)[0]) else dn
        else:
            u_new = u - mu * g / dg
        if u_new > u_max or u_new < u_min:
            lim = u_max if u_new > u_max else u_min
            if u == lim:
                return (u, g, it + 1, False, True, flat), repeat
            u_new = lim
        if repeat is None and u_new in seen:
            repeat = "fixed point" if u_new == u else ("limit" if u_new in (u_min, u_max) else "cycle")
        seen.append(u_new)
        u = u_new
    return (*best, max_iter, False, False, flat), repeat


def test_newton_ending_at_a_repeated_iterate_gives_the_result_of_all_iterations():
    """newton_umodel stops once an iterate repeats (a fixed point short of tol, a limit visited before):
    the outcome of every field is that of running all max_iter iterations."""
    rng = np.random.default_rng(18)
    kinds = {}
    for case in range(600):
        order = (3, 3, 5, 2)[case % 4]
        scale = 10.0 ** rng.uniform(5, 8)               # large coefficients: tol below their rounding
        alpha = rng.normal(size=order + 1) * scale
        lo, hi = -rng.uniform(0.5, 2.0), rng.uniform(0.5, 2.0)
        u0 = (lo, hi, rng.uniform(lo, hi))[case % 3]
        u_root = rng.uniform(lo, hi)                    # a root in the range, or (U at random) perhaps none
        U = sum(c * u_root ** j for j, c in enumerate(alpha)) if case % 2 else rng.normal() * scale
        nr = dict(mu=rng.choice([0.8, 1.0, 0.5]), delta=1e-3, deriv_tol=1e-9, tol=1e-10, max_iter=50)
        res = newton_umodel(alpha, U, u0, u_min=lo, u_max=hi, **nr)
        ref, repeat = _newton_all_iterations(alpha, U, u0, u_min=lo, u_max=hi, **nr)
        assert (res.u, res.residual, res.iterations, res.converged, res.limited, res.flat_steps) == ref
        kinds[repeat] = kinds.get(repeat, 0) + 1
    # both ends are exercised (measured: 62 fixed points, 73 limit repeats of 600)
    assert kinds.get("fixed point", 0) > 30 and kinds.get("limit", 0) > 30


# ----------------------------------------------------------------------------- IMC timing
class _ExactPlant:
    """y(t) = 0.5 + 0.8 u(t-1) + 0.1 u(t-1)^3 + 0.2 u(t-2): inside the HONN's span (x = [u(t-1), u(t-2), u(t-3)])."""

    def __init__(self, slip: bool):
        self.slip = slip
        self.u = [0.0, 0.0, 0.0]                        # u(k), u(k-1), u(k-2) as seen by the plant

    def step(self, u):
        self.u = [u] + self.u[:-1]
        a, b = (self.u[1], self.u[2]) if self.slip else (self.u[0], self.u[1])
        return 0.5 + 0.8 * a + 0.1 * a ** 3 + 0.2 * b


def _imc_run(slip: bool, delay: int, n: int = 3000):
    c = HONNUModelIMC(delay=delay, seed=3, u_min=-1.0, u_max=1.0)
    p = _ExactPlant(slip)
    y = 0.5
    r = [0.6 + 0.3 * math.sin(2 * math.pi * k / 500) for k in range(n + 1)]
    ys, eps, pred = [], [], []
    for k in range(n):
        c.step(r[k], y)
        pred.append(c.y_M)
        y = p.step(c.u)
        ys.append(y)                                    # ys[k] = y(k+1)
        eps.append(c.eps)
    return np.array(r[:n]), np.array(ys), np.array(eps), np.array(pred)


def test_imc_with_the_right_delay_makes_y_of_t_plus_1_equal_r_of_t():
    """Eq. (31) with L = 1 and a plant inside the HONN's span: y(k+1) -> r(k)."""
    r, y, eps, pred = _imc_run(slip=False, delay=1)
    late = slice(2000, None)
    assert np.mean((y[late] - r[late]) ** 2) < 2e-7          # measured 4.8e-8
    assert np.sqrt(np.mean(eps[late] ** 2)) < 0.03            # measured 0.013 (IMC absorbs the rest)
    # the published y_M is the model's output for the next sample: y - y_M there is the next eps
    np.testing.assert_allclose(y[:-1] - pred[:-1], eps[1:], atol=1e-12)


def test_imc_one_sample_slip_breaks_it_and_delay2_repairs_it():
    """The plant sees u one sample late (what a Jacobi master does to the u connection)."""
    late = slice(2000, None)
    r, y, _, _ = _imc_run(slip=True, delay=1)
    slipped = np.mean((y[late] - r[late]) ** 2)
    r2, y2, _, _ = _imc_run(slip=True, delay=2)
    repaired = np.mean((y2[late][1:] - r2[late][:-1]) ** 2)  # now y(k+2) -> r(k)
    # broken: an rms error of a third of the reference's amplitude (0.3) or more, against 4.8e-8 with
    # the right delay; how badly depends on the trajectory, which rounding changes once it is
    # broken (measured 0.42 on the machine the committed numbers come from, 0.075 on an AMD EPYC, whose numpy kernels round
    # differently; seeds 1-8 here: 4e-7, 0.44, 0.075, 0.14, 0.24, 0.078, 7e-8, 0.63)
    assert slipped > 0.01
    assert repaired < 1e-4                                    # measured 1.6e-5


@pytest.mark.parametrize("kw", [dict(), dict(order=5, n_u=2, n_y=1, delay=2, eta=0.05, y_start=0.4)])
def test_imc_sample_equals_the_vectorised_honn_on_its_input_vectors(kw):
    """The IMC keeps the power rows of its histories and the model output of the previous sample (the
    a-priori output of this one): eps, the learnt weights, alpha and y_M are those of eqs. (4)-(8), (13)-(16)
    evaluated afresh on x_k, x_{k+d} and x_{k+1} (module docstring, Timing)."""
    c = HONNUModelIMC(seed=3, u_min=-1.0, u_max=1.0, **kw)
    p, y = _ExactPlant(False), 0.5
    d, nu, ny, E = c.d, c.n_u, c.n_y, c.honn.E
    for k in range(300):
        r = 0.6 + 0.3 * math.sin(2 * math.pi * k / 100)
        uh, w = list(c.uh), c.honn.w.copy()
        v_k = _vectorised(E, c.order, w, uh[d - 1:d - 1 + nu] + c.yh[d - 1:d - 1 + ny])[0]
        e = y - float(w @ v_k)
        c.step(r, y)
        assert c.eps == e
        assert same(c.honn.w, w + c.eta * e * v_k)
        x_ahead = [0.0] + uh[:nu - 1] + c.yh[:ny]
        assert same(c.alpha, _vectorised(E, c.order, c.honn.w, x_ahead)[1])
        v_next = _vectorised(E, c.order, c.honn.w, ([c.uh[0]] + uh)[d - 1:d - 1 + nu] + c.yh[d - 1:d - 1 + ny])[0]
        assert same(c.y_M, float(c.honn.w @ v_next))
        y = p.step(c.u)


# ----------------------------------------------------------------------------- plants
def test_hammerstein_against_the_recurrence_and_its_static_map():
    rng = np.random.default_rng(1)
    u = rng.uniform(-1, 1, size=200)
    p = Hammerstein(y0=0.3, u0=0.2)
    y = [p.step(v) for v in u]
    x = lambda v: 1 + v - v ** 2 + 0.2 * v ** 3          # noqa: E731 - eq. (33), cubic reading
    ref, yp, xp = [], 0.3, x(0.2)
    for v in u:
        yp = 0.5 * yp + x(v) + 0.1 * xp
        xp = x(v)
        ref.append(yp)
    np.testing.assert_allclose(y, ref, rtol=1e-14)
    # docs/models.md#hammerstein-plant: local max 1.283 at u = 0.613, steady state y = 2.2 x
    um = brentq(lambda v: 1 - 2 * v + 0.6 * v * v, 0.0, 1.0)
    assert um == pytest.approx(0.613, abs=1e-3) and hammerstein_x(um) == pytest.approx(1.283, abs=1e-3)
    q = Hammerstein()
    for _ in range(200):
        ys = q.step(0.3)
    assert ys == pytest.approx(2.2 * hammerstein_x(0.3), rel=1e-12)


def test_dc_motor_coefficients_poles_and_steady_state(eq34):
    # the candidate set is the core's declared default, and the core's K1..K5 are those of its parameters
    assert MOTOR == {k: DCMotorSpeed.params[k].default for k in MOTOR}
    k10 = dc_motor_coefficients(**MOTOR, Ts=0.01)
    assert np.array_equal(DCMotorSpeed(Ts=0.01).coefficients, k10)
    np.testing.assert_allclose(k10, [1.2816, -0.42023, -5.72e-4, 2.41e-4, 0.039045], rtol=2e-3)
    poles = np.roots([1.0, -k10[0], -k10[1]])
    np.testing.assert_allclose(sorted(poles, key=lambda z: z.imag), [0.641 - 0.098j, 0.641 + 0.098j], atol=1e-3)
    np.testing.assert_allclose(dc_motor_coefficients(**MOTOR, Ts=0.04),
                               [0.3437, -0.1534, -2.29e-3, 3.52e-4, 0.2281], rtol=2e-3)
    # the printed formulas: an unstable pole of 1.23 at Ts = 10 ms
    kp = dc_motor_coefficients_as_printed(**MOTOR, Ts=0.01)
    assert max(abs(np.roots([1.0, -kp[0], -kp[1]]))) == pytest.approx(1.229, abs=2e-3)
    # exact steady state (Ra D + K^2) w = K v - Ra xi w^2 (docs/models.md#dc-motor-speed-model: 54.8 rad/s at 220 V),
    # against the core's speed after 3000 samples at 220 V (experiment honn.cores)
    a, b, c = MOTOR["Ra"] * MOTOR["xi"], MOTOR["Ra"] * MOTOR["D"] + MOTOR["K"] ** 2, -MOTOR["K"] * 220.0
    w_ss = (-b + math.sqrt(b * b - 4 * a * c)) / (2 * a)
    assert eq34["honn.eq34.w_ss"] == pytest.approx(w_ss, rel=1e-10) and w_ss == pytest.approx(54.79, abs=0.01)


def test_dc_motor_discretisation_converges_to_the_continuous_motor(eq34):
    """Eq. (34) with the rebuilt K1..K5 against the continuous model it discretises (solve_ivp), over 0.4 s at
    150 V (experiment honn.cores: the largest error in % of 40 rad/s; the difference equation lags one sample)."""
    err10, err1 = eq34["honn.eq34.err10"] / 100.0, eq34["honn.eq34.err1"] / 100.0
    assert err10 < 0.06                 # measured 0.044 at Ts = 10 ms (relative to 40 rad/s)
    assert err1 < 0.007                 # measured 0.0049 at Ts = 1 ms: first order, error ~ Ts
    assert err1 < err10 / 5


def test_scalar_plant_rk4_matches_solve_ivp_with_held_input():
    rng = np.random.default_rng(2)
    h, n = 1e-3, 400
    u = rng.uniform(-0.3, 0.6, size=n)
    p = ScalarNonlinear(y0=0.4, substeps=2)
    y = np.array([p.step(v, h) for v in u])
    ref, yk = [], 0.4
    for v in u:
        s = solve_ivp(lambda t, x: [scalar_rhs(x[0], v)], (0, h), [yk], rtol=1e-12, atol=1e-14, method="DOP853")
        yk = float(s.y[0, -1])
        ref.append(yk)
    assert np.max(np.abs(y - np.array(ref))) < 1e-12    # measured ~1e-16 (RK4 error O(h^5) per step)
    # equilibria for u = 0 (docs/models.md#scalar-nonlinear-plant): +0.599 stable, -0.599 unstable, y'(0) = 0.230
    assert scalar_rhs(0.0, 0.0) == pytest.approx(0.2303, abs=1e-4)
    eq = brentq(lambda z: scalar_rhs(z, 0.0), 0.3, 1.0)
    assert eq == pytest.approx(0.599, abs=1e-3)
    assert brentq(lambda z: scalar_rhs(z, 0.0), -1.0, -0.3) == pytest.approx(-eq, abs=1e-12)


def test_scalar_plant_finite_escape_is_a_model_error_at_the_right_time():
    # held u = 0 from y(0) = -0.7, just below the unstable equilibrium: escape in finite time
    h, limit = 0.01, 1e3

    def escape(t, x):
        return x[0] + limit
    escape.terminal = True
    sol = solve_ivp(lambda t, x: [scalar_rhs(x[0], 0.0)], (0, 500), [-0.7], events=escape,
                    rtol=1e-10, atol=1e-12)
    t_esc = float(sol.t_events[0][0])
    p = ScalarNonlinear(y0=-0.7, substeps=20, y_limit=limit)
    with pytest.raises(ModelError, match="finite escape") as info:
        for _ in range(100000):
            p.step(0.0, h)
    assert p.t == pytest.approx(t_esc, abs=2 * h)       # it stops in the step that crosses -1e3
    assert "unstable equilibrium" in str(info.value)
    assert np.isfinite(p.y).all()


# ----------------------------------------------------------------------------- backstepping
def test_backstepping_law_and_lyapunov_decrease():
    """u = -c e + yd' - phi(y)'theta_hat; V = e^2/2 + theta~' Gamma^-1 theta~/2 does not grow."""
    c, G = 2.0, np.diag([0.5, 2.0])
    bs = AdaptiveBackstepping(c=c, Gamma11=G[0, 0], Gamma12=G[0, 1], Gamma22=G[1, 1], theta1_0=0.0, theta2_0=0.0)
    u = bs.step(1.0, 0.1, 0.4, 1e-3)
    e = 0.4 - 1.0
    assert u == pytest.approx(-c * e + 0.1)              # theta_hat = 0
    np.testing.assert_allclose(bs.theta, 1e-3 * (G @ phi_eq38(0.4)) * e, rtol=1e-14)

    theta = np.array([-0.1, -0.1])
    bs = AdaptiveBackstepping(c=c, Gamma11=G[0, 0], Gamma12=G[0, 1], Gamma22=G[1, 1], theta1_0=0.0, theta2_0=0.0)
    p = ScalarNonlinear(y0=0.2, substeps=1)
    h, y = 1e-3, 0.2
    Gi = np.linalg.inv(G)
    V = []
    for k in range(20000):
        t = k * h
        yd, dyd = 1 + 0.5 * math.sin(0.3 * t), 0.15 * math.cos(0.3 * t)
        th = theta - bs.theta
        V.append(0.5 * (y - yd) ** 2 + 0.5 * th @ Gi @ th)
        bs.step(yd, dyd, y, h)
        y = p.step(bs.u, h)
    V = np.array(V)
    assert np.max(np.diff(V)) < 1e-7                     # discrete O(h^2) effects only; measured 2.6e-8
    assert V[-1] < 0.1 * V[0]                            # measured 0.072 (theta~ need not vanish:
    #                                                      the reference is not persistently exciting)
