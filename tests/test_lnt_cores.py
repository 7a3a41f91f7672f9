"""LNT family cores (Aftab & Shafiq 2015), tested directly (no FMI): networks, guards, GDNN, plants.

Loop-level claims (on the built FMUs and SSPs) are in ``test_lnt_loops.py``.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.signal import lsim, tf2ss

from aicosim.core import Core, ModelError
from aicosim.controllers.lnt import ATANH_MAX, LNT, S_MIN, LinearAdaptiveFilter, LyapunovNetwork
from aicosim.controllers.lnt_gdnn import GDNN
from aicosim.plants.lnt_plants import NoisyNonlinearMap, SingleLinkArm, TransferFunction
from aicosim.experiments.lnt import _closed_form    # eqs. (9), (11) as an independent recursion
from bits import same


def _net(beta=0.5, x=0.5, alpha=1.0, m=4, n=4, seed=3, w_init=1.0):
    owner = Core()
    return LyapunovNetwork(m, n, alpha, x, w_init, np.random.default_rng(seed), owner, "NN"), owner


# ----------------------------------------------------------------- the network (Sec. 3)
@pytest.mark.parametrize("beta", [0.2, 0.75, 0.985])
def test_lemma1_standalone_network_tracks_any_desired_response(beta):
    """Fig. 1 network alone, d_N(k) an arbitrary sequence, e_N = u_N - d_N fed back (eqs. 4-6).

    Lemma 1: u_N(k) = delta(k) and e_N(k) = sqrt(beta) e_N(k-1); Theorem 1 / eq. (7):
    V(k) - V(k-1) = (beta - 1) e_N(k-1)^2 < 0.
    """
    net, owner = _net(beta)
    rng = np.random.default_rng(11)
    d = np.cumsum(rng.normal(0, 0.3, 400)) + 2.0 * np.sin(np.arange(400) / 17.0)
    e_prev = net.u - d[0]            # error of the initial weights
    es = [e_prev]
    for k in range(400):
        delta = math.sqrt(beta) * e_prev + d[k]
        u = net.update(delta)
        assert u == pytest.approx(delta, rel=1e-12, abs=1e-12)       # Lemma 1
        e = u - d[k]
        # e = u - d loses about |d| eps to cancellation: tolerances are absolute, scaled by |d|
        tol = 1e-14 * (1.0 + abs(d[k]))
        assert e == pytest.approx(math.sqrt(beta) * e_prev, abs=tol)              # eq. (8)
        dV = e * e - e_prev * e_prev
        assert dV == pytest.approx((beta - 1.0) * e_prev ** 2, abs=4 * tol * abs(e_prev) + tol ** 2)  # eq. (7)
        es.append(e)
        e_prev = e
    V = np.square(es)
    assert np.all(np.diff(V[V > 1e-20]) < 0)           # the Lyapunov function decreases
    assert owner.warnings == []


def test_hidden_layer_never_changes_under_rules_5_6():
    """Finding 1 of the independent reimplementation: S_j(k) = S_j(k-1) for every k (to rounding)."""
    net, _ = _net(0.75)
    S0 = np.array(net.S)
    rng = np.random.default_rng(5)
    for delta in rng.normal(0, 3.0, 2000):
        net.update(float(delta))
    # measured drift after 2000 samples: 2.8e-16 (rounding only)
    assert np.max(np.abs(np.subtract(net.S, S0))) < 1e-12
    assert net.hidden_drift() < 1e-12
    # while the weights themselves move with delta: w2_1j = delta / (n S_j)
    np.testing.assert_allclose(net.w2, net.delta / (net.n * S0), rtol=1e-12)


def test_x_alpha_and_initial_weights_cancel_out_of_the_output():
    """Finding 3 at network level: the output is delta whatever x, alpha, w_init and seed are."""
    deltas = np.random.default_rng(2).normal(0, 1.0, 300)
    outs = []
    for x, alpha, w, seed in [(0.01, 1.0, 1.0, 1), (0.5, 1.0, 1.0, 1), (10.0, 1.0, 1.0, 1), (0.5, 0.1, 1.0, 1),
                              (0.5, 5.0, 1.0, 9), (0.5, 1.0, 0.2, 4)]:
        net, _ = _net(x=x, alpha=alpha, w_init=w, seed=seed)
        outs.append([net.update(float(d)) for d in deltas])
    outs = np.array(outs)
    np.testing.assert_allclose(outs, np.broadcast_to(deltas, outs.shape), rtol=1e-12, atol=1e-14)


def test_guard_vanishing_hidden_output_is_replaced_and_reported_once():
    net, owner = _net(x=1e-14)           # S_j(-1) = tanh(alpha sum w1 x) ~ 1e-14 < S_MIN
    assert np.max(np.abs(net.S)) < S_MIN
    outs = [net.update(d) for d in (0.3, -0.2, 0.7)]
    np.testing.assert_allclose(outs, [0.3, -0.2, 0.7], rtol=1e-12)
    assert np.all(np.isfinite(net.w2)) and np.max(np.abs(net.w2)) <= 0.7 / (4 * S_MIN) * (1 + 1e-12)
    assert len(owner.warnings) == 1 and "fell below" in owner.warnings[0]
    assert owner.counts["NN.small_S"] >= 1


def test_guard_saturated_neuron_clips_atanh_and_keeps_the_output():
    net, owner = _net(x=100.0)           # |alpha sum w1 x| up to 400: tanh = +-1.0 exactly
    assert np.any(np.abs(net.S) == 1.0)
    outs = [net.update(d) for d in (0.3, -1.2, 2.5)]
    np.testing.assert_allclose(outs, [0.3, -1.2, 2.5], rtol=1e-12)
    # the clipped atanh argument bounds the weights of eq. (6): |w1| <= atanh(ATANH_MAX) / (alpha m x)
    assert np.all(np.isfinite(net.w1)) and np.max(np.abs(net.w1)) <= math.atanh(ATANH_MAX) / 400.0 * (1 + 1e-15)
    assert any("atanh" in w for w in owner.warnings)


def test_guard_zero_delta_holds_w1_and_nonfinite_delta_stops():
    net, owner = _net()
    w1 = net.w1.copy()
    assert net.update(0.0) == 0.0
    np.testing.assert_array_equal(net.w1, w1)               # eq. (6) is 0/0: row held
    assert any("held" in w for w in owner.warnings)
    assert net.update(0.4) == pytest.approx(0.4, rel=1e-12)  # and it learns again
    with pytest.raises(ModelError, match="diverged"):
        net.update(math.inf)


# -------------------------------------------------------------- the coupled controller (Sec. 4)
@pytest.mark.parametrize("ordering", [0, 1, 2])
def test_lnt_networks_equal_closed_form_9_11(ordering):
    """Finding 2: the two networks reproduce eqs. (9), (11) (same ordering) to machine precision."""
    c = LNT(beta_C=2.8, beta_E=0.985, ordering=ordering, seed=4)
    uC0, uE0 = c.initial_outputs
    errs = np.random.default_rng(8).normal(0, 0.5, 3000)
    errs[0] = 0.0
    got = np.array([(c.sample(float(e)), c.u_E, c.e_E) for e in errs])
    ref = _closed_form(errs, ordering, math.sqrt(2.8), math.sqrt(0.985), uC0, uE0)
    scale = np.max(np.abs(ref))
    assert np.max(np.abs(got - ref)) / scale < 1e-12          # measured 8.6e-16, 9.0e-16 (orderings 0, 2), 2.6e-13 (1)
    laf = LinearAdaptiveFilter(beta_C=2.8, beta_E=0.985, ordering=ordering, u_C0=uC0, u_E0=uE0)
    np.testing.assert_allclose([laf.sample(float(e)) for e in errs], got[:, 0], rtol=0, atol=1e-12 * scale)
    assert c.hidden_drift() < 1e-12


def test_ordering_identities_eq10_and_eq12():
    """Estimator first gives eq. (12), e_E(k) = -sqrt(beta_C) e_C(k-1); controller first gives eq. (10)."""
    errs = np.random.default_rng(1).normal(0, 1.0, 500)
    c0 = LNT(beta_C=0.65, beta_E=0.985, ordering=0)
    e0 = [(c0.sample(float(e)), c0.e_E)[1] for e in errs]
    np.testing.assert_allclose(e0, -math.sqrt(0.65) * errs, rtol=1e-9, atol=1e-13)
    c1 = LNT(beta_C=0.65, beta_E=0.985, ordering=1)
    eE_init = c1.e_E
    e1 = [(c1.sample(float(e)), c1.e_E)[1] for e in errs]
    np.testing.assert_allclose(e1, eE_init * math.sqrt(0.985) ** np.arange(1, 501), rtol=1e-9, atol=1e-15)


def test_lnt_same_seed_same_result_other_seed_other_start():
    a = LNT(seed=5)
    b = LNT(seed=5)
    c = LNT(seed=6)
    seq = np.linspace(-1, 1, 50)
    ua = [a.sample(float(e)) for e in seq]
    assert ua == [b.sample(float(e)) for e in seq]
    assert c.initial_outputs != a.initial_outputs


# ---------------------------------------------------------------------------------- GDNN
def test_gdnn_stored_gradient_matches_finite_differences_and_update_rule():
    g = GDNN(m=4, n=3, alpha=0.7, eta=0.01, seed=2, delay=1)
    g.sample(0.3, 0.1)
    grad = g.rows[0]                       # du(0)/dtheta, stored for the next update
    theta = g.theta
    z = np.array(g.z)

    def out(th):
        nm = g.n * g.m
        W1, b1, w2, b2 = th[:nm].reshape(g.n, g.m), th[nm:nm + g.n], th[nm + g.n:nm + 2 * g.n], th[-1]
        return float(w2 @ np.tanh(g.alpha * (W1 @ z + b1)) + b2)

    fd = np.array([(out(theta + h) - out(theta - h)) / 2e-6 for h in np.eye(theta.size) * 1e-6])
    np.testing.assert_allclose(grad, fd, rtol=1e-6, atol=1e-9)
    # specialised learning: theta(k+1) = theta(k) + eta e(k) sgn(J) du(k-1)/dtheta
    g.sample(0.5, 0.2)
    np.testing.assert_allclose(g.theta, theta + 0.01 * (0.5 - 0.2) * grad, rtol=1e-14, atol=1e-16)


def test_gdnn_credit_delay_uses_the_gradient_of_u_k_minus_d():
    g = GDNN(eta=0.1, delay=3, seed=1)
    thetas = [g.theta]
    grads = []
    for k in range(6):
        g.sample(0.1 * k, 0.0)
        thetas.append(g.theta)
        grads.append(g.rows[k % 3])
    # no learning for the first d samples, then the gradient of u(k-3)
    np.testing.assert_array_equal(thetas[1], thetas[0])
    np.testing.assert_array_equal(thetas[3], thetas[0])
    np.testing.assert_allclose(thetas[4] - thetas[3], 0.1 * 0.3 * grads[0], rtol=1e-13)


def test_gdnn_constant_inputs_and_taps():
    g = GDNN(inputs=1, x=0.5)
    g.sample(1.0, 0.0)
    np.testing.assert_array_equal(g.z, 0.5)
    g = GDNN(inputs=0, scale=2.0)
    g.sample(1.0, 0.4)
    g.sample(2.0, 0.8)
    np.testing.assert_allclose(g.z, [1.0, 0.5, 0.4, 0.2])      # r(k), r(k-1), y(k), y(k-1), / scale


# -------------------------------------------------------------------------------- plants
def test_arm_rk4_matches_solve_ivp_with_held_inputs():
    """Eq. (19) with the K = 3 feedback, RK4 over each 1 ms step vs solve_ivp (rtol 1e-12) per interval."""
    h, n = 1e-3, 3000
    rng = np.random.default_rng(0)
    arm = SingleLinkArm(substeps=1)
    x = np.array([0.0, 0.0])
    worst = 0.0
    for k in range(n):
        r = 2.0 * math.sin(2 * math.pi * k * h / 2.0) + rng.normal(0, 0.5)
        u_arm = r - 3.0 * arm.y                      # held over the interval (zero-order hold)
        y, dy = arm.step(u_arm, h)
        sol = solve_ivp(lambda t, s: [s[1], u_arm - s[1] - math.sin(s[0])], (0, h), x,
                        method="DOP853", rtol=1e-13, atol=1e-15)
        x = sol.y[:, -1]
        worst = max(worst, abs(y - x[0]), abs(dy - x[1]))
        x = np.array([y, dy])                        # compare the step map, interval by interval
    assert worst < 1e-12                               # measured 2.2e-16 per 1 ms step
    # and over a whole 3 s trajectory without resetting to the RK4 state (global error)
    arm = SingleLinkArm(substeps=1)
    ys, us = [], []
    for k in range(n):
        u = 1.0 + 0.5 * math.sin(k * h * 3.0)
        us.append(u)
        ys.append(arm.step(u, h)[0])
    x = np.array([0.0, 0.0])
    ref = []
    for u in us:
        x = solve_ivp(lambda t, s: [s[1], u - s[1] - math.sin(s[0])], (0, h), x, method="DOP853",
                      rtol=1e-13, atol=1e-15).y[:, -1]
        ref.append(x[0])
    assert np.max(np.abs(np.array(ys) - ref)) < 1e-11    # measured 5.8e-15


def test_arm_divergence_bound():
    arm = SingleLinkArm(y_max=1.0)
    with pytest.raises(ModelError, match=r"y \(arm angle, rad\) = .* divergence bound"):
        for _ in range(10000):
            arm.step(50.0, 1e-3)


def test_map_matches_eq21_and_noise_is_seeded_uniform():
    p = NoisyNonlinearMap(noise=0.0)
    rhos = [p.rho] + [p.step(1.0)[1] for _ in range(60)]
    # independent recurrence, and the step response of docs/models.md#noisy-nonlinear-map
    r, ref = 0.0, [0.0]
    for _ in range(60):
        r = math.sin(r) + 1.0 * (5.0 + math.cos(r * 1.0))
        ref.append(r)
    np.testing.assert_allclose(rhos, ref, rtol=1e-15)
    np.testing.assert_allclose(rhos[1:5], [6.0, 5.68, 5.26, 4.66], atol=0.01)
    assert rhos[-1] == pytest.approx(3.6426, abs=1e-4)
    a, b, c = (NoisyNonlinearMap(noise=0.1, seed=s) for s in (3, 3, 4))
    za = np.array([a.step(0.1)[0] - a.rho for _ in range(20000)])
    zb = np.array([b.step(0.1)[0] - b.rho for _ in range(20000)])
    zc = np.array([c.step(0.1)[0] - c.rho for _ in range(20000)])
    np.testing.assert_array_equal(za, zb)
    assert not np.array_equal(za, zc)
    assert np.max(np.abs(za)) <= 0.1 and np.max(np.abs(za)) > 0.0999
    assert abs(za.mean()) < 0.002 and za.std() == pytest.approx(0.1 / math.sqrt(3), rel=0.02)


def test_transfer_function_exact_zoh_against_scipy_and_solve_ivp():
    b, a = [5, 10, 10, 1], [2, 5, 25, 15, 1]
    tf = TransferFunction(b=b, a=a)
    assert tf.dc_gain() == 2.5
    h = 1e-3
    Ad, _ = tf.discretise(h)
    poles = np.roots([1, 15, 25, 5, 2])
    np.testing.assert_allclose(np.sort_complex(np.linalg.eigvals(Ad)), np.sort_complex(np.exp(poles * h)),
                               rtol=1e-12)
    # against scipy.signal.lsim with a piecewise-constant (held) input
    u = np.random.default_rng(3).normal(size=2000)
    y = np.array([tf.step(float(v), h) for v in u])
    _, yl, _ = lsim(([1, 10, 10, 5], [1, 15, 25, 5, 2]), u, np.arange(u.size) * h, interp=False)
    # tf.step returns y(k+1) (the state after the step with u(k) held)
    np.testing.assert_allclose(y[:-1], yl[1:], rtol=0, atol=1e-10 * np.max(np.abs(yl)))
    # against solve_ivp with the input held over each step
    A, B, C, D = tf2ss([1, 10, 10, 5], [1, 15, 25, 5, 2])
    tf2 = TransferFunction(b=b, a=a)
    x = np.zeros(4)
    worst = 0.0
    for v in u[:300]:
        x = solve_ivp(lambda t, s: A @ s + B[:, 0] * v, (0, h), x, method="DOP853", rtol=1e-13,
                      atol=1e-15).y[:, -1]
        worst = max(worst, abs(tf2.step(float(v), h) - float(C[0] @ x)))
    assert worst < 1e-11                                # measured 7.8e-18


def test_transfer_function_plain_floats_equal_the_matrix_equations():
    """x(k+1) = Ad x(k) + Bd u(k), y = C x(k+1) on plain floats (issue 18): to the bit the index-order
    sums of the products, the 4th-order sums written out equal the loop over j, and numpy's matrix
    products (BLAS, fused multiply-adds) agree to 1e-12 over 3000 steps."""
    rng = np.random.default_rng(8)
    u = rng.normal(size=3000).tolist()
    for b, a in [([5, 10, 10, 1], [2, 5, 25, 15, 1]), ([1, 2], [3, 1, 4]), ([2, 1, 0.5, 3, 1], [1, 4, 6, 4, 3, 1])]:
        tf = TransferFunction(b=b, a=a)
        loop = TransferFunction(b=b, a=a)
        loop.four = False                                          # the general path on every order
        Ad, Bd = tf.discretise(1e-3)
        C = tf.C
        x = np.zeros(Ad.shape[0])
        ys, yn = [], []
        for k, v in enumerate(u):
            xk = list(tf.x)
            y = tf.step(v, 1e-3)
            assert loop.step(v, 1e-3) == y and loop.x == tf.x
            if k % 100 == 0:                                       # from the same state, term by term
                xs = np.array(xk)
                assert same(tf.x, [_index_order_sum(np.append(Ad[i] * xs, Bd[i] * v)) for i in range(xs.size)])
                assert same(y, _index_order_sum(C * np.array(tf.x)))
            x = Ad @ x + Bd * v
            ys.append(y)
            yn.append(float(C @ x))
        scale = np.max(np.abs(yn))
        np.testing.assert_allclose(ys, yn, rtol=0, atol=1e-12 * scale)


def test_transfer_function_refuses_improper():
    with pytest.raises(ValueError, match="strictly proper"):
        TransferFunction(b=[1, 1], a=[1, 1])


def test_deep_copies_continue_exactly():
    """FMU state save/restore deep-copies the core: the copy must keep working on its own arrays."""
    import copy

    for make, feed in [(lambda: LNT(beta_C=0.65, beta_E=0.985), lambda c, k: c.sample(0.01 * k)),
                       (lambda: GDNN(delay=3, eta=0.05), lambda c, k: c.sample(0.1 * k, 0.02 * k))]:
        a = make()
        for k in range(10):
            feed(a, k)
        b = copy.deepcopy(a)
        ua = [feed(a, k) for k in range(10, 40)]
        ub = [feed(b, k) for k in range(10, 40)]
        assert ua == ub


def test_weight_and_drift_diagnostics_equal_numpys_exactly():
    """w_max and s_drift on plain floats (issue 18) against numpy's max |w| and max |S - S0|, bit for bit."""
    from aicosim.controllers.lnt import LNT
    from aicosim.controllers.lnt_gdnn import GDNN

    c, g = LNT(beta_C=0.00016, beta_E=0.75), GDNN(eta=1e-4)
    for k in range(300):
        r = 1.5 * np.sin(2 * np.pi * k * 1e-3 / 10.0)
        c.sample(r - 0.9 * r)
        g.sample(r, 0.9 * r)
        nets = (c.nnc, c.nne)
        assert c.max_abs_weight() == max(max(np.max(np.abs(n.w1)), np.max(np.abs(n.w2))) for n in nets)
        assert c.hidden_drift() == max(np.max(np.abs(np.subtract(n.S, n.S0))) for n in nets)
        assert g.max_abs_weight() == np.max(np.abs(g.theta))
    c.nnc.w2[0] = math.nan                                   # a non-finite weight is not hidden
    assert np.isnan(c.max_abs_weight())


# ------------------------------------------------- plain-float cores against the vectorised equations
def test_network_on_floats_equals_vectorised_equations():
    """The plain-float network (issue 18) against eqs. (2)-(6) written with numpy arrays, step by step."""
    rng = np.random.default_rng(21)
    for m, n, alpha, x in [(4, 4, 1.0, 0.5), (3, 5, 0.7, 0.25), (1, 2, 2.0, 1.5)]:
        net, _ = _net(m=m, n=n, alpha=alpha, x=x, seed=7)
        w1, w2 = net.w1, np.array(net.w2)
        xin = np.full(m, x)
        S = np.tanh(alpha * (w1 @ xin))                                  # eq. (3), initial weights
        np.testing.assert_allclose(net.S, S, rtol=1e-12, atol=1e-15)
        assert net.u == pytest.approx(float(w2 @ S), rel=1e-12, abs=1e-15)  # eq. (2)
        for delta in rng.normal(0, 2.0, 200):
            u = net.update(float(delta))
            w2 = delta / (n * S)                                         # eq. (5)
            w1 = np.outer(np.arctanh(delta / (n * w2)) / alpha, 1.0 / (m * xin))   # eq. (6)
            S = np.tanh(alpha * (w1 @ xin))                              # eq. (3)
            np.testing.assert_allclose(net.w1, w1, rtol=1e-12, atol=1e-15)
            np.testing.assert_allclose(net.w2, w2, rtol=1e-12, atol=1e-15)
            np.testing.assert_allclose(net.S, S, rtol=1e-12, atol=1e-15)
            assert u == pytest.approx(float(w2 @ S), rel=1e-12, abs=1e-14)  # eq. (2)


def test_network_four_neurons_written_out_equal_the_loop_over_neurons():
    """n = 4 (issue 18): the update written out neuron by neuron gives the loop's numbers, to the bit,
    in both couplings' use and when a guard sends it to the careful path."""
    import copy

    for ordering in (0, 1, 2):
        c = LNT(ordering=ordering, beta_C=0.65)
        assert c.nnc.four and c.nne.four
        loop = copy.deepcopy(c)
        loop.nnc.four = loop.nne.four = False
        rng = np.random.default_rng(ordering)
        for e in rng.normal(0.0, 0.05, 800).tolist():
            assert c.sample(e) == loop.sample(e)
        for a, b in [(c.nnc, loop.nnc), (c.nne, loop.nne)]:
            assert a.w2 == b.w2 and a.rows == b.rows and a.S == b.S and a.u == b.u
        assert c.max_abs_weight() == loop.max_abs_weight() and c.hidden_drift() == loop.hidden_drift()
    for x in (0.5, 40.0):                                # 40: saturated neurons, the atanh guard fires
        net, _ = _net(x=x)
        loop = copy.deepcopy(net)
        loop.four = False
        for delta in [0.3, -1.2, 0.0, 2.5, 1e-300, -0.7]:            # 0.0: the held-row guard
            assert net.update(delta) == loop.update(delta)
            assert net.rows == loop.rows and net.w2 == loop.w2 and net.S == loop.S


def test_gdnn_on_floats_equals_vectorised_update():
    """The plain-float GDNN (issue 18) against its rule written with numpy arrays, over 300 samples."""
    for kw in [dict(), dict(m=3, n=5, alpha=0.7, delay=2, seed=3), dict(bias=False, inputs=1, x=0.5)]:
        g = GDNN(eta=0.02, **kw)
        n_, m_, d = g.n, g.m, g.delay
        theta = g.theta
        grads = [np.zeros(theta.size)] * d
        z = np.array(g.z)
        rng = np.random.default_rng(4)
        for k in range(300):
            r, y = rng.normal(size=2)
            if k >= d:                                                   # gradient of u(k-d)
                theta = theta + 0.02 * (r - y) * grads[k % d]
            if g.inputs == 0:
                nr = m_ - m_ // 2
                z = np.concatenate([[r], z[:nr - 1], [y], z[nr:-1]])
            W1, b1 = theta[:n_ * m_].reshape(n_, m_), theta[n_ * m_:n_ * m_ + n_]
            w2, b2 = theta[n_ * m_ + n_:n_ * m_ + 2 * n_], theta[-1]
            S = np.tanh(g.alpha * (W1 @ z + b1))
            u = float(w2 @ S + b2)
            g1 = g.alpha * (1.0 - S ** 2) * w2
            bias = 1.0 if g.bias else 0.0
            grads[k % d] = np.concatenate([np.outer(g1, z).ravel(), bias * g1, S, [bias]])
            assert g.sample(float(r), float(y)) == pytest.approx(u, rel=1e-12, abs=1e-14)
        np.testing.assert_allclose(g.theta, theta, rtol=1e-12, atol=1e-14)
        assert g.max_abs_weight() == np.max(np.abs(g.theta))


def test_gdnn_four_inputs_written_out_equal_the_loop_over_inputs():
    """GDNN with m = 4 (issue 18): the sums over i written out give the numbers of the loop over i, to the bit."""
    import copy

    for kw in [dict(), dict(n=6, delay=3, seed=5), dict(bias=False, inputs=1, x=0.5), dict(scale=2.0, jacobian_sign=-1)]:
        g = GDNN(eta=0.05, **kw)
        assert g.four
        loop = copy.deepcopy(g)
        loop.four = False
        rng = np.random.default_rng(6)
        for _ in range(500):
            r, y = rng.normal(size=2).tolist()
            assert g.sample(r, y) == loop.sample(r, y)
        assert same(g.theta, loop.theta) and g.max_abs_weight() == loop.max_abs_weight()
        assert all(same(a, b) for a, b in zip(g.rows, loop.rows))
        assert g.output_at(0.3, -0.2) == loop.output_at(0.3, -0.2)


def test_max_abs_of_floats_is_exact_with_zeros_and_infinities():
    """``_max_abs`` (w_max, s_drift): the ends of the sorted values, +0.0 for zeros, inf and NaN kept."""
    from aicosim.controllers.lnt import _max_abs

    rng = np.random.default_rng(2)
    for _ in range(200):
        v = rng.normal(size=rng.integers(1, 30)).tolist()
        assert _max_abs(v) == float(np.max(np.abs(v)))
    assert math.copysign(1.0, _max_abs([-0.0, -0.0])) == 1.0 and _max_abs([0.0, -0.0]) == 0.0
    assert _max_abs([1.0, -math.inf]) == math.inf and math.isnan(_max_abs([1.0, math.nan, 2.0]))


def test_sine_source_equals_vectorised_formula():
    """SineSum on floats (zero amplitudes skipped, one BLAS product) against the numpy formula."""
    from aicosim.plants.signals import SineSum

    rng = np.random.default_rng(9)
    for on in [(0, 0, 0, 0), (1, 0, 0, 0), (0, 0, 1, 0), (1, 1, 0, 0), (1, 0, 1, 1), (1, 1, 1, 1)]:
        a, T, phi = np.array(on) * rng.normal(size=4), rng.uniform(0.5, 100.0, 4), rng.normal(size=4)
        src = SineSum(a=a, T=T, phi=phi, offset=0.7, step_time=3.0, step_value=-0.2)
        w = 2.0 * np.pi / T
        for t in rng.uniform(0.0, 200.0, 50):
            arg = w * t + phi
            ref = (0.7 + (-0.2 if t >= 3.0 else 0.0) + a @ np.sin(arg), (a * w) @ np.cos(arg),
                   -(a * w * w) @ np.sin(arg))
            np.testing.assert_allclose(src.value(float(t)), ref, rtol=1e-13, atol=1e-13)


def _index_order_sum(terms) -> float:
    """A sum of floats in index order from +0.0, by numpy's running sum (sequential by definition)."""
    return float(np.cumsum(np.concatenate([[0.0], np.asarray(terms, dtype=float)]))[-1])


def test_sine_source_sums_are_index_order_plain_float_sums():
    """SineSum's sums (issue 18): each product rounded, then added in index order from +0.0 (no fused
    multiply-add, so the same on every CPU); one sine: ``a sin(x) + 0.0``, as before the change."""
    from aicosim.plants.signals import SineSum

    rng = np.random.default_rng(11)
    for on in [(1, 0, 0, 0), (0, 1, 0, 0), (1, 1, 0, 0), (0, 1, 1, 1), (1, 1, 1, 1)]:
        a, T, phi = np.array(on) * rng.normal(size=4), rng.uniform(0.5, 100.0, 4), rng.normal(size=4)
        src = SineSum(a=a, T=T, phi=phi, offset=-0.3)
        idx = np.flatnonzero(a)
        w = 2.0 * np.pi / T[idx]
        for t in rng.uniform(0.0, 200.0, 50).tolist():
            x = w * t + phi[idx]                                     # w_i t + phi_i, elementwise
            s = np.array([math.sin(v) for v in x])
            c = np.array([math.cos(v) for v in x])
            y, dy, d2y = src.value(t)
            assert y == -0.3 + _index_order_sum(a[idx] * s)
            assert dy == _index_order_sum((a[idx] * w) * c)
            assert d2y == -_index_order_sum((a[idx] * w * w) * s)
    assert SineSum(a=(0.0, 0.0, 0.0, 0.0)).value(1.0) == (0.0, 0.0, -0.0)
