"""Ali et al. 2010 (U-model LFFC): the algorithm cores, against independent computations.

* Newton-Raphson solves F(U) = R whenever a solution exists in range (random U-models), returns
  the best point when none does, and each singular-Jacobian remedy gets through a singular
  Jacobian (the "none" remedy stops with a clear error instead).
* The adaptive rate is fraction * 2/|y'| of eq. (38), with |y'| the spectral norm of a
  finite-difference Jacobian; one nLMS step is eqs (7)-(8).
* The U-model with the true coefficients reproduces the heat exchanger exactly (structure and
  x(t-1) timing); the heat exchanger equals scipy's lfilter of eqs 40-41.
* The two-link arm's RK4 agrees with solve_ivp; the stop holds; kinematics round trip to 1e-12
  inside the workspace and a WorkspaceError outside.
* PID against the z-domain transfer function (lfilter); Han's fal; the adaptive PD's PD part.
"""
from __future__ import annotations

import math

import numpy as np
from bits import same
import pytest
from scipy.integrate import solve_ivp
from scipy.signal import lfilter

from aicosim.core import ModelError, rk4_substeps
from aicosim.controllers.lffc_pid import ANTI_WINDUP, PID, AdaptivePD, NonlinearPID, fal
from aicosim.controllers.lffc_umodel import NewtonRaphsonInverse, RBFNetwork, UModel, UModelLFFC
from aicosim.plants.lffc_arm import (ArmParameters, TwoLinkArm, WorkspaceError, forward_kinematics,
                             inverse_kinematics)
from aicosim.plants.lffc_heatex import A_COEF, B_COEF, X_COEF, HeatExchanger, nonlinearity


def _model(p, M, A, n_rbf=2):
    rbf = RBFNetwork(np.zeros((n_rbf, p)), 1.0)
    return UModel(p, M, rbf, p, False, np.zeros((p, n_rbf)), np.zeros((p, p)), A)


def _F(A, a0, U):
    """Independent evaluation of eq. (4): A0 + sum_j A_j U^j (element-wise powers)."""
    return a0 + sum(A[j] @ (U ** (j + 1)) for j in range(A.shape[0]))


# ------------------------------------------------------------------------------ Newton-Raphson
@pytest.mark.parametrize("p", [1, 2, 3])
def test_newton_raphson_solves_whenever_a_solution_exists_in_range(p):
    rng = np.random.default_rng(100 + p)
    n, iters = 150 if p < 3 else 60, []
    lo, hi = -np.ones(p), np.ones(p)
    for _ in range(n):
        A = rng.normal(size=(3, p, p))
        m = _model(p, 3, A)
        x = rng.normal(size=p)
        a0 = m.a0(x)
        U_star = rng.uniform(lo, hi)
        R = _F(A, a0, U_star)
        inv = NewtonRaphsonInverse(lo, hi, tol=1e-10, max_iter=400, remedy="pinv", grid=5)
        U, ok, it, res = inv.solve(m, x, R, rng.uniform(lo, hi))
        assert ok, (A, U_star, U, res)
        assert np.all(U >= lo) and np.all(U <= hi)
        assert np.max(np.abs(_F(A, a0, U) - R)) <= 1e-10       # independent residual
        iters.append(it)
    # measured mean iterations (p = 1, 2, 3): 5.0, 10.8, 26.4 from a random start
    assert np.mean(iters) < {1: 7, 2: 14, 3: 35}[p]


def test_newton_raphson_warm_start_converges_quadratically():
    rng = np.random.default_rng(7)
    A = rng.normal(size=(3, 2, 2))
    m = _model(2, 3, A)
    x = np.zeros(2)
    U_star = np.array([0.4, -0.3])
    R = m.output(x, U_star)
    inv = NewtonRaphsonInverse([-1, -1], [1, 1], tol=1e-12, max_iter=30, restarts=False)
    U, ok, it, res = inv.solve(m, x, R, U_star + 0.02)
    assert ok and it <= 4                                        # measured: 3
    np.testing.assert_allclose(U, U_star, atol=1e-10)


def test_newton_raphson_without_a_solution_returns_the_best_point_in_range():
    A = np.zeros((3, 1, 1))
    A[0, 0, 0] = 1.0                                             # F(u) = u on [-1, 1]
    m = _model(1, 3, A)
    inv = NewtonRaphsonInverse([-1.0], [1.0], tol=1e-10, max_iter=30)
    U, ok, it, res = inv.solve(m, np.zeros(1), np.array([3.0]), np.array([0.0]))
    assert not ok and U[0] == 1.0 and res == pytest.approx(2.0)
    assert inv.counts["not converged"] == 1


def _singular_case():
    A = np.zeros((3, 2, 2))
    A[0] = [[1.0, 1.0], [1.0, 1.0]]          # A1 rank 1: J(0) = A1 is singular
    A[2] = [[1.0, 0.0], [0.0, 2.0]]
    m = _model(2, 3, A)
    U_star = np.array([0.5, -0.3])
    return m, m.output(np.zeros(2), U_star), U_star


@pytest.mark.parametrize("remedy", ["pinv", "previous", "regularise"])
def test_each_singular_jacobian_remedy_is_exercised_and_converges(remedy):
    m, R, U_star = _singular_case()
    x = np.zeros(2)
    inv = NewtonRaphsonInverse([-1, -1], [1, 1], tol=1e-10, max_iter=60, remedy=remedy, restarts=False)
    J0 = m.jacobian(np.zeros(2))
    assert np.linalg.matrix_rank(J0) == 1
    if remedy == "previous":
        # a previous instant with a regular Jacobian (the remedy reuses its inverse)
        U1, ok1, _, _ = inv.solve(m, x, m.output(x, np.array([0.6, 0.7])), np.array([0.5, 0.5]))
        assert ok1 and inv.J_prev is not None
    U, ok, it, res = inv.solve(m, x, R, np.zeros(2))
    assert inv.counts[f"singular Jacobian: {remedy}"] >= 1
    assert ok and res <= 1e-10
    assert np.max(np.abs(m.output(x, U) - R)) <= 1e-10


def test_singular_jacobian_without_remedy_is_a_clear_error():
    m, R, _ = _singular_case()
    inv = NewtonRaphsonInverse([-1, -1], [1, 1], remedy="none", restarts=False)
    with pytest.raises(ModelError, match="singular"):
        inv.solve(m, np.zeros(2), R, np.zeros(2))


# --------------------------------------------------------------------------- learning, eq. 38
def test_adaptive_rate_is_the_eq38_bound_fraction_of_a_numerical_jacobian_norm():
    rng = np.random.default_rng(3)
    c = UModelLFFC(p=2, M=3, rate=1, fraction=0.95, seed=4, init_scale=0.5)
    c.mu_max = math.inf                 # the cap off (its declared range is (0, 2)): the bound itself
    for _ in range(5):
        U = rng.uniform(-1, 1, 2)
        x = rng.normal(size=2)
        psi = c.model.regressor(x, U)
        mubar, bound, dy, eta = c.rate_for(U, psi)
        # independent |y'|: central differences of the model output, spectral norm
        hstep = 1e-6
        J = np.column_stack([(c.model.output(x, U + hstep * e) - c.model.output(x, U - hstep * e)) / (2 * hstep)
                             for e in np.eye(2)])
        assert dy == pytest.approx(np.linalg.svd(J, compute_uv=False)[0], rel=1e-7)
        assert bound == pytest.approx(2.0 / dy, rel=1e-12)
        assert mubar == pytest.approx(0.95 * bound, rel=1e-12) and mubar < bound
        assert eta == pytest.approx(1.0 / (1e-6 + psi @ psi), rel=1e-12)
        assert abs(1.0 - mubar * dy) == pytest.approx(0.9, abs=1e-12)       # eq. (35) loop gain
    # the cap for y' -> 0 keeps the rate finite and below the bound
    c2 = UModelLFFC(p=2, M=3, rate=1, A_init=" ".join(["0"] * 12))
    mubar, bound, dy, _ = c2.rate_for(np.zeros(2), c2.model.regressor(np.zeros(2), np.zeros(2)))
    assert dy == 0.0 and bound == math.inf and mubar == 1.0


def test_one_nlms_step_is_eqs_7_and_8():
    c = UModelLFFC(p=2, M=3, seed=9, init_scale=0.3, mu=0.05, centre_low=[0, 0], centre_high=[1, 1],
                   u_min=-1e6, u_max=1e6)
    m = c.model
    W0, A0 = m.W.copy(), m.A.copy()
    y_first = np.array([0.2, -0.1])
    c.step(np.array([0.3, 0.1]), y_first, np.zeros(2))
    x, U = np.array(c.x), np.array(c.u_prev)                             # the state is kept as lists
    W1, A1 = m.W.copy(), m.A.copy()
    assert np.array_equal(W0, W1) and np.array_equal(A0, A1)          # no update at the first sample
    y = np.array([0.25, -0.05])
    c.step(np.array([0.3, 0.1]), y, np.zeros(2))
    phi = np.exp(-np.sum((m.rbf.centres - x) ** 2, axis=1) / 2.0)      # width 1
    err = y - (W1 @ phi + sum(A1[j] @ U ** (j + 1) for j in range(3)))
    psi = np.concatenate([phi, U, U ** 2, U ** 3])
    mu = 0.05 / (1e-6 + psi @ psi)
    np.testing.assert_allclose(c.err, err, rtol=1e-13)
    np.testing.assert_allclose(m.W, W1 + mu * np.outer(err, phi), rtol=1e-13)
    for j in range(3):
        np.testing.assert_allclose(m.A[j], A1[j] + mu * np.outer(err, U ** (j + 1)), rtol=1e-13)


@pytest.mark.parametrize("kw", [
    dict(rate=0, mu=0.05, n_rbf=2),
    dict(rate=1, fraction=0.95, n_rbf=3, M=4, u_scale=2.0),
    dict(rate=0, ny=2, a0_linear=True, M=4, n_rbf=1, init_scale=0.05),
    dict(rate=1, ny=3, ff_from_reference=False, n_rbf=4, remedy=2),
])
def test_float_sample_is_the_vectorised_sample_bit_for_bit(kw):
    """UModelLFFC's per-sample work on floats (p = 2) gives the numbers of the vectorised equations
    (_step_arrays) exactly, learning, Newton-Raphson and diagnostics included."""
    kw = dict(p=2, seed=4, centre_low=[-1, -1], centre_high=[1, 1], u_min=-3.0, u_max=3.0) | kw
    fast, ref = UModelLFFC(**kw), UModelLFFC(**kw)
    ref.fast = False
    assert fast.fast
    rng = np.random.default_rng(5)
    names = ("u", "u_ff", "y_next", "err", "mubar", "mu_bound", "dy", "loop_gain", "eta", "nr_iterations",
             "nr_residual", "converged", "x", "x_ff")
    for k in range(150):
        r, y, fb = rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 2), rng.normal(0, 0.1, 2)
        fast.step(r, y, fb)
        ref.step(r, y, fb)
        assert (fast._dy is None) == (kw["rate"] == 0 and k > 0)      # constant rate: |y'| formed when read
        for n in names:
            assert same(getattr(fast, n), getattr(ref, n)), (k, n)
        assert same(fast.model.W, ref.model.W) and same(fast.model.A, ref.model.A)
        assert same(fast.model.L, ref.model.L)


def test_true_umodel_reproduces_the_heat_exchanger_exactly():
    """M = 4, A0 = L [y(t-1); y(t-2)], A_j = B c_j: the U-model *is* eqs 39-41 with x(t-1)."""
    A_true = np.array([B_COEF * c for c in X_COEF])
    L_true = np.array([[-0.82, 0, -0.75, 0], [0, -0.61, 0, -0.53]])
    rbf = RBFNetwork(np.zeros((1, 4)), 1.0)
    m = UModel(2, 4, rbf, 4, True, np.zeros((2, 1)), L_true, A_true)
    plant = HeatExchanger(noise=False)
    rng = np.random.default_rng(1)
    y_hist = np.zeros(4)
    for _ in range(200):
        u = rng.uniform(0.3, 1.0, 2)
        y = plant.step(u)
        np.testing.assert_allclose(m.output(y_hist, u), y, rtol=1e-12, atol=1e-10)
        y_hist = np.concatenate([y, y_hist[:2]])


# ----------------------------------------------------------------------------- heat exchanger
def test_heat_exchanger_equals_lfilter_of_eqs_40_41_and_derived_properties():
    rng = np.random.default_rng(2)
    u = rng.uniform(0.3, 1.0, (300, 2))
    for sign in (1, -1):
        plant = HeatExchanger(cubic_sign=sign, noise=False)
        y = np.array([plant.step(uk) for uk in u])          # y[k] = y(t_k+1): x(t-1) timing
        x = nonlinearity(u, sign)
        for i in range(2):
            a = [1.0, A_COEF[i, 0], A_COEF[i, 1]]
            ref = lfilter([B_COEF[i, 0]], a, x[:, 0]) + lfilter([B_COEF[i, 1]], a, x[:, 1])
            np.testing.assert_allclose(y[:, i], ref, rtol=1e-12, atol=1e-9)
    # docs/models.md#heat-exchanger (derived).  The free response (u = 0, so x = 0) of each output decays with its pole modulus 0.866, 0.728: for
    # y(k) = C r^k cos(w k + phi), y(k)^2 - y(k-1) y(k+1) = C^2 sin^2(w) r^(2k), measured on the plant
    plant = HeatExchanger(y0=(1.0, 1.0), noise=False)
    y = np.array([[1.0, 1.0]] + [plant.step([0.0, 0.0]) for _ in range(12)])
    d = y[1:-1] ** 2 - y[:-2] * y[2:]
    r = np.sqrt(d[10] / d[9])
    np.testing.assert_allclose(r, [0.866, 0.728], atol=1e-3)          # measured 0.8660, 0.7280
    # the stationary point of x(u) and x(1)
    grid = np.linspace(0, 1, 200001)
    assert grid[np.argmin(nonlinearity(grid, 1))] == pytest.approx(0.261, abs=1e-3)
    assert grid[np.argmin(nonlinearity(grid, -1))] == pytest.approx(0.346, abs=1e-3)
    assert nonlinearity(1.0, 1) == pytest.approx(103.018) and nonlinearity(1.0, -1) == pytest.approx(54.616)


def test_heat_exchanger_noise_has_the_requested_snr_and_is_seeded():
    a = HeatExchanger(noise=True, snr_db=20.0, signal_rms=(10.0, 5.0), seed=3)
    b = HeatExchanger(noise=True, snr_db=20.0, signal_rms=(10.0, 5.0), seed=3)
    va, vb = [], []
    for _ in range(20000):
        a.step([0.5, 0.5])
        b.step([0.5, 0.5])
        va.append(np.subtract(a.measured(), a.y1))
        vb.append(np.subtract(b.measured(), b.y1))
    va = np.array(va)
    assert np.array_equal(va, np.array(vb))
    np.testing.assert_allclose(va.std(axis=0), [1.0, 0.5], rtol=0.02)   # 10 / 10^(20/20)


def test_heat_exchanger_noise_drawn_in_blocks_is_one_pair_per_step_and_the_plant_the_vectorised_equations():
    """The noise block of the float core gives the numbers of one standard_normal(2) per step, and the
    outputs those of eqs 39-41 in numpy, bit for bit, across several blocks."""
    plant = HeatExchanger(noise=True, snr_db=20.0, signal_rms=(10.0, 5.0), seed=6)
    rng = np.random.default_rng(6)
    sigma = np.array([10.0, 5.0]) / 10.0
    y1 = y2 = np.zeros(2)
    u = np.random.default_rng(7).uniform(0.3, 1.0, (2 * HeatExchanger.NOISE_BLOCK + 10, 2))
    for uk in u:
        y = -A_COEF[:, 0] * y1 - A_COEF[:, 1] * y2 + B_COEF @ nonlinearity(uk)
        y2, y1 = y1, y
        assert same(plant.step(uk), y)
        assert same(plant.measured(), y + rng.standard_normal(2) * sigma)
        assert same(plant.x, nonlinearity(uk))


# ---------------------------------------------------------------------------------- the robot
def _arm_error(substeps):
    arm = TwoLinkArm(par=ArmParameters(), substeps=substeps, x0=(0.2, -1.2, 0.0, 0.0))
    h = 0.01
    volts = np.random.default_rng(5).uniform(-3, 3, (150, 2))
    x = np.array(arm.x)
    for v in volts:
        sol = solve_ivp(lambda t, s: arm.rhs(s, v, 1.0), (0, h), x, rtol=1e-11, atol=1e-13, method="DOP853")
        x = sol.y[:, -1]
        arm.step(v, h, 1.0)
    assert max(abs(np.degrees(arm.x[0])), abs(np.degrees(arm.x[1]))) < 60      # away from the stops
    return np.abs(np.array(arm.x) - x)


def test_arm_rk4_agrees_with_solve_ivp_with_load_and_held_voltages():
    err10 = _arm_error(10)            # the default: 1 ms substeps
    err40 = _arm_error(40)
    # measured (10 substeps): angles 2.0e-8, 1.4e-8 rad; velocities 1.8e-7, 2.6e-6 rad/s (the
    # secondary joint's 7 ms mechanical time constant); far below the A/D LSB of 1.5e-3 rad
    assert np.all(err10[:2] < 1e-7) and np.all(err10[2:] < 1e-5)
    assert np.all(err40 < 2e-8)                                                  # measured 9.1e-9
    assert np.all(err10 / err40 > 100)                                           # 4th order: 4^4 = 256


def test_arm_mass_matrix_and_motor_model():
    par = ArmParameters()
    arm = TwoLinkArm(par=par)
    for th2 in (0.0, 1.0, -2.0):
        M = arm.inertia(th2)
        c = math.cos(th2)
        m11 = (par.m1 * par.Lc1 ** 2 + par.I1 + par.m_e * par.L1 ** 2
               + par.m2 * (par.L1 ** 2 + par.Lc2 ** 2 + 2 * par.L1 * par.Lc2 * c) + par.I2 + par.Jm[0])
        assert M[0, 0] == pytest.approx(m11, rel=1e-14)
        assert M[0, 1] == pytest.approx(par.m2 * (par.Lc2 ** 2 + par.L1 * par.Lc2 * c) + par.I2, rel=1e-14)
        assert np.all(np.linalg.eigvalsh(M) > 0)
    # stall torque and no-load speed of docs/models.md#two-link-arm: 0.45 / 0.27 N m, 21 / 6.3 rad/s at 12 V
    assert par.Ke[0] * 12 / par.R[0] == pytest.approx(0.456, abs=0.01)
    assert par.Ke[1] * 12 / par.R[1] == pytest.approx(0.268, abs=0.01)
    assert 12 / par.Ke[0] == pytest.approx(21.0, abs=0.1) and 12 / par.Ke[1] == pytest.approx(6.3, abs=0.05)


def test_arm_rhs_on_plain_floats_equals_the_matrix_form_and_its_rk4_is_rk4_substeps():
    """rhs() (plain floats, Cramer's rule) against M(th) th'' = tau_m - C th' - F th' - load tau_s assembled
    with numpy from inertia(); step() (RK4 written out per state) bit-equal to core.rk4_substeps on arrays."""
    par = ArmParameters()
    arm = TwoLinkArm(par=par, substeps=7)
    rng = np.random.default_rng(3)
    for _ in range(50):
        th1, th2, w1, w2 = rng.uniform(-1.0, 1.0, 2).tolist() + rng.uniform(-5.0, 5.0, 2).tolist()
        v, load = rng.uniform(-12.0, 12.0, 2), rng.uniform(0.0, 2.0)
        h = par.m2 * par.L1 * par.Lc2 * math.sin(th2)
        C = np.array([[-h * w2, -h * (w1 + w2)], [h * w1, 0.0]])
        w = np.array([w1, w2])
        th = np.array([th1, th2])
        tau_m = np.array(par.Ke) * (v - np.array(par.Ke) * w) / np.array(par.R)
        tau_s = np.array(par.k) * th + np.array(par.k3) * th ** 3
        acc = np.linalg.solve(arm.inertia(th2), tau_m - C @ w - np.array(par.F) * w - load * tau_s)
        np.testing.assert_allclose(arm.rhs([th1, th2, w1, w2], v, load), [w1, w2, *acc], rtol=1e-12, atol=1e-12)
        x0 = [th1 / 4.0, th2 / 4.0, w1 / 10.0, w2 / 10.0]       # away from the stops over the step
        arm.x = list(x0)
        ref = rk4_substeps(lambda x, u: np.array(arm.rhs(x, u, load)), np.array(x0), v, 0.01, 7)
        assert same(arm.step(v, 0.01, load), ref)


def test_arm_primary_link_stops_at_60_degrees():
    arm = TwoLinkArm(par=ArmParameters())
    for _ in range(200):
        arm.step((12.0, 0.0), 0.01)
    assert arm.x[0] == pytest.approx(math.radians(60.0), abs=1e-15) and arm.x[2] == 0.0
    assert any("stop" in w for w in arm.warnings)


def test_kinematics_round_trip_inside_the_workspace_to_1e_12():
    L1, L2, lim = 0.30, 0.19, math.radians(60.0)
    worst_pos, worst_ang = 0.0, 0.0
    for th1 in np.linspace(-lim, lim, 41):
        for th2 in np.linspace(-math.pi + 1e-3, -1e-3, 41):
            x, y = forward_kinematics(th1, th2, L1, L2)
            try:
                a1, a2 = inverse_kinematics(x, y, L1, L2, lim + 1e-9)
            except WorkspaceError:
                pytest.fail(f"({x}, {y}) from theta = ({th1}, {th2}) reported outside")
            x2, y2 = forward_kinematics(a1, a2, L1, L2)
            worst_pos = max(worst_pos, math.hypot(x2 - x, y2 - y))
            worst_ang = max(worst_ang, abs(a1 - th1), abs(a2 - th2))
    assert worst_pos <= 1e-12                     # measured 2.1e-13 m
    assert worst_ang <= 1e-10                     # measured 5.5e-13 rad (grid 1e-3 rad off the singular poses)


@pytest.mark.parametrize("target, why", [((0.6, 0.0), "distance from the base"), ((0.05, 0.0), "distance"),
                                         ((0.0, 0.35), "primary link's limit"), ((math.nan, 0.1), "not finite")])
def test_kinematics_outside_the_workspace_is_a_clear_error(target, why):
    with pytest.raises(WorkspaceError, match="outside the workspace|not finite") as info:
        inverse_kinematics(*target, 0.30, 0.19, math.radians(60.0))
    assert why in str(info.value)


# ----------------------------------------------------------------------------- feedback laws
def test_pid_equals_its_z_transfer_function_when_unsaturated():
    h, kp, ki, kd, tf = 0.01, 2.0, 5.0, 0.3, 0.05
    pid = PID(p=1, kp=kp, ki=ki, kd=kd, tf=tf, u_min=-1e9, u_max=1e9, anti_windup=0)       # none
    rng = np.random.default_rng(4)
    e = rng.normal(size=500)
    u = np.array([pid.step([ek], [0.0], h)[0] for ek in e])
    # u = kp e + ki h z^-1/(1 - z^-1) e + kd (1 - z^-1)/((tf + h) - tf z^-1) e, no kick at k = 0
    de = np.concatenate([[0.0], np.diff(e)])
    ref = kp * e + lfilter([0.0, ki * h], [1.0, -1.0], e) + lfilter([kd], [tf + h, -tf], de)
    np.testing.assert_allclose(u, ref, rtol=1e-12, atol=1e-12)


def test_pid_anti_windup_limits_the_integrator():
    h = 0.01
    runs = {}
    for code, aw in ANTI_WINDUP.items():                       # none, clamp, back
        pid = PID(p=1, kp=1.0, ki=10.0, kd=0.0, tf=0.01, u_min=-1.0, u_max=1.0, anti_windup=code, tt=0.05)
        for _ in range(300):          # large error: saturated for 3 s
            pid.step([5.0], [0.0], h)
        n = 0
        while pid.step([-0.5], [0.0], h)[0] > 0 and n < 10000:   # error reverses: time to leave +1
            n += 1
        runs[aw] = n
    assert runs["clamp"] < runs["none"] / 10 and runs["back"] < runs["none"] / 10   # measured 0, 0 vs 301


def test_decoupling_matrix_multiplies_the_error():
    G = np.array([[1.0, 2.0], [-1.0, 0.5]])
    pid = PID(p=2, kp=[1.0, 3.0], ki=0.0, kd=0.0, tf=0.01, u_min=-1e9, u_max=1e9, G=G, anti_windup=0)
    u = pid.step([1.0, -2.0], [0.5, 0.0], 0.01)
    np.testing.assert_allclose(u, np.diag([1.0, 3.0]) @ G @ np.array([0.5, -2.0]), rtol=1e-14)


def test_fal_is_continuous_and_linear_inside_delta():
    d, a = 0.05, 0.5
    x = np.array([-1.0, -d, -0.01, 0.0, 0.02, d, 0.3])
    y = fal(x, np.full(7, a), np.full(7, d))
    np.testing.assert_allclose(y, np.where(np.abs(x) > d, np.abs(x) ** a * np.sign(x), x / d ** (1 - a)))
    eps = 1e-12
    assert fal(np.array([d + eps]), a, d)[0] == pytest.approx(fal(np.array([d - eps]), a, d)[0], abs=1e-9)
    npid = NonlinearPID(p=1, kp=2.0, ki=0.0, kd=0.0, a_p=0.5, a_i=0.5, a_d=1.5, delta=d, tf=0.02, u_min=-10, u_max=10)
    assert npid.step([0.25], [0.0], 0.01)[0] == pytest.approx(2.0 * 0.25 ** 0.5)


def test_adaptive_pd_without_adaptation_is_the_pd_law():
    h, kD, lam = 0.01, 0.8, 12.0
    apd = AdaptivePD(p=1, kD=kD, lam=lam, tf=0.02, u_min=-1e9, u_max=1e9)      # gamma_* = 0 by default
    pid = PID(p=1, kp=kD * lam, ki=0.0, kd=kD, tf=0.02, u_min=-1e9, u_max=1e9, anti_windup=0, d_on_measurement=True)
    rng = np.random.default_rng(8)
    for _ in range(200):
        r, y = rng.normal(), rng.normal()
        assert apd.step([r], [y], h)[0] == pytest.approx(pid.step([r], [y], h)[0], rel=1e-12, abs=1e-12)


def test_pid_uses_the_first_p_channels_and_its_bias_shifts_the_law_not_the_limits():
    """Per-channel parameters are P_MAX-vectors of which the first p count; u = u0 + clip(v, u_min - u0, u_max - u0)."""
    pid = PID(p=2, kp=(2.0, 3.0, 99.0, 99.0), u0=(0.5, -0.5, 7.0, 7.0), u_min=-1.0, u_max=1.0, anti_windup=0)
    assert pid.kp.tolist() == [2.0, 3.0] and list(pid.u) == [0.5, -0.5]           # the bias before any sample
    u = pid.step([0.1, 0.1], [0.0, 0.0], 0.01)
    assert list(u) == [0.5 + 2.0 * 0.1, -0.5 + 3.0 * 0.1]
    u = pid.step([5.0, -5.0], [0.0, 0.0], 0.01)
    assert list(u) == [1.0, -1.0]                                               # the limits hold with the bias
    with pytest.raises(ValueError, match="PID kp: 3 values for 4 channels"):
        PID(p=4, kp=(1.0, 2.0, 3.0))


def _vectorised_feedback(kind, c, r, y, h, st):
    """One sample of the PID, nonlinear PID or adaptive PD in numpy (the vectorised equations of
    aicosim.controllers.lffc_pid); ``st`` holds its state."""
    if "prev" not in st:
        st.update(prev=(y if kind == "apd" else None), d=np.zeros(c.p), I=np.zeros(c.p), a=np.zeros((c.p, 4)))
    tf = np.asarray(c.tf, float)

    def deriv(v):
        if st["prev"] is None:
            st["prev"] = v
        st["d"] = (tf * st["d"] + (v - st["prev"])) / (tf + h)
        st["prev"] = v
        return st["d"]

    if kind == "pid":
        e = c.G @ (r - y)
        v = c.kp * e + st["I"] + c.kd * deriv(e)
        u = np.clip(v, c.lo, c.hi)
        if c.mode == "back":
            st["I"] = st["I"] + c.ki * h * e + (h / c.tt) * (u - v)
        else:
            pushing = ((v > c.hi) & (e * c.ki > 0)) | ((v < c.lo) & (e * c.ki < 0))
            st["I"] = np.where(pushing, st["I"], st["I"] + c.ki * h * e)
        return c.u0 + u
    if kind == "npid":
        e = r - y
        v = (c.kp * fal(e, c.a_p, c.delta) + c.ki * fal(st["I"], c.a_i, c.delta)
             + c.kd * fal(deriv(e), c.a_d, c.delta))
        u = np.clip(v, c.u_min, c.u_max)
        pushing = ((v > c.u_max) & (e > 0)) | ((v < c.u_min) & (e < 0))
        st["I"] = np.where(pushing, st["I"], st["I"] + h * e)
        return u
    qd = deriv(y)
    qt = y - r
    s = qd + c.lam * qt
    Y = np.stack([-c.lam * qd, -c.lam * qt, y, np.ones(c.p)], axis=1)
    v = np.einsum("ij,ij->i", Y, st["a"]) - c.kD * s
    u = np.clip(v, c.u_min, c.u_max)
    st["a"] = np.where((u == v)[:, None], st["a"] - h * c.gamma * Y * s[:, None], st["a"])
    return u


@pytest.mark.parametrize("kind, core", [
    ("pid", lambda: PID(p=2, kp=[2.0, 0.5], ki=[4.0, 9.0], kd=[0.1, 0.02], u_min=-1.0, u_max=1.0, anti_windup=2,
                         G=[0.3, -0.7, 1.1, 0.4])),
    ("pid", lambda: PID(p=3, kp=1.5, ki=6.0, kd=0.05, u_min=-1.0, u_max=1.0, anti_windup=1)),
    ("npid", lambda: NonlinearPID(p=2, kp=[3.0, 2.0], ki=[1.0, 2.0], kd=[0.2, 0.1], delta=[0.05, 0.1],
                                  u_min=-2.0, u_max=2.0)),
    ("apd", lambda: AdaptivePD(p=2, kD=[1.0, 2.0], lam=[8.0, 12.0], gamma_J=0.01, gamma_b=0.2, gamma_k=0.5,
                               gamma_d=1.0, u_min=-3.0, u_max=3.0)),
])
def test_float_feedback_laws_are_their_vectorised_equations_bit_for_bit(kind, core):
    c, st, h = core(), {}, 0.01
    rng = np.random.default_rng(11)
    for _ in range(400):
        r, y = rng.uniform(-1, 1, c.p), rng.uniform(-1, 1, c.p)
        assert same(c.step(r, y, h), _vectorised_feedback(kind, c, r, y, h, st))
