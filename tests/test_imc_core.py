"""Shafiq 2005 adaptive IMC: the cores, against independent computations (no FMI).

* the disturbance filter of App. A against ``scipy.signal.lfilter``; RLS with the filter
  on noise-free data converges to the same parameters;
* ``D(z)`` of Sec. 4 against the eigenvalues of the frozen closed loop built from the
  controller and plant code itself; eq. (7) against a dense polyval grid;
* the tracking floor the zero at -1.2 imposes: the least-squares order-p inverse
  against the closed form ``|z0|^-(L-d) sqrt(1 - |z0|^-2)`` for a white reference;
* the plants: PT326 ZOH model against docs/models.md#pt326-heating-process and cont2discrete, every
  continuous plant against ``solve_ivp`` at tight tolerance, the delayed hold.
"""
from __future__ import annotations

import math

import numpy as np
from bits import same
import pytest
from scipy.integrate import solve_ivp
from scipy.signal import butter, cont2discrete, lfilter

from aicosim.controllers.imc import (SHORT_DOT, AdaptiveIMC, DisturbanceFilter, RobustRLS, _add, _convolve, _dot,
                                     _plain_sum, _plain_sum_of_products, _sub, _sum, _trace, _unit_circle_moduli,
                                     closed_loop_polynomial, condition7_margin, dot_for, max_root_modulus,
                                     random_initial_estimates)
from aicosim.experiments.imc import ls_tracking_floor
from aicosim.plants.imc_plants import (ARMAPlant, CrouzetDCMotor, DelayedHold, HeatingProcess, PumpFlow, Setpoints,
                               pt326_discrete)

A_TRUE = np.array([1.0, 0.5, 0.1])      # [S05] eq. (8)
B_TRUE = np.array([1.0, 1.2])           # [S05] eq. (9)


def test_disturbance_filter_is_lfilter():
    b, a = butter(2, 0.3)
    x = np.random.default_rng(0).standard_normal(300)
    f = DisturbanceFilter(b, a)
    np.testing.assert_allclose([f(v) for v in x], lfilter(b, a, x), rtol=1e-12, atol=1e-14)


def test_rls_with_the_filter_on_noise_free_data_converges_to_the_plant():
    # A(q) y_f = B(q) u_f(k-d) holds for filtered signals when it holds for raw ones (LTI filters
    # commute), so the filtered regression of eq. (A3) must find the same parameters.
    rng = np.random.default_rng(1)
    u = rng.uniform(-1, 1, 4000)
    y = lfilter([0.0, 1.0, 1.2], A_TRUE, u)
    b, a = butter(2, 0.5)
    rls = RobustRLS(2, 1, 1, filter_D=b, filter_F=a, delta=1e4, cov_max=1e8)
    for k in range(u.size):
        rls.update(y[k], u[k - 1] if k else 0.0)
    np.testing.assert_allclose(rls.alpha, [0.5, 0.1, 1.0, 1.2], atol=1e-4)   # measured 1.1e-5


def test_rls_forgetting_and_covariance_bound():
    # lambda < 1 with no excitation winds the covariance up; the trace bound holds it at cov_max
    rls = RobustRLS(2, 1, 1, lam=0.9, delta=10.0, cov_max=100.0)
    for _ in range(200):
        rls.update(0.0, 0.0)
    assert np.trace(rls.Gamma) == pytest.approx(100.0, rel=1e-12)
    assert rls.counts["covariance bound"] > 150
    rls2 = RobustRLS(2, 1, 1, lam=0.9, delta=10.0, cov_max=1e9, reset_every=50)
    for _ in range(100):
        rls2.update(0.0, 0.0)
    np.testing.assert_array_equal(rls2.Gamma, 10.0 * np.eye(4))              # reset at k = 100


def _frozen_loop_matrix(c: AdaptiveIMC, plant: ARMAPlant) -> np.ndarray:
    """Transition matrix of the frozen (non-adapting) loop, from the controller and plant code."""
    def get():
        return np.concatenate((c.uh, c.yh, c.v, plant.y_hist, plant.u_hist))

    def put(x):
        i = 0
        for arr in (c.uh, c.yh, c.v, plant.y_hist, plant.u_hist):     # lists and arrays
            arr[:] = x[i:i + len(arr)].tolist()
            i += len(arr)

    n = get().size
    M = np.zeros((n, n))
    for j in range(n):
        x = np.zeros(n)
        x[j] = 1.0
        put(x)
        c.step(0.0, plant.y_hist[0])
        plant.step(c.u)
        M[:, j] = get()
    return M


def test_closed_loop_polynomial_roots_are_the_frozen_loop_eigenvalues():
    rng = np.random.default_rng(4)
    ahat = np.array([0.45, 0.13])
    bhat = np.array([0.9, 1.3])
    W = rng.uniform(-0.4, 0.4, 7)
    c = AdaptiveIMC(n=2, m=1, d=1, p=6, L=3, alpha0=np.concatenate((ahat, bhat)), w0=W,
                    adapt_model=False, adapt_inverse=False)
    plant = ARMAPlant(a=A_TRUE[1:], b=B_TRUE, d=1)
    eig = np.linalg.eigvals(_frozen_loop_matrix(c, plant))
    Dz = closed_loop_polynomial(A_TRUE, B_TRUE, 1, np.r_[1.0, ahat], bhat, 1, W)
    roots = np.roots(Dz)
    # every root of D(z) is an eigenvalue of the loop; the other eigenvalues are 0 (delay lines)
    for z in roots:
        assert np.min(np.abs(eig - z)) < 1e-8
    assert max_root_modulus(Dz) == pytest.approx(np.max(np.abs(eig)), rel=1e-9)
    assert np.sum(np.abs(eig) > 1e-6) == np.sum(np.abs(roots) > 1e-6)


def test_core_keeps_the_delayed_reference_and_diagnoses_every_nth_sample():
    """The core holds all of the controller's state: r(k+1-L) for the output after the sample, and
    the closed-loop diagnosis of [S05] Sec. 4 with the true plant, refreshed every diag_every samples."""
    alpha0, w0 = random_initial_estimates(2, 1, 6, seed=3, scale=0.1, gain=0.5)
    again = random_initial_estimates(2, 1, 6, seed=3, scale=0.1, gain=0.5)
    assert np.array_equal(alpha0, again[0]) and np.array_equal(w0, again[1]) and len(w0) == 7
    L = 4
    c = AdaptiveIMC(n=2, m=1, d=1, p=6, L=L, alpha0=alpha0, w0=w0, plant_known=True, plant_a=A_TRUE[1:],
                    plant_b=B_TRUE, plant_d=1, diag_every=3)
    plant = ARMAPlant(a=A_TRUE[1:], b=B_TRUE, d=1)
    r = np.random.default_rng(6).uniform(-1.0, 1.0, 30)
    y, rho_then = 0.0, c.rho               # diagnosed once at construction
    for k in range(30):
        c.step(r[k], y)
        assert c.r_delayed == (r[k + 1 - L] if k + 1 >= L else 0.0)
        if (k + 1) % 3 == 0:        # just diagnosed: rho from the current estimates and taps, independently
            Dz = closed_loop_polynomial(A_TRUE, B_TRUE, 1, np.r_[1.0, c.rls.a], c.rls.b, 1, c.inv.W)
            assert c.rho == max_root_modulus(Dz)
            rho_then = c.rho
        else:                       # in between, the last diagnosis is held
            assert c.rho == rho_then
        y = plant.step(c.u)
    assert c.k == 30


def test_condition7_margin_against_a_dense_grid():
    rng = np.random.default_rng(5)
    A, Ah = A_TRUE, np.r_[1.0, 0.4, 0.15]
    B, Bh = B_TRUE, np.array([1.1, 1.0])
    Q = rng.uniform(-0.3, 0.3, 11)
    w = np.linspace(0, math.pi, 20001)
    zi = np.exp(-1j * w)

    def ev(c):
        return np.polyval(np.asarray(c)[::-1], zi)

    dense = np.min(np.abs(ev(A) * ev(Ah)) - np.abs(ev(Q) * (ev(Ah) * ev(B) - ev(A) * ev(Bh))))
    assert condition7_margin(A, B, 1, Ah, Bh, Q) == pytest.approx(dense, abs=2e-4)


@pytest.mark.parametrize("L", [1, 4, 8])
def test_tracking_floor_of_the_zero_at_minus_1_2(L):
    # E(z) = z^-L - P Q vanishes nowhere it need not, but at the plant zero z0 = -1.2 it must equal
    # z0^-L, and its first d coefficients are fixed; min ||E||_2 under E(z0) = z0^-L with e_0 = 0 is
    # |z0|^-(L-d) sqrt(1 - |z0|^-2) (Cauchy-Schwarz), the floor for a white reference and p -> inf.
    r = np.random.default_rng(7).standard_normal(20000)
    z0 = 1.2
    bound = z0 ** -(L - 1) * math.sqrt(1 - z0 ** -2)
    floor = ls_tracking_floor(r, 30, L)
    assert floor == pytest.approx(bound, rel=0.03)          # measured +1.2 % (seeds 8, 9: -0.1 %, +2.4 %)
    assert ls_tracking_floor(r, 4, L) > floor                # a short inverse cannot reach it


def test_pt326_discrete_model_matches_models_md_and_cont2discrete():
    a, b, d = pt326_discrete(0.85, 0.4, 0.15, 0.2, 0.1)
    # docs/models.md#pt326-heating-process: y(k) = 1.29222 y(k-1) - 0.39985 y(k-2) + 0.05267 u(k-3) + 0.03881 u(k-4)
    np.testing.assert_allclose([-a[0], -a[1], b[0], b[1]], [1.29222, -0.39985, 0.05267, 0.03881], atol=6e-6)
    assert d == 3
    num, den, _ = cont2discrete(([0.85], np.polymul([0.4, 1], [0.15, 1])), 0.1, method="zoh")
    np.testing.assert_allclose(den, [1.0, a[0], a[1]], rtol=1e-12)
    np.testing.assert_allclose(np.trim_zeros(num[0], "f"), b, rtol=1e-10)


def test_delayed_hold_pieces():
    dh = DelayedHold(0.25, u0=0.0)
    segs = [dh.segments(float(k + 1), 0.1) for k in range(5)]
    # theta = 2.5 h: over step k the input is u_{k-3} for the first half, u_{k-2} for the second
    assert segs[0] == [(pytest.approx(0.05), 0.0), (pytest.approx(0.05), 0.0)]
    assert segs[3] == [(pytest.approx(0.05), 1.0), (pytest.approx(0.05), 2.0)]
    assert segs[4] == [(pytest.approx(0.05), 2.0), (pytest.approx(0.05), 3.0)]
    whole = DelayedHold(0.2)
    assert [whole.segments(float(k + 1), 0.1) for k in range(4)][3] == [(0.1, 2.0)]


def _held_input_reference(rhs, x0, inputs, h, theta, u0=0.0, rtol=1e-11, atol=1e-12, max_step=np.inf):
    """solve_ivp over a held (and delayed by theta) input sequence; returns the state at every step."""
    out = []
    x = np.array(x0, dtype=float)
    times = np.arange(len(inputs) + 1) * h
    switch = np.concatenate((times[:-1] + theta, [np.inf]))

    def u_at(t):
        j = np.searchsorted(switch, t + 1e-13, side="right") - 1
        return inputs[j] if j >= 0 else u0

    for k in range(len(inputs)):
        t0, t1 = times[k], times[k + 1]
        cuts = [t0] + [s for s in switch if t0 < s < t1] + [t1]
        for a, b in zip(cuts[:-1], cuts[1:]):
            ua = u_at(0.5 * (a + b))
            x = solve_ivp(lambda t, z: rhs(z, ua), (a, b), x, method="DOP853", rtol=rtol, atol=atol,
                          max_step=max_step).y[:, -1]
        out.append(x.copy())
    return np.array(out)


def test_heating_exact_zoh_with_fractional_delay_and_rk4_with_drift_match_solve_ivp():
    rng = np.random.default_rng(2)
    u = rng.uniform(0, 10, 40)
    for drift in (False, True):
        plant = HeatingProcess(theta=0.25, drift=drift, substeps=20)
        got = []
        for v in u:
            plant.step(v, 0.1)
            got.append(plant.x.copy())
        ref_plant = HeatingProcess(theta=0.25, drift=drift)
        ref = _held_input_reference(ref_plant.rhs, [0.0, 0.0], u, 0.1, 0.25)
        err = np.max(np.abs(np.array(got) - ref))
        assert err < (1e-11 if not drift else 1e-7), (drift, err)   # measured 2e-13 (exact), 2.8e-8 (RK4)


def test_heating_step_response_matches_the_derived_times():
    # docs/models.md#pt326-heating-process: 10 %, 63 % and 90 % of the final value at 0.33, 0.77 and 1.31 s (theta included)
    plant = HeatingProcess(K=0.85, theta=0.2, tau1=0.4, tau2=0.15)
    t = np.arange(1, 401) * 0.005
    y = np.array([plant.step(1.0, 0.005) for _ in t]) / 0.85
    for frac, when in ((0.10, 0.33), (0.63, 0.77), (0.90, 1.31)):
        assert t[np.argmax(y >= frac)] == pytest.approx(when, abs=0.011)


def test_dc_motor_rk4_matches_solve_ivp_and_the_derived_constants():
    rng = np.random.default_rng(3)
    v = rng.uniform(0, 24, 30)
    m = CrouzetDCMotor(substeps=20)
    got = []
    for x in v:
        m.step(x, 0.01)
        got.append(m.x.copy())
    ref = _held_input_reference(CrouzetDCMotor().rhs, [0.0, 0.0], v, 0.01, 0.0)
    scale = np.max(np.abs(ref), axis=0)
    assert np.max(np.abs(np.array(got) - ref) / scale) < 1e-6       # measured 1.1e-7
    # tau_m = R J / Ke^2 = 21 ms (docs/models.md#crouzet-dc-motor): 63 % of the no-friction speed change after ~21 ms
    m = CrouzetDCMotor(B=0.0, Tc=0.0, tau_t=0.0)
    t = np.arange(1, 601) * 5e-4
    w = np.array([(m.step(24.0, 5e-4), m.x[0])[1] for _ in t])
    assert w[-1] == pytest.approx(24.0 / 0.052, rel=1e-3)            # no-load 4407 rpm at 24 V
    assert t[np.argmax(w >= 0.632 * 24.0 / 0.052)] == pytest.approx(0.0214, abs=6e-4)
    assert CrouzetDCMotor().outputs()[0] == 0.0


def test_pump_rk4_matches_solve_ivp_and_its_static_map():
    p = PumpFlow(substeps=20, Q_min=0.0)      # the stall threshold makes the right-hand side discontinuous
    assert p.q_static(2.0) == 0.0 and p.q_static(30.0) == 5.0          # dead zone and saturation
    assert p.q_static(13.5) == pytest.approx(2.5)
    v = np.concatenate((np.full(40, 14.0), np.full(40, 20.0), np.full(20, 9.0)))
    got = []
    for x in v:
        p.step(x, 0.01)
        got.append(p.x.copy())
    q = PumpFlow(Q_min=0.0)
    ref = _held_input_reference(lambda z, vv: q.rhs(z, q.q_static(vv)), [0.0, 0.0, 0.0], v, 0.01, 0.02,
                                rtol=1e-10, atol=1e-10, max_step=2e-4)
    got = np.array(got)
    assert np.max(np.abs(got[:, :2] - ref[:, :2])) < 1e-7               # measured 6e-14 (Q), 9e-9 (y)
    # below the turbine's minimum flow the F/V output decays to zero
    p2 = PumpFlow(Q_min=0.25)
    for _ in range(300):
        p2.step(3.2, 0.01)                                             # Q_ss = 0.05 L/min < Q_min
    assert p2.x[0] == pytest.approx(5.0 * 0.2 / 21.0, rel=1e-6) and abs(p2.outputs()[0]) < 1e-6


def test_arma_plant_is_lfilter_and_setpoints_cycle():
    rng = np.random.default_rng(6)
    u = rng.standard_normal(100)
    p = ARMAPlant(a=[0.5, 0.1], b=[1.0, 1.2], d=2)
    y = [p.step(x) for x in u]
    # step(u(k)) returns y(k+1); with d = 2, y = (q^-2 B / A) u
    np.testing.assert_allclose(y[:-1], lfilter([0, 0, 1.0, 1.2], A_TRUE, u)[1:], rtol=1e-12, atol=1e-14)
    s = Setpoints(levels=[1.0, -1.0, 3.0], n_levels=3, hold=2.0)
    assert [s.level(t) for t in (0.0, 1.999, 2.0, 4.0, 6.0 - 1e-12, 6.0)] == [1.0, 1.0, -1.0, 3.0, 1.0, 1.0]
    assert Setpoints(levels=[1.0, 2.0], n_levels=2, hold=1.0, repeat=False).level(10.0) == 2.0


# ----------------------------------------------------- the plain-float forms (issue 18) against the vectorised ones
def test_rls_nlms_and_diagnosis_equal_their_vectorised_equations_to_the_bit():
    """The cores compute in plain floats around numpy's dot products; the results must be those of
    eqs. A3-A4, B1 and Sec. 4 written with numpy arrays, bit for bit (so every loop's CSV is kept)."""
    rng = np.random.default_rng(11)
    for n, m, d, p in ((2, 1, 1, 10), (2, 2, 3, 9), (4, 4, 2, 30), (1, 0, 1, 0)):
        npar = n + m + 1
        cov = 20.0 * npar                          # well below trace(Gamma(0)): the bound acts
        rls = RobustRLS(n, m, d, lam=0.98, mu=0.7, delta=50.0, cov_max=cov)
        alpha, G = np.zeros(npar), 50.0 * np.eye(npar)
        yf, uf = np.zeros(n), np.zeros(d + m)
        c = AdaptiveIMC(n=n, m=m, d=d, p=p, L=p + 1 if p else 1, seed=2)
        W, phi = c.inv.W.copy(), np.zeros(p + 1)
        for _ in range(200):
            y, u = rng.standard_normal(2)
            uf = np.r_[u, uf[:-1]]
            X = np.concatenate((-yf, uf[d - 1:]))                                     # eq. A3
            GX = G @ X
            e = alpha @ X - y
            alpha = alpha - (0.7 / (1.0 + X @ GX)) * GX * e                          # eq. A4
            G = (G - np.outer(GX, GX) / (0.98 + X @ GX)) / 0.98
            G = 0.5 * (G + G.T)
            if np.trace(G) > cov:
                G *= cov / np.trace(G)
            yf = np.r_[y, yf[:-1]][:n]
            assert same(rls.update(y, u), alpha) and same(rls.Gamma, G)
            x, target = rng.standard_normal(2)
            phi = np.r_[x, phi[:-1]]
            W = W + (c.inv.mu / (c.inv.epsilon + phi @ phi)) * (target - W @ phi) * phi     # eq. B1
            assert same(c.inv.update(x, target), W)
            assert c.inv.within(0.5) == (np.max(np.abs(W)) <= 0.5)
        assert rls.counts["covariance bound"] > 0                      # the trace bound was exercised
    for N in range(1, 10):                                              # the covariance's trace is numpy's
        for _ in range(200):
            G = rng.standard_normal((N, N)) * 10.0 ** rng.integers(-6, 6, (N, N))
            assert same(_trace(G), np.trace(G))
    # the diagnosis with the model in the plant's place is the general formula with A, B = Ahat, Bhat
    # (with the true plant: its delay other than the model's, and equal to it, the case of the loops)
    for plant in ({}, dict(plant_known=True, plant_a=(0.5, 0.1, 0.0, 0.0), plant_b=(1.0, 1.2, 0, 0, 0), plant_d=2),
                  dict(plant_known=True, plant_a=(0.5, 0.1, 0.0, 0.0), plant_b=(1.0, 1.2, 0, 0, 0), plant_d=1)):
        c = AdaptiveIMC(n=2, m=1, d=1, p=8, L=4, seed=5, **plant)
        for k in range(60):
            c.step(1.0 if k % 10 < 5 else -1.0, float(rng.standard_normal()))
            Ah, Bh, Q = np.r_[1.0, c.rls.a], np.array(c.rls.b), c.inv.W
            # the core's A = [1, plant_a] keeps plant_a's trailing zeros (they set convolve's order)
            A, B, dp = ((np.r_[1.0, 0.5, 0.1, 0.0, 0.0], np.array([1.0, 1.2]), plant["plant_d"]) if plant
                        else (Ah, Bh, 1))
            Dz = np.trim_zeros(closed_loop_polynomial(A, B, dp, Ah, Bh, 1, Q), "b")
            c7 = (condition7_margin(A, np.r_[0.0, 0.0, B], 0, Ah, np.r_[0.0, Bh], Q) if dp == 2
                  else condition7_margin(A, B, 1, Ah, Bh, Q))
            comp = np.zeros((Dz.size - 1, Dz.size - 1))
            comp[0] = -Dz[1:] / Dz[0]
            comp[np.arange(1, Dz.size - 1), np.arange(Dz.size - 2)] = 1.0
            assert c.diagnose() == (np.max(np.abs(np.linalg.eigvals(comp))), max_root_modulus(Ah), c7)


def test_short_dot_products_and_sums_in_order_are_numpys():
    """The lists of the cores are summed by ``_dot`` and ``_sum`` (issue 18): numpy's ``ndarray.dot``
    of fewer than 16 elements (OpenBLAS ``ddot`` below its SIMD kernel) and numpy's sum of fewer
    than 8 (below its pairwise summation), to the bit; the loops of Python >= 3.12 (whose ``sum``
    compensates) are the same numbers."""
    rng = np.random.default_rng(21)
    for k in range(3000):
        n = k % SHORT_DOT
        x = rng.standard_normal(n) * 10.0 ** rng.integers(-8, 8, n)
        y = rng.standard_normal(n) * 10.0 ** rng.integers(-8, 8, n)
        expected = float(x.dot(y))
        assert same(_dot(x.tolist(), y.tolist()), expected)
        assert _plain_sum_of_products(x.tolist(), y.tolist()) == _dot(x.tolist(), y.tolist())
        if n < 8:
            assert same(_sum(x.tolist()), np.sum(x)) and _plain_sum(x.tolist()) == _sum(x.tolist())
    assert _dot([], []) == 0.0 and _sum([]) == 0.0
    for n in (1, 15, 16, 20, 31):                   # longer vectors take numpy's ddot itself
        x, y = rng.standard_normal(n), rng.standard_normal(n)
        assert same(dot_for(n)(x.tolist(), y.tolist()), float(x.dot(y)))


def test_diagnosis_helpers_are_the_numpy_functions_they_replace():
    """``_convolve``, ``_sub`` and ``_unit_circle_moduli`` (issue 18) give numpy.convolve, ``_add(x, -y)``
    and ``abs(rfft(c, 512))`` of each polynomial, to the bit (the same numpy kernels)."""
    rng = np.random.default_rng(22)
    for k in range(500):
        a = rng.standard_normal(1 + k % 19) * 10.0 ** rng.integers(-4, 4)
        b = rng.standard_normal(1 + (7 * k) % 23)
        assert np.array_equal(_convolve(a, b), np.convolve(a, b))
        assert np.array_equal(_sub(a, b), _add(a, -b)) and np.array_equal(_sub(b, a), _add(b, -a))
        lhs, rhs = _unit_circle_moduli(a, b)
        (alone,) = _unit_circle_moduli(a)
        assert np.array_equal(lhs, np.abs(np.fft.rfft(a, 512))) and np.array_equal(alone, lhs)
        assert np.array_equal(rhs, np.abs(np.fft.rfft(b, 512)))


def _imc_numpy(c: AdaptiveIMC, r_seq, y_seq):
    """Steps 1-4 of :class:`AdaptiveIMC` (eqs. A1-A4, 1, B1 and the control law of Sec. 3) written with
    numpy arrays, from the core's parameters and initial estimates: the (u, yhat) of every sample."""
    n, m, d, p, L = c.n, c.m, c.d, c.p, c.L
    D = np.trim_zeros(c.filter_D, "b")
    F = np.trim_zeros(np.concatenate(([1.0], c.filter_F)), "b")
    alpha, G = np.array(c.rls.alpha), c.delta * np.eye(n + m + 1)
    W = c.inv.W.copy()
    xu, xy = np.zeros(D.size), np.zeros(D.size)          # D(q) delay lines of u and y
    fu, fy = np.zeros(F.size - 1), np.zeros(F.size - 1)  # F(q) delay lines of u_f and y_f
    uf, yf = np.zeros(d + m), np.zeros(n)
    uh, yh = np.zeros(max(L, d + m)), np.zeros(n)
    phi, v = np.zeros(p + 1), np.zeros(p + 1)

    def filtered(xs, fs, value):                       # F(q) x_f = D(q) x, eqs. A1-A2
        xs[:] = np.r_[value, xs[:-1]]
        out = D @ xs - (F[1:] @ fs if fs.size else 0.0)
        fs[:] = np.r_[out, fs[:-1]][:fs.size]
        return out

    out = []
    for r, y in zip(r_seq, y_seq):
        uf = np.r_[filtered(xu, fu, uh[0]), uf[:-1]]
        yfk = filtered(xy, fy, y)
        X = np.concatenate((-yf, uf[d - 1:]))                                       # eq. A3
        GX = G @ X
        e = alpha @ X - yfk
        alpha = alpha - (c.mu_rls / (1.0 + X @ GX)) * GX * e                        # eq. A4
        G = (G - np.outer(GX, GX) / (c.lam + X @ GX)) / c.lam
        G = 0.5 * (G + G.T)
        if np.trace(G) > c.cov_max:
            G *= c.cov_max / np.trace(G)
        yf = np.r_[yfk, yf[:-1]][:n]
        yhat = -alpha[:n] @ yh + alpha[n:] @ uh[d - 1:d + m]                        # eq. 1
        phi = np.r_[y, phi[:-1]]
        W = W + (c.mu / (c.epsilon + phi @ phi)) * (uh[L - 1] - W @ phi) * phi      # eq. B1
        v = np.r_[r - y + yhat, v[:-1]]
        u = min(c.u_max, max(c.u_min, W @ v))                                        # Sec. 3
        yh = np.r_[yhat, yh[:-1]][:n]
        uh = np.r_[u, uh[:-1]]
        out.append((u, yhat))
    return out


@pytest.mark.parametrize("kw", [dict(n=2, m=2, d=1, p=10, L=5, lam=0.999, u_min=-3.0, u_max=3.0, init_gain=1.0),
                                dict(n=2, m=1, d=3, p=9, L=5, lam=0.98, u_min=0.0, u_max=10.0, seed=4),
                                dict(n=2, m=1, d=1, p=10, L=5, filter_D=(0.13, 0.26, 0.13),
                                     filter_F=(-0.75, 0.27), seed=6),
                                dict(n=1, m=0, d=2, p=3, L=2, lam=0.95, cov_max=50.0, delta=100.0)],
                         ids=["robot_aic", "heating", "filtered", "small"])
def test_imc_step_equals_its_numpy_equations_to_the_bit(kw):
    """The plain-float controller (lists, ``_dot``; numpy for the covariance and the inverse) against
    the same equations with numpy arrays throughout, sample by sample: the CSVs of the loops stay."""
    c = AdaptiveIMC(**kw)
    rng = np.random.default_rng(23)
    r_seq = np.repeat(rng.uniform(0.5, 2.0, 30), 20).tolist()
    y_seq, y = [], 0.0
    got = []
    for r in r_seq:                         # any output sequence: a noisy first-order response to u
        y_seq.append(y)
        got.append(c.step(r, y))
        y = 0.9 * y + 0.1 * c.u + 0.01 * float(rng.standard_normal())
    assert same(got, _imc_numpy(AdaptiveIMC(**kw), r_seq, y_seq))
    assert c.counts.get("control limit", 0) > 0 or "u_min" not in kw      # the clipping was exercised


def test_max_root_modulus_is_numpys_eigenvalues_of_the_companion_matrix_to_the_bit():
    # real and complex roots, degrees 1 to 16 (D(z) of the loops has degree 14), trailing zeros
    rng = np.random.default_rng(13)
    for k in range(400):
        N = 1 + k % 16
        c = np.r_[1.0, rng.uniform(-1.0, 1.0, N) * 0.8 ** np.arange(N), np.zeros(k % 3)]
        if k % 4 == 0:          # real roots only
            c = np.r_[np.poly(rng.uniform(-0.9, 0.9, N)), np.zeros(k % 3)]
        comp = np.zeros((N, N))
        comp[0] = -c[1:N + 1] / c[0]
        comp[np.arange(1, N), np.arange(N - 1)] = 1.0
        expected = np.max(np.abs(np.linalg.eigvals(comp)))
        assert max_root_modulus(c) == expected
    with pytest.raises(np.linalg.LinAlgError):      # numpy's error for a non-finite polynomial
        max_root_modulus([1.0, np.nan, 0.5])


def test_plain_float_rk4_of_motor_pump_and_heater_is_rk4_substeps_of_their_right_hand_sides():
    from aicosim.core import rk4_substeps

    rng = np.random.default_rng(12)
    for kw in ({}, {"tau_t": 0.0}):
        m = CrouzetDCMotor(substeps=7, **kw)
        x = m.x.copy()
        for v in rng.uniform(-5.0, 24.0, 40):
            m.step(v, 0.01)
            x = rk4_substeps(m.rhs, x, v, 0.01, 7)
            if not kw:
                assert same(m.x, x)
            else:           # no tachometer lag: v_t = k_t w
                assert m.x[0] == x[0] and m.x[1] == m.kt * x[0]
    p = PumpFlow(substeps=9, theta=0.02)          # a delay of whole steps: one piece per step
    x, held = p.x.copy(), [0.0, 0.0, 0.0]
    for v in rng.uniform(0.0, 24.0, 40):
        p.step(v, 0.01)
        held = [float(v)] + held[:-1]
        x = rk4_substeps(p.rhs, x, p.q_static(held[2]), 0.01, 9)
        assert same(p.x, x)
    hp = HeatingProcess(drift=True, substeps=6, theta=0.2, drift_K=0.2, drift_tau=-0.3)   # whole-step delay
    x, held = hp.x.copy(), [0.0, 0.0, 0.0]
    for u in rng.uniform(0.0, 10.0, 40):
        hp.step(u, 0.1)
        held = [float(u)] + held[:-1]
        x = rk4_substeps(hp.rhs, x, held[2], 0.1, math.ceil(6 * 0.1 / 0.1))     # the step's count: 7
        assert same(hp.x, x)
