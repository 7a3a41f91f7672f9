"""Shafiq & Butt 2011 [SB11] through the built FMUs and loops (ssp/honn_*, ssp/backstepping_scalar).

What the paper claims, and what these tests assert (numbers measured here are in
the comments next to the bounds; docs/reproduction.md has the table):

* the HONN identifies the plant (Figs. 4, 7) and the IMC tracks it with a smooth,
  bounded control (Figs. 5-6, 8-9): Hammerstein and DC-motor loops;
* eq. (31): DC gain r -> y of one, and rejection of a step output disturbance;
* the one-sample delay between u and y is the U-model's assumption: a slip of
  one sample (Jacobi master) collapses the scheme, a matching ``delay`` repairs it;
* Sec. 5: backstepping against HONN-IMC on eq. (38) (paper: MSE 0.145 vs 2.13).
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from aicosim.errors import SimulationError
from aicosim.experiments.honn import mse, window
from aicosim.stepping import simulate
from aicosim.plants.honn_plants import scalar_rhs


@pytest.fixture(scope="module")
def hammerstein(project_build):
    return simulate(project_build.ssps["honn_hammerstein"])


@pytest.fixture(scope="module")
def dcmotor(project_build):
    return simulate(project_build.ssps["honn_dcmotor"])


# ----------------------------------------------------------------------------- Hammerstein (Figs. 4-6)
def test_hammerstein_identification_and_tracking_after_learning(hammerstein):
    r = hammerstein
    late = window(r, 30, 60)
    # Fig. 4: the identification error eps = y - y_M after learning
    eps_rms = np.sqrt(np.mean(r["honn.eps"][late] ** 2))
    assert eps_rms < 0.012                                   # measured 0.0078
    assert np.max(np.abs(r["honn.eps"][late])) < 0.025       # measured 0.0154
    # Fig. 5: tracking.  The MSE after learning is the one-sample lag of eq. (31) (y(t) ~ r(t-1)), nothing more
    e_late = mse(r, "ref.y", "plant.y", 30, 60)
    lag = float(np.mean(np.diff(r["ref.y"])[late[1:]] ** 2))
    assert e_late < 6e-6                                     # measured 4.95e-6
    assert e_late == pytest.approx(lag, rel=0.01)            # lag floor 4.94e-6
    m1 = late[1:]
    assert np.mean((r["ref.y"][:-1] - r["plant.y"][1:])[m1] ** 2) < 3e-8   # y(t+1) vs r(t): measured 8.5e-9
    assert mse(r, "ref.y", "plant.y") < 3e-3                # whole run incl. learning: measured 1.5e-3
    # Fig. 6: the control is bounded and smooth (well inside the input range [-2, 0.6] the controller clips to)
    u = r["honn.u"]
    assert -0.25 < u[window(r, 10, 60)].min() and u[window(r, 10, 60)].max() < 0.4   # measured -0.19, 0.33
    assert np.max(np.abs(np.diff(u[late]))) < 2e-3           # per 10 ms; measured 1.65e-3 (r changes 3.1e-3)
    assert np.max(np.abs(np.diff(u[late], 2))) < 5e-5        # measured 2.2e-5
    assert r["honn.limited"][window(r, 1, 60)].sum() == 0    # the limit acts only in the first second (4 samples)


def test_hammerstein_newton_residual_and_output_timing(hammerstein):
    r = hammerstein
    conv = r["honn.converged"] == 1.0
    assert conv[window(r, 1, 60)].all()                      # a root in range at every sample after 1 s
    assert np.max(np.abs(r["honn.nr_residual"][conv])) <= 1e-10     # the tolerance
    assert r["honn.nr_iterations"].max() <= 20               # measured 16 (mean 10.7, mu = 0.8)
    # y_M is the model output for the row's own time: y - y_M in a row is the next row's eps
    np.testing.assert_array_equal((r["plant.y"] - r["honn.y_M"])[1:-1], r["honn.eps"][2:])
    # and with the root found, y_M(t+1) = U(t): the model output is set to r - eps (eq. 28)
    m = conv[1:]
    np.testing.assert_allclose(r["honn.y_M"][1:][m], r["honn.U"][1:][m], atol=2e-10)


def test_hammerstein_identifies_for_other_seeds_too(project_build):
    for seed in (2, 3):
        r = simulate(project_build.ssps["honn_hammerstein"], overrides=[f"honn.seed={seed}"], stop_time=40)
        late = window(r, 20, 40)
        assert np.sqrt(np.mean(r["honn.eps"][late] ** 2)) < 0.012          # measured 0.0071, 0.0072
        assert mse(r, "ref.y", "plant.y", 20, 40) < 6e-6                    # measured 4.9e-6


def test_eq31_dc_gain_one_and_step_disturbance_rejection_hammerstein(project_build):
    r = simulate(project_build.ssps["honn_hammerstein"], variant="step_disturbance")
    for t0, t1, level in ((15, 19.99, 2.2), (35, 39.99, 2.5), (45, 60, 2.5)):
        m = window(r, t0, t1)
        assert np.all(r["ref.y"][m] == level)
        assert np.max(np.abs(r["plant.y"][m] / level - 1.0)) < 1e-9         # measured 3e-11
    # the output disturbance d = 0.2 from t = 40 s: the first sample takes all of it (1 - q^-1), then it is removed
    after = window(r, 40, 42)
    assert np.max(np.abs(r["ref.y"][after] - r["plant.y"][after])) == pytest.approx(0.2, abs=1e-6)
    e = np.abs(r["ref.y"] - r["plant.y"])
    t = r["time"]
    assert t[np.nonzero((t > 40) & (e > 1e-4))[0][-1]] < 41.0              # measured 40.66 s
    assert np.max(r["plant.y_p"][window(r, 45, 60)]) < 2.31                 # the plant itself moved down by d
    assert np.min(r["plant.y_p"][window(r, 45, 60)]) > 2.29


def test_timing_one_sample_slip_collapses_the_scheme(project_build, hammerstein):
    """Jacobi adds a sample on honn.u -> plant.u: y then responds to u(t-2), not u(t-1)."""
    ssp = project_build.ssps["honn_hammerstein"]
    gs = mse(hammerstein, "ref.y", "plant.y", 20, 30)                      # measured 4.9e-6
    jac = simulate(ssp, algorithm="jacobi", stop_time=30)
    slipped = mse(jac, "ref.y", "plant.y", 20, 30)
    assert slipped > 0.2                                                   # measured 0.47
    assert slipped > 1e4 * gs
    # the U-model coefficients of u(t-1) lose all meaning (they blow up: measured rms ~1e39)
    late = window(jac, 20, 30)
    assert np.sqrt(np.mean(jac["honn.alpha1"][late] ** 2)) > 1e3 * np.sqrt(np.mean(
        hammerstein["honn.alpha1"][window(hammerstein, 20, 30)] ** 2))
    # declaring the extra sample (delay = 2) repairs it under Jacobi, and breaks it under Gauss-Seidel
    repaired = mse(simulate(ssp, algorithm="jacobi", stop_time=30, overrides=["honn.delay=2"]),
                   "ref.y", "plant.y", 20, 30)
    assert repaired < 1e-4                                                 # measured 3.1e-5
    wrong = mse(simulate(ssp, stop_time=30, overrides=["honn.delay=2"]), "ref.y", "plant.y", 20, 30)
    assert wrong > 1.0                                                     # measured 9.1


# ----------------------------------------------------------------------------- DC motor (Figs. 7-9)
def test_dcmotor_identification_and_tracking_after_learning(dcmotor):
    r = dcmotor
    late = window(r, 30, 60)
    assert np.sqrt(np.mean(r["honn.eps"][late] ** 2)) < 0.3                # rad/s; measured 0.18
    e_late = mse(r, "ref.y", "motor.y", 30, 60)
    lag = float(np.mean(np.diff(r["ref.y"])[late[1:]] ** 2))
    assert e_late < 1.3e-3                                                 # measured 1.11e-3 (rad/s)^2
    assert e_late == pytest.approx(lag, rel=0.01)                          # = the one-sample lag of eq. (31)
    assert np.mean((r["ref.y"][:-1] - r["motor.y"][1:])[late[1:]] ** 2) < 1e-6   # measured 3.5e-7
    assert mse(r, "ref.y", "motor.y") < 1.5                                # whole run: measured 0.98
    u = r["honn.u"]
    assert 50 < u[late].min() and u[late].max() < 180                      # measured 55.2, 177.0 V
    assert np.max(np.abs(np.diff(u[late]))) < 0.25                         # V per 10 ms; measured 0.19
    # the motor's coefficients, computed inside the FMU (docs/models.md#dc-motor-speed-model)
    np.testing.assert_allclose([r[f"motor.K{i}"][-1] for i in range(1, 6)],
                               [1.2816, -0.42023, -5.72e-4, 2.41e-4, 0.039045], rtol=2e-3)


def test_eq31_dc_gain_one_and_disturbance_rejection_dcmotor(project_build):
    r = simulate(project_build.ssps["honn_dcmotor"], variant="step_disturbance")
    for t0, t1, level, tol in ((15, 19.99, 30.0, 1e-9), (35, 39.99, 40.0, 1e-6), (52, 60, 40.0, 1e-4)):
        m = window(r, t0, t1)
        assert np.max(np.abs(r["motor.y"][m] / level - 1.0)) < tol        # measured 1e-10, 1.6e-7, 2.5e-5
    e = np.abs(r["ref.y"] - r["motor.y"])
    t = r["time"]
    assert t[np.nonzero((t > 40) & (e > 0.01))[0][-1]] < 50.0              # 3 rad/s removed; measured 48.5 s


def test_dcmotor_fmu_refuses_a_step_other_than_Ts(project_build):
    with pytest.raises(SimulationError, match="differs from the discretisation sample Ts"):
        simulate(project_build.ssps["honn_dcmotor"], overrides=["motor.Ts=0.02"], stop_time=0.1)


def test_bad_controller_parameters_are_named(project_build):
    from aicosim.errors import UserError

    with pytest.raises((SimulationError, UserError), match="u_max = -3.0 must be > u_min"):
        simulate(project_build.ssps["honn_hammerstein"], overrides=["honn.u_max=-3"], stop_time=0.1)
    with pytest.raises((SimulationError, UserError), match="invalid parameter mu = 1.5"):
        simulate(project_build.ssps["honn_hammerstein"], overrides=["honn.mu=1.5"], stop_time=0.1)


# ----------------------------------------------------------------------------- Sec. 5: eq. (38)
@pytest.fixture(scope="module")
def scalar_pair(project_build):
    return (simulate(project_build.ssps["backstepping_scalar"]),
            simulate(project_build.ssps["honn_scalar"]))


def test_section5_backstepping_against_honn_imc(scalar_pair, project_build):
    """Paper: MSE 0.145 (backstepping) vs 2.13 (HONN), HONN 'lesser once the plant is learned'.

    The HONN-IMC on eq. (38) is chaotic: its control is bang-bang between the input
    limits (the HONN with three 1-ms input lags cannot represent a plant with a 3-s
    time constant), so rounding-level changes give another trajectory.  Counting time
    as k*h instead of in integer nanoseconds (a last-bit difference in t and h)
    changes seed 1's whole-run MSE from 0.045 to 0.25, while backstepping's stays the
    same to 1e-9.  Single-run numbers of this loop are therefore draws, not values;
    what holds for every draw we made (seeds 1-8, docs/reproduction.md) is asserted:
    the HONN-IMC is worse than backstepping over the whole run and at the end of it.
    """
    from aicosim.loading import load_system
    from aicosim.stepping import Execution

    bs, hn = scalar_pair
    hn2 = simulate(project_build.ssps["honn_scalar"], overrides=["honn.seed=2"])
    with load_system(project_build.ssps["honn_scalar"]) as system, Execution(system, clock="float") as ex:
        ex.advance()
        hn_float = ex.result()
    with load_system(project_build.ssps["backstepping_scalar"]) as system, Execution(system, clock="float") as ex:
        ex.advance()
        bs_float = ex.result()
    whole_bs = mse(bs, "ref.y", "plant.y")
    assert whole_bs < 0.008                                               # measured 0.0051
    for run in (hn, hn2, hn_float):
        assert mse(run, "ref.y", "plant.y") > 3 * whole_bs                # measured 0.045, 0.39, 0.25
        assert mse(run, "ref.y", "plant.y", 80, 100) > 10 * mse(bs, "ref.y", "plant.y", 80, 100)
        #                                                                   measured 0.021, 0.96, 0.59 vs 7.1e-5
        assert np.mean(run["honn.limited"]) > 0.1                         # measured 0.55, 0.36, 0.23
        limited = run["honn.limited"] > 0
        assert np.all(np.abs(run["honn.u"][limited]) == 0.5)              # a limited sample sits on a bound
    # sensitivity: a last-bit change of the time grid gives the HONN run another trajectory (its
    # MSE changes too, by how much depends on the draw: 0.045 vs 0.25 on the machine the committed numbers come from, 0.084 vs 0.067
    # on an AMD EPYC, whose numpy kernels round differently), not backstepping's
    assert np.max(np.abs(hn["plant.y"] - hn_float["plant.y"])) > 0.1      # measured 0.5 and more
    assert np.max(np.abs(bs["plant.y"] - bs_float["plant.y"])) < 1e-6
    assert mse(bs_float, "ref.y", "plant.y") == pytest.approx(whole_bs, rel=1e-9)
    # control: backstepping smooth
    assert np.max(np.abs(np.diff(bs["bs.u"][window(bs, 1, 100)]))) < 1e-3   # measured 3.4e-4 per ms
    # the one-sample-ahead identification error is small all the same (Fig. 1's eps)
    assert np.sqrt(np.mean(hn["honn.eps"][window(hn, 20, 100)] ** 2)) < 0.01  # measured 0.0046


def test_backstepping_tracks_and_estimates(scalar_pair):
    bs, _ = scalar_pair
    assert mse(bs, "ref.y", "plant.y", 50, 100) < 6e-4                    # measured 4.2e-4
    assert mse(bs, "ref.y", "plant.y", 80, 100) < 1e-4                    # measured 7.1e-5
    # the estimates move towards theta = [-0.1, -0.1] from 0 (no persistent excitation: not all the way)
    assert -0.1 < bs["bs.theta_hat1"][-1] < -0.06                          # measured -0.081
    assert -0.11 < bs["bs.theta_hat2"][-1] < -0.08                         # measured -0.090
    np.testing.assert_allclose(bs["bs.e"][1:], (bs["plant.y"] - bs["ref.y"])[:-1], atol=1e-14)


def test_scalar_plant_finite_escape_stops_the_run_with_the_time(project_build):
    """Eq. (38) below its unstable equilibrium, with a controller too weak to save it."""
    limit = 1e3

    def hit(t, x):
        return x[0] + limit
    hit.terminal = True
    # backstepping with c and Gamma ~ 0 and theta_hat = 0: u = y_d' (the feed-forward only)
    sol = solve_ivp(lambda t, x: [scalar_rhs(x[0], 0.5 * 2 * np.pi / 20 * np.cos(2 * np.pi * t / 20))],
                    (0, 60), [-3.0], events=hit, rtol=1e-10, atol=1e-12, max_step=1e-3)
    t_esc = float(sol.t_events[0][0])
    with pytest.raises(SimulationError, match="finite escape") as info:
        simulate(project_build.ssps["backstepping_scalar"], stop_time=20,
                 overrides=["plant.y0=-3", "bs.c=1e-12", "bs.Gamma11=1e-12", "bs.Gamma22=1e-12"])
    e = info.value
    assert e.component == "plant"
    assert e.time == pytest.approx(t_esc, abs=2e-3)                       # measured escape ~3.4 s
    assert np.isfinite(e.result["plant.y"]).all()


# ----------------------------------------------------------------------------- other importers
@pytest.mark.parametrize("loop, stop", [("honn_hammerstein", 3.0), ("honn_dcmotor", 3.0),
                                        ("honn_scalar", 1.0), ("backstepping_scalar", 1.0)])
def test_libcosim_runs_each_honn_loop_like_our_jacobi(project_build, loop, stop):
    from cosim_harness import compare_with_libcosim

    worst = compare_with_libcosim(project_build.ssps[loop], rtol=1e-9, stop_time=stop)
    assert max(worst.values()) <= 1e-9


def test_same_seed_bit_identical_other_seed_different(project_build, hammerstein):
    ssp = project_build.ssps["honn_hammerstein"]
    again = simulate(ssp)
    assert again.tobytes() == hammerstein.tobytes()
    other = simulate(ssp, overrides=["honn.seed=9"], stop_time=1.0)
    assert not np.array_equal(other["honn.u"], hammerstein["honn.u"][:len(other)])
