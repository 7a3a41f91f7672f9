"""Shafiq 2005 adaptive IMC as FMUs and loops: what the paper's figures and claims show.

Loops: ``imc_nmp_sim`` (Sec. 5, eqs. 8-9, Figs. 3-7, with variants ``noise``,
``noise_filtered``, ``ripple``, ``ripple_filtered``), ``imc_heating`` (Figs. 9-12, variant
``drift``), ``imc_dcmotor`` (Figs. 14-15), ``imc_pump`` (Figs. 16-17).  Every bound
below carries the value measured when it was set.  Independent computations: the
plant against ``scipy.signal.lfilter``, the NLMS inverse against a numpy least-squares
FIR inverse, the tracking floor against a numpy least-squares optimum over all order-p
FIR inverses (``test_imc_core.ls_tracking_floor``).
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import lfilter

from aicosim.errors import SimulationError, UserError
from aicosim.ssdwrite import Comp, write_loop
from aicosim.stepping import simulate
from aicosim.experiments.imc import (A_TRUE, TRUE, estimates, hold_end_errors, ls_tracking_floor,
                                     nlms_against_least_squares, rls_alone, rms, taps)


# ------------------------------------------------------------------ open loop: RLS alone, NLMS alone
@pytest.fixture(scope="module")
def open_loop(project_build, tmp_path_factory):
    """ARMAPlant FMU driven by i.i.d. uniform levels (one per sample: persistently exciting)."""
    folder = write_loop(tmp_path_factory.mktemp("imc") / "imc_open", "imc_open",
                        [Comp("src", "RandomLevels", [], ["y"], {"low": -1.0, "high": 1.0, "hold": 1.0, "seed": 3}),
                         Comp("plant", "ARMAPlant", ["u"], ["y"])],
                        [("src.y", "plant.u")], stop=20000.0, step=1.0)
    r = simulate(folder, fmu_dirs=[project_build.fmus["ARMAPlant"].parent])
    # row j: plant.u is the input held over step j-1, i.e. u(j-1); plant.y is y(j).  Return u[k] = u(k)
    # and y[k] = y(k) for k = 0 .. N-1.
    return r["plant.u"][1:], r["plant.y"][:-1]


def test_arma_fmu_is_the_difference_equation_of_eqs_8_9(open_loop):
    u, y = open_loop
    np.testing.assert_allclose(y, lfilter([0.0, 1.0, 1.2], A_TRUE, u), rtol=1e-12, atol=1e-12)


def test_rls_alone_converges_to_the_plant_parameters(open_loop):
    u, y = open_loop
    err = rls_alone(u, y)                          # Appendix A, lambda = 1, delta = 1000, no filter, 3000 samples
    assert err < 1e-3                              # the bound; measured 3.8e-5 after 3000 samples


def test_nlms_alone_converges_to_the_least_squares_fir_inverse(open_loop):
    u, y = open_loop
    rel = nlms_against_least_squares(u, y)         # Appendix B against numpy least squares on the same data
    assert rel < 0.025                             # measured 0.011 (NLMS misadjustment at mu = 0.01)


# ------------------------------------------------------------------ closed loop on the NMP plant
@pytest.fixture(scope="module")
def nmp(project_build):
    return simulate(project_build.ssps["imc_nmp_sim"])


def test_nmp_estimates_converge_and_taps_settle(nmp):
    # Fig. 5: the estimates reach the true parameters; Fig. 6: the inverse taps settle
    al = estimates(nmp)
    assert np.max(np.abs(al[-1] - TRUE)) < 1e-3                        # measured 3.8e-5
    assert np.max(np.abs(al[1000] - TRUE)) < 2e-3                      # measured 4.2e-4 at k = 1000
    W = taps(nmp, 10)
    last = W[-1]
    late = np.linalg.norm(W[-1000:] - last, axis=1).max() / np.linalg.norm(last)
    early = np.linalg.norm(W[400:1000] - last, axis=1).max() / np.linalg.norm(last)
    assert late < 0.05                                                 # measured 0.025
    assert early > 0.3                                                 # measured 0.47: they did move


def test_nmp_tracks_r_of_k_minus_L_down_to_the_floor_of_the_zero(nmp):
    # e(k) = r(k-L) - y(k) (Sec. 3); floor: the best order-p FIR inverse of the true plant for this
    # reference, min_Q rms(r(k-L) - P Q r), computed by least squares with numpy
    s = nmp["time"] >= 2000
    e = nmp["imc.r_delayed"] - nmp["plant.y"]
    ours = rms(e[s]) / rms(nmp["ref.y"][s])
    floor = ls_tracking_floor(nmp["ref.y"], 10, 5)
    assert floor == pytest.approx(0.0652, abs=5e-4)                    # square wave, p = 10, L = 5
    assert 0.95 * floor <= ours <= 1.25 * floor                        # measured ours = 0.0735 = 1.13 floor
    # the zero at -1.2 is what limits it: the same loop with B = 1 + 0.8 q^-1 (zero -0.8) is inside the
    # unit circle and an FIR inverse of order 10 then has a much lower floor
    mp = ls_tracking_floor(nmp["ref.y"], 10, 5, B=np.array([1.0, 0.8]))
    assert mp < 0.5 * floor                                            # measured 0.025 vs 0.065


def test_nmp_control_bounded_and_closed_loop_roots_inside_the_unit_circle(nmp):
    # Fig. 4: bounded control; Fig. 7 / eq. (7): roots of D(z) inside the unit circle after the transient
    assert np.max(np.abs(nmp["imc.u"])) < 1.2                          # measured 1.04
    k = nmp["time"]
    assert np.max(nmp["imc.rho"][k >= 40]) < 0.7                       # measured 0.651 (0.424 at the end)
    assert np.max(nmp["imc.rho"]) < 0.9                                # measured 0.865 during the transient
    assert np.min(nmp["imc.margin7"]) > 0.3                            # measured 0.360: eq. (7) holds
    # the internal model's poles converge to those of eq. (8): |-0.25 +- 0.1936j| = sqrt(0.1)
    assert nmp["imc.rho_model"][-1] == pytest.approx(np.sqrt(0.1), abs=1e-4)


def test_nmp_tracks_while_the_estimates_are_still_converging(nmp):
    # Sec. 6: "the plant output converges to the desired trajectory while the estimated parameters of
    # the plant and the approximate inverse system are still in the convergence process"
    w = slice(120, 400)
    W = taps(nmp, 10)
    still = np.linalg.norm(W[w] - W[-1], axis=1).min() / np.linalg.norm(W[-1])
    assert still > 0.4                                                 # measured 0.47: far from final
    assert np.max(np.abs(estimates(nmp)[w] - TRUE)) > 1e-3             # measured 5.9e-3
    e = nmp["imc.r_delayed"] - nmp["plant.y"]
    final = rms(e[2000:])
    assert rms(e[w]) < 0.15                                            # measured 0.121 (square wave +-1)
    assert rms(e[w]) < 2.0 * final                                     # measured 1.65 x the final error


@pytest.fixture(scope="module")
def disturbed(project_build):
    return {v: simulate(project_build.ssps["imc_nmp_sim"], variant=v)
            for v in ("noise", "noise_filtered", "ripple", "ripple_filtered")}


def _bias(r):
    return float(np.max(np.abs(estimates(r)[2000:].mean(axis=0) - TRUE)))


def test_white_noise_biases_rls_and_the_low_pass_filter_does_not_remove_it(disturbed):
    plain, filt = disturbed["noise"], disturbed["noise_filtered"]
    # plain RLS under white output noise (sigma 0.1) is biased (equation-error noise A(q)v is coloured)
    assert _bias(plain) > 0.3                                          # measured 0.60 (b1: 0.60 for 1.2)
    # the Appendix A low pass on u and y does not unbias it: it colours the noise further
    assert _bias(filt) > _bias(plain)                                  # measured 2.0
    # tracking holds anyway: the inverse is trained on the measured plant output, the model only cancels y
    for r in (plain, filt):
        e = r["imc.r_delayed"] - r["plant.y_true"]
        assert rms(e[2000:]) < 0.22                                    # measured 0.173 / 0.186
        assert np.max(r["imc.rho"][40:]) < 0.95                        # measured 0.873 / 0.871


def test_narrow_band_disturbance_is_removed_by_the_filter(disturbed):
    plain, filt = disturbed["ripple"], disturbed["ripple_filtered"]
    assert _bias(plain) > 0.3                                          # measured 0.51
    assert _bias(filt) < 0.02                                          # measured 0.007: unbiased enough
    # with the biased model eq. (7) fails somewhere and D(z) gets close to the unit circle
    assert np.min(plain["imc.margin7"][40:]) < 0                       # measured -0.062
    assert np.max(plain["imc.rho"][40:]) > 0.95                        # measured 0.972
    assert np.min(filt["imc.margin7"][40:]) > 0.3                      # measured 0.360
    assert np.max(filt["imc.rho"][40:]) < 0.9                          # measured 0.848
    for r in (plain, filt):
        e = r["imc.r_delayed"] - r["plant.y_true"]
        assert rms(e[2000:]) < 0.12                                    # measured 0.103 / 0.098


# ------------------------------------------------------------------ lab loops
LAB = {
    # loop: (plant output, hold of the set-points (s), hold-end error bound, measured)
    "imc_heating": ("heater.y", 20.0, 0.09, 0.071),
    "imc_dcmotor": ("motor.v_tacho", 5.0, 0.06, 0.045),
    # the pump's dead zone makes its estimated model drift (test_pump_loop_and_its_estimated_model), and how
    # far, at the second set-point, depends on rounding: 0.065 V on the machine the committed numbers come from, 0.126 V (2.1 % of the
    # largest set-point; model pole up to |z| = 1.39 instead of 1.04) on an AMD EPYC, whose numpy and
    # OpenBLAS kernels round differently (docs/reproduction.md, "Numbers and the CPU")
    "imc_pump": ("pump.y", 8.0, 0.15, 0.065),
}
#: hold-end error bound as a share of the largest set-point (measured 1.2 %, 0.5 %, 1.1 %; pump 2.1 % on the EPYC)
LAB_SHARE = {"imc_heating": 0.02, "imc_dcmotor": 0.02, "imc_pump": 0.025}


@pytest.fixture(scope="module")
def lab(project_build):
    return {name: simulate(project_build.ssps[name]) for name in LAB}


@pytest.mark.parametrize("loop", list(LAB))
def test_lab_loop_tracks_its_set_points_with_bounded_control(lab, loop):
    out, hold, bound, _measured = LAB[loop]
    r = lab[loop]
    err = hold_end_errors(r, out, hold)
    assert np.all(err < bound), err                 # measured max 0.071 V / 0.045 V / 0.065 V
    levels = r["ref.y"]
    # within LAB_SHARE of the largest set-point; what is left is the offset of the
    # model's DC error (App. A fits one-step predictions; the DC gain of the fit is poorly conditioned)
    assert np.all(err < LAB_SHARE[loop] * np.max(levels))
    u = r["imc.u"]
    at_limit = np.mean((u <= 1e-9) | (u >= 10.0 - 1e-9))     # at an end of the D/A range 0-10 V
    assert at_limit < 0.015                         # measured 0.005 / 0.002 / 0.0095: only at set-point steps


def test_dc_motor_stays_within_its_ratings(lab):
    r = lab["imc_dcmotor"]
    assert np.max(np.abs(r["amp.v_a"])) < 24.0      # measured 16.7 V: the amplifier never saturates
    assert np.max(np.abs(r["motor.current"])) < 3.0  # measured 1.63 A (amplifier limit 15 A)
    assert np.max(r["motor.speed"]) < 3200.0        # measured 2814 rpm


def test_pump_loop_and_its_estimated_model(lab):
    r = lab["imc_pump"]
    assert np.max(r["pump.flow"]) < 5.0             # measured 3.93 L/min
    t = r["time"]
    # the dead zone makes the through-the-origin ARMA model of eq. (1) wrong at every operating point;
    # with forgetting and no excitation during a hold it drifts to a pole at |z| slightly above 1
    # (an integrator absorbing the offset) for about 3 s without losing the loop
    unstable = np.mean(r["imc.rho_model"][t > 2] >= 1.0)
    assert unstable < 0.1                           # measured 0.074 (12.5-15.4 s), max |z| 1.041
    assert np.max(np.abs(r["imc.yhat"])) < 10.0     # measured 6.0


def test_heating_parameters_drift_with_the_operating_point(project_build, lab):
    # Fig. 11: "parameters of the system change as the reference input to the system varies"
    def dc_gains(r):
        t = r["time"]
        al = estimates(r)
        g = (al[:, 2] + al[:, 3]) / (1 + al[:, 0] + al[:, 1])
        idx = [np.searchsorted(t, e - 0.1) for e in np.arange(20.0, 200.0 + 1e-9, 20.0)]
        return g[idx], r["ref.y"][idx], r["heater.x1"][idx]

    g_off, _, _ = dc_gains(lab["imc_heating"])
    drift = simulate(project_build.ssps["imc_heating"], variant="drift")
    g_on, levels, x1 = dc_gains(drift)
    assert np.ptp(g_off) < 0.005                    # measured 0.0002: constant 0.850 without drift
    assert np.ptp(g_on) > 0.1                       # measured 0.131 (0.808 at 6 V .. 0.938 at 2.5 V)
    # the estimated DC gain follows the local (secant) gain K(x1) = 0.85 (1 - 0.05 (x1 - 5)) of the plant
    k_local = 0.85 * (1 - 0.05 * (x1 - 5.0))
    ok = levels != 2.5
    assert np.max(np.abs(g_on[ok] - k_local[ok])) < 0.005    # measured 0.0009
    # except after the largest step down (6 -> 2.5 V), where it stays 2 % low and the loop keeps an offset
    # (IMC is offset-free only when the model's DC gain is right)
    assert np.all(np.abs(g_on[~ok] - k_local[~ok]) < 0.03)    # measured 0.021
    y_low = drift["heater.y"][np.searchsorted(drift["time"], [99.9, 199.9])]
    np.testing.assert_allclose(y_low, 2.435, atol=0.02)        # measured 2.435 (set-point 2.5)


# ------------------------------------------------------------------ L and p
def test_sweep_of_the_inverse_delay_L_on_the_nmp_plant(project_build):
    # the floor of the zero at -1.2 falls as 1.2^-(L-d) while L <= p; beyond p + d the FIR cannot reach
    # u(k-L) and tracking breaks down
    out = {}
    for L in (2, 5, 8, 12):
        r = simulate(project_build.ssps["imc_nmp_sim"], stop_time=3000.0,
                     overrides=[f"imc.L={L}", "imc.diag_every=0"], record=["imc.r_delayed", "plant.y", "ref.y"])
        e = r["imc.r_delayed"] - r["plant.y"]
        out[L] = (rms(e[1500:]), ls_tracking_floor(r["ref.y"], 10, L))
    # measured (rms, floor): L=2 (0.132, 0.113), 5 (0.073, 0.065), 8 (0.049, 0.038), 12 (0.283, 0.235)
    assert out[2][0] > out[5][0] > out[8][0]
    for L, (ours, floor) in out.items():
        assert floor * 0.95 <= ours <= 1.5 * floor, (L, ours, floor)
    assert out[12][0] > 4 * out[8][0]


def test_sweep_of_the_inverse_order_p_on_the_heating_process(project_build):
    # Sec. 6: with few taps the inverse changes a lot when the reference changes while the tracking error
    # does not change much; about ten taps change little; more than ten give similar results
    res = {}
    for p in (2, 4, 9, 16):
        r = simulate(project_build.ssps["imc_heating"], variant="drift",
                     overrides=[f"imc.p={p}", "imc.diag_every=0"],
                     record=["imc.r_delayed", "heater.y", "imc.q[*]"])
        s = r["time"] > 100.0
        W = taps(r, p)[s]
        wm = W.mean(axis=0)
        res[p] = (rms((r["imc.r_delayed"] - r["heater.y"])[s]),
                  np.linalg.norm(W - wm, axis=1).max() / np.linalg.norm(wm))
    # measured (rms, relative tap variation): p=2 (0.265, 0.295), 4 (0.209, 0.148), 9 (0.215, 0.096),
    # 16 (0.216, 0.072)
    var = [res[p][1] for p in (2, 4, 9, 16)]
    assert var == sorted(var, reverse=True)                # fewer taps, larger changes with the reference
    assert res[2][1] > 2.5 * res[9][1]                     # measured 3.1x
    assert res[9][1] < 1.5 * res[16][1]                    # measured 1.3x: more than ten adds little
    assert res[4][0] == pytest.approx(res[9][0], rel=0.05)     # tracking: 4 taps already as good as 9
    assert res[16][0] == pytest.approx(res[9][0], rel=0.05)    # and 16 no better
    assert res[2][0] > 1.15 * res[9][0]                    # measured 1.23x: too few taps do cost tracking


def test_jacobi_adds_one_sample_to_the_plant_delay(project_build):
    # Jacobi (libcosim's algorithm) delays imc.u -> plant.u by one sample: the controller must then be told
    # d = 2; with the Gauss-Seidel d = 1 the identified model is wrong
    ssp = project_build.ssps["imc_nmp_sim"]
    errs = {}
    for d in (1, 2):
        r = simulate(ssp, algorithm="jacobi", overrides=[f"imc.d={d}", "imc.plant_known=false", "imc.diag_every=0"],
                     record=["imc.a[*]", "imc.b[*]"])
        errs[d] = np.max(np.abs(estimates(r)[-1] - TRUE))
    assert errs[2] < 1e-3                         # measured 5.3e-5
    assert errs[1] > 0.5                          # measured 1.03 (b0 estimated -0.03)


# ------------------------------------------------------------------ interface, errors, reproducibility
def test_bad_parameters_are_fmi_errors_naming_them(project_build):
    ssp = project_build.ssps["imc_nmp_sim"]
    with pytest.raises((SimulationError, UserError), match="L = 0 must be in|invalid parameter L = 0"):
        simulate(ssp, stop_time=5.0, overrides=["imc.L=0"])
    with pytest.raises((SimulationError, UserError), match="L = 3 must be >= d = 4"):
        simulate(ssp, stop_time=5.0, overrides=["imc.d=4", "imc.L=3"])
    with pytest.raises((SimulationError, UserError), match="filter_F.*must be stable"):
        simulate(ssp, stop_time=5.0, overrides=["imc.filter_F[1]=-2.5"])
    with pytest.raises((SimulationError, UserError), match="invalid parameter mu = 1.5"):
        simulate(ssp, stop_time=5.0, overrides=["imc.mu=1.5"])


def test_same_seed_bit_identical_other_seed_differs(project_build):
    ssp = project_build.ssps["imc_nmp_sim"]
    a = simulate(ssp, stop_time=300.0, variant="noise")
    b = simulate(ssp, stop_time=300.0, variant="noise")
    assert a.tobytes() == b.tobytes()
    c = simulate(ssp, stop_time=300.0, variant="noise", overrides=["imc.seed=2"])
    d = simulate(ssp, stop_time=300.0, variant="noise", overrides=["plant.seed=2"])
    assert not np.array_equal(a["imc.u"], c["imc.u"]) and not np.array_equal(a["plant.y"], d["plant.y"])


@pytest.mark.parametrize("loop,stop", [("imc_nmp_sim", 60.0), ("imc_heating", 6.0), ("imc_dcmotor", 0.6),
                                       ("imc_pump", 0.6)])
def test_libcosim_runs_each_imc_loop_like_our_jacobi(project_build, loop, stop):
    from cosim_harness import compare_with_libcosim

    worst = compare_with_libcosim(project_build.ssps[loop], rtol=1e-9, stop_time=stop)
    assert worst
