"""Aftab & Shafiq 2015 (LNT), simulation examples: the paper's claims checked on the built FMUs and loops.

Loops (``ssp/``): lnt_ex1_arm (+ variants stable, tuned), gdnn_ex1_arm, lnt_ex2_map, gdnn_ex2_map,
lnt_rem42_linear, laf_rem42_linear.  Runs are shortened to 40 s (the paper's figures span 200 s;
the 200 s numbers are printed by ``examples/lnt_figures.py`` and listed in docs/reproduction.md).
Every bound below was measured on these runs; the measured value is in the comment next to it.

Row alignment of LNT results (controllers/lnt_fmu.py): row j holds u_C(j), u_E(j), e_E(j) and
e_C(j-1) (the feedthrough value of the step just taken).
"""
from __future__ import annotations

import math
import shutil

import numpy as np
import pytest

from aicosim import metrics
from aicosim.errors import SimulationError, UserError
from aicosim.loading import load_system
from aicosim.ssdwrite import Comp, write_loop
from aicosim.stepping import Execution, simulate
from aicosim.controllers.lnt import LNT

LOOPS = ["lnt_ex1_arm", "gdnn_ex1_arm", "lnt_ex2_map", "gdnn_ex2_map", "lnt_rem42_linear", "laf_rem42_linear"]
STOP = 40.0


def _m(r, spec, out, ref="ref.y"):
    return metrics.compute(r, spec, ref, out)


@pytest.fixture(scope="module")
def runs(project_build):
    """The working loops, 40 s each (about 40 s of wall time together on this machine)."""
    S = project_build.ssps
    uC0, uE0 = LNT(beta_C=0.65, beta_E=0.985, seed=1).initial_outputs
    return {
        "ex2": simulate(S["lnt_ex2_map"], stop_time=STOP, record=["lnt.*", "ref.y", "plant.*"]),
        "ex2_gd": simulate(S["gdnn_ex2_map"], stop_time=STOP),
        "ex1_tuned": simulate(S["lnt_ex1_arm"], stop_time=STOP, variant="tuned"),
        "ex1_stable": simulate(S["lnt_ex1_arm"], stop_time=STOP, variant="stable"),
        "ex1_gd": simulate(S["gdnn_ex1_arm"], stop_time=STOP),
        "ex1_gd_slow": simulate(S["gdnn_ex1_arm"], stop_time=STOP, variant="slow"),
        "rem_lnt": simulate(S["lnt_rem42_linear"], stop_time=STOP),
        "rem_laf": simulate(S["laf_rem42_linear"], stop_time=STOP),
        "rem_laf_matched": simulate(S["laf_rem42_linear"], stop_time=STOP,
                                    overrides=[f"laf.u_C0={uC0!r}", f"laf.u_E0={uE0!r}"]),
    }


# ------------------------------------------------------------- 1. open-loop identification
def _open_loop(tmp_path, project_build, name, comps, conns, stop, step):
    folder = write_loop(tmp_path / name, name, comps, conns, stop=stop, step=step)
    (folder / "resources").mkdir()
    for c in {c.fmu for c in comps}:
        shutil.copy(project_build.fmus[c], folder / "resources" / f"{c}.fmu")
    return simulate(folder)


def test_open_loop_identification_eq17(tmp_path, project_build):
    """Figs. 6(b), 12 and eq. (17): y_SYS, t_SYS and beta_C = t_SYS / y_SYS from unit-step responses."""
    step = Comp("u", "SineSource", outputs=["y"], params={"step_time": 0.0, "step_value": 1.0})
    # stabilised arm (K = 3): y'' + y' + sin y + 3 y = 1
    arm = _open_loop(tmp_path, project_build, "arm_step",
                     [step, Comp("fb", "OutputFeedback", ["u", "y"], ["u_new"], {"gain": 1.0, "K": 3.0}),
                      Comp("arm", "SingleLinkArm", ["u"], ["y", "dy"])],
                     [("u.y", "fb.u"), ("arm.y", "fb.y"), ("fb.u_new", "arm.u")], stop=20.0, step=1e-3)
    t, y = arm["time"], arm["arm.y"]
    y_ss = y[-1]
    assert y_ss == pytest.approx(0.25065, abs=2e-5)                # sin(y) + 3y = 1: 0.250654; paper 0.25
    t10, t90 = t[np.argmax(y >= 0.1 * y_ss)], t[np.argmax(y >= 0.9 * y_ss)]
    t05, t95 = t[np.argmax(y >= 0.05 * y_ss)], t[np.argmax(y >= 0.95 * y_ss)]
    assert t90 - t10 == pytest.approx(0.63, abs=0.01)              # measured 0.632 s (10-90 %)
    assert t95 - t05 == pytest.approx(0.74, abs=0.01)              # measured 0.744 s (5-95 %); paper 0.7 s
    assert (t95 - t05) / y_ss == pytest.approx(2.96, abs=0.05)     # eq. (17): 2.96 (paper: 0.7/0.25 = 2.8)
    assert np.max(y) / y_ss == pytest.approx(1.44, abs=0.01)       # 44 % overshoot (plant_models.md 1.2)
    # noisy map, unit step, noise off: DC gain 3.6426 reached from the first sample 6.0 (Fig. 12)
    mp = _open_loop(tmp_path, project_build, "map_step",
                    [step, Comp("plant", "NoisyNonlinearMap", ["u"], ["y", "rho"], {"noise": 0.0})],
                    [("u.y", "plant.u")], stop=0.05, step=1e-3)
    rho = mp["plant.rho"]
    ref = [0.0]
    for _ in range(len(rho) - 1):                                  # eq. (21) with u = 1, independently
        ref.append(math.sin(ref[-1]) + 5.0 + math.cos(ref[-1]))
    np.testing.assert_allclose(rho, ref, rtol=1e-14)
    np.testing.assert_allclose(rho[1:4], [6.0, 5.681, 5.257], atol=1e-3)
    assert rho[-1] == pytest.approx(3.6426, abs=1e-4)              # paper 3.65
    t_sys = (3.6426 / 6.0) * 1e-3                                  # linear interpolation: 0.61 ms (paper 0.0006 s)
    assert t_sys / rho[-1] == pytest.approx(0.00016, rel=0.05)     # eq. (17): paper beta_C = 0.00016
    # eq. (18): DC gain 2.5, 40 % overshoot; eq. (17) would give about 1.6, not the chosen 0.65
    tf = _open_loop(tmp_path, project_build, "tf_step",
                    [step, Comp("plant", "TransferFunction", ["u"], ["y"])],
                    [("u.y", "plant.u")], stop=100.0, step=0.02)
    t, y = tf["time"], tf["plant.y"]
    assert y[-1] == pytest.approx(2.5, abs=1e-3)
    assert np.max(y) == pytest.approx(3.50, abs=0.01)              # peak 3.50 at 9.5 s
    rise = t[np.argmax(y >= 0.9 * 2.5)] - t[np.argmax(y >= 0.1 * 2.5)]
    assert rise / 2.5 == pytest.approx(1.63, abs=0.02)             # measured 4.08 s / 2.5


# -------------------------------------------------- 2. Lemma 1 and Theorem 1 on the running FMU
def test_lemma1_network_output_equals_delta_every_sample(runs):
    """Ex. 2 (paper parameters, ordering 0): u_E(k) = delta_E(k), u_C(k) = delta_C(k) (eqs. 8, 9, 11)."""
    r = runs["ex2"]
    cC, cE = math.sqrt(0.00016), math.sqrt(0.75)
    uC, uE, eC, eE = r["lnt.u_C"], r["lnt.u_E"], r["lnt.e_C"], r["lnt.e_E"]
    # delta_E(k) = sqrt(beta_E) e_E(k-1) + u_C(k-1);  delta_C(k) = sqrt(beta_C) e_C(k-1) + u_E(k)
    assert np.max(np.abs(uE[1:] - (cE * eE[:-1] + uC[:-1]))) < 1e-10      # measured 1.1e-16
    assert np.max(np.abs(uC[1:] - (cC * eC[1:] + uE[1:]))) < 1e-10        # measured 1.1e-16
    assert np.array_equal(r["lnt.u"], uC)
    # well conditioned throughout: hidden layer unchanged (finding 1), moderate weights
    assert np.max(r["lnt.s_drift"]) < 1e-11                                # measured 4.4e-13
    assert np.max(r["lnt.w_max"]) < 20.0                                   # measured 8.16


def test_theorem1_lyapunov_decrease_on_the_running_fmu(project_build):
    """Eq. (7) per network: dV = (beta - 1) e(k-1)^2, negative for beta < 1, positive for beta_C = 2.8."""
    # controller first: the NNE's error is its own network error, e_E(k) = sqrt(beta_E) e_E(k-1) (eq. 10)
    r = simulate(project_build.ssps["lnt_ex2_map"], stop_time=1.0, overrides=["lnt.ordering=1"])
    eE = r["lnt.e_E"]
    # e_E = u_E - u_C is a difference of O(1) numbers: usable while well above their rounding
    live = np.abs(eE[:-1]) > 1e-6 * max(1.0, np.max(np.abs(r["lnt.u"])))
    assert live[:60].all()
    V = eE ** 2
    np.testing.assert_allclose(V[1:][live], 0.75 * V[:-1][live], rtol=1e-8)   # V_E(k) = beta_E V_E(k-1)
    assert np.all(np.diff(V[:np.argmax(~live) or None]) < 0)
    # estimator first, paper Ex. 1: the NNC's one-step Lyapunov difference has the sign of beta_C - 1
    r = simulate(project_build.ssps["lnt_ex1_arm"], stop_time=2.0)
    uC, uE, eC = r["lnt.u_C"], r["lnt.u_E"], r["lnt.e_C"]
    dV = (uC[1:] - uE[1:]) ** 2 - eC[1:] ** 2                  # V_C(k) - e_C(k-1)^2
    nz = eC[1:] ** 2 > 1e-20
    np.testing.assert_allclose(dV[nz], (2.8 - 1.0) * eC[1:][nz] ** 2, rtol=1e-8)
    assert np.all(dV[nz] > 0)          # beta_C = 2.8 > 1 violates Theorem 1's 0 < beta < 1


# ------------------------------------------------- 3. the independent reimplementation's findings
def test_finding_hidden_outputs_never_change_in_every_loop(project_build):
    for loop, variant in [("lnt_ex1_arm", "tuned"), ("lnt_ex2_map", None), ("lnt_rem42_linear", None)]:
        r = simulate(project_build.ssps[loop], stop_time=2.0, variant=variant, record=["lnt.s_drift"])
        assert np.max(r["lnt.s_drift"]) < 1e-12, loop                    # measured <= 1e-13


def test_finding_networks_equal_closed_form_eqs_9_11(runs):
    """LNTController and LinearAdaptiveFilterController (eqs. 9, 11 alone), same initial outputs: equal."""
    a, b = runs["rem_lnt"], runs["rem_laf_matched"]
    for v in ("u", "u_C", "u_E", "e_E", "e_C"):
        assert np.max(np.abs(a[f"lnt.{v}"] - b[f"laf.{v}"])) < 1e-10, v   # measured 3.8e-15 (u)
    assert np.max(np.abs(a["plant.y"] - b["plant.y"])) < 1e-10


def _initial_outputs(seed, x, alpha=1.0, m=4, n=4, w=1.0):
    """u_C(-1), u_E(-1) from the documented draw order (NNC w1, w2, then NNE w1, w2), independently."""
    rng = np.random.default_rng(seed)
    outs = []
    for _ in range(2):
        w1 = rng.uniform(-w, w, (n, m))
        w2 = rng.uniform(-w, w, n)
        outs.append(float(w2 @ np.tanh(alpha * w1 @ np.full(m, x))))
    return outs


def test_finding_x_acts_only_through_the_initial_outputs_fig11(project_build):
    """Fig. 11: sigma over x from 0.01 to 10 (Ex. 1, tuned variant, 10 s runs).

    Refines finding 3: the control law does not depend on x; x changes only the outputs of the
    random initial networks (the state at k = -1), hence the start-up transient.  So each run equals
    the closed form started from those outputs, and sigma(x) does not show the paper's rise below 0.1.
    """
    cC, cE = math.sqrt(1e4), math.sqrt(0.999)
    sig = {}
    for x in (0.01, 0.03, 0.1, 0.3, 1.0, 3.0, 10.0):
        with load_system(project_build.ssps["lnt_ex1_arm"], variant="tuned", overrides=[f"lnt.x={x}"]) as s:
            with Execution(s, stop_time=10.0) as ex:
                ex.advance()
                r = ex.result()
                warned = [m for m in ex.messages() if m[1] >= 1]
        assert warned == []                              # no guard fired, even at x = 10
        uC, uE = _initial_outputs(1, x)
        eC = r["lnt.e_C"]
        eE = uE - uC
        ref = np.empty(len(r))
        for j in range(len(r)):                          # eqs. (9), (11), ordering 0
            uE = cE * eE + uC
            uC = cC * (eC[j] if j else 0.0) + uE
            eE = uE - uC
            ref[j] = uC
        assert np.max(np.abs(r["lnt.u"] - ref)) < 1e-8 * np.max(np.abs(ref)), x   # measured 3e-13 relative
        sig[x] = _m(r, "sigma", "arm.y")
    s = np.array(list(sig.values()))
    # measured sigma: 0.0118, 0.0118, 0.0120, 0.0125, 0.0172, 0.0197, 0.0196 (x = 0.01 ... 10)
    assert np.all((s > 0.010) & (s < 0.022))
    assert sig[0.01] <= sig[1.0]                         # the paper's Fig. 11 has large sigma below 0.1


def test_finding_ex1_paper_parameters_diverge_with_a_clear_error(project_build):
    """beta_C = 2.8, T = 1 ms: the loop diverges in every ordering; the run stops naming arm, y and t."""
    with pytest.raises(SimulationError) as info:
        simulate(project_build.ssps["lnt_ex1_arm"], stop_time=30.0)
    e = info.value
    assert e.component == "arm"
    assert e.time == pytest.approx(20.548, abs=0.01)               # measured 20.548 s
    assert "y (arm angle, rad)" in str(e) and "diverged" in str(e) and "t = 20.548" in str(e)
    assert len(e.result) == 20549                                  # rows up to the failure are kept
    assert np.all(np.isfinite(e.result["arm.y"]))
    with pytest.raises(SimulationError) as info:
        simulate(project_build.ssps["lnt_ex1_arm"], stop_time=30.0, overrides=["lnt.ordering=1"])
    assert info.value.component == "arm" and info.value.time == pytest.approx(1.508, abs=0.01)
    # the equivalent law's integral gain sqrt(beta_C) (1 - sqrt(beta_E)) / T falls with T: at T = 10 ms
    # the same parameters give a stable (coarse) loop
    r = simulate(project_build.ssps["lnt_ex1_arm"], stop_time=STOP, step_size=0.01)
    assert _m(r, "sigma:last-half", "arm.y") < 0.17                 # measured 0.145 (0.254 over 200 s)


# ----------------------------------------------------------------- 4. e_C against e_E, eq. (13)
@pytest.mark.parametrize("name,beta_C,beta_E", [("ex2", 0.00016, 0.75), ("ex1_stable", 2.8, 0.995),
                                                 ("ex1_tuned", 1e4, 0.999), ("rem_lnt", 0.65, 0.985)])
def test_error_relation_eq13(runs, name, beta_C, beta_E):
    """Steady state (last half): e_C against e_E is a line of slope -1/sqrt(beta_C), not +gamma.

    With ordering 0, e_E(k) = -sqrt(beta_C) e_C(k-1) exactly (eq. 12 with its minus sign); the paper's
    gamma = sqrt(beta_E/beta_C) differs from 1/sqrt(beta_C) by the factor sqrt(beta_E): 0.3 % for
    Ex. 1 (0.593 vs 0.598), 13 % for Ex. 2 (68.5 vs 79.1).
    """
    r = runs[name]
    h = len(r) // 2
    eE, eC_lag = r["lnt.e_E"][h:], r["lnt.e_C"][h:]     # same row: e_E(k), e_C(k-1)
    slope = float(eE @ eC_lag / (eE @ eE))
    assert slope == pytest.approx(-1.0 / math.sqrt(beta_C), rel=1e-9)
    assert np.max(np.abs(eC_lag - slope * eE)) < 1e-10 * np.max(np.abs(eC_lag))   # measured <= 3e-14
    gamma = math.sqrt(beta_E / beta_C)
    assert abs(slope) / gamma == pytest.approx(1.0 / math.sqrt(beta_E), rel=1e-9)
    # same-sample pairs e_C(k), e_E(k) (what Fig. 10(c) / 16(c) plot)
    a, c = eE[:-1], eC_lag[1:]
    corr = float(np.corrcoef(a, c)[0, 1])
    if name == "ex2":
        assert abs(corr) < 0.1          # measured -0.045: the unfiltered noise hides the relation
    else:
        assert corr < -0.99999          # measured -0.999999 (slowly varying errors)


# -------------------------------------------------------------------------- 5. tracking
@pytest.mark.parametrize("name,out,rms_b,max_b,sig_b", [
    ("ex2", "plant.y", 0.065, 0.14, 0.070),            # measured 0.0594, 0.126, 0.0631 (noise std 0.058)
    ("ex1_tuned", "arm.y", 0.0055, 0.015, 0.0060),      # measured 0.00451, 0.0127, 0.00489
    ("ex1_stable", "arm.y", 0.10, 0.28, 0.11),          # measured 0.0861, 0.251, 0.0964
    ("rem_lnt", "plant.y", 0.0045, 0.0080, 0.0040),     # measured 0.00370, 0.00680, 0.00340
    ("rem_laf", "plant.y", 0.0045, 0.0080, 0.0040),     # measured 0.00370, 0.00680, 0.00340
    ("ex2_gd", "plant.y", 0.26, 1.10, 0.55),            # measured 0.228, 0.970, 0.485 (still learning)
    ("ex1_gd", "arm.y", 1.25, 2.4, 0.95),               # measured 1.07, 2.11, 0.812 (limit cycle)
    ("ex1_gd_slow", "arm.y", 0.25, 0.52, 0.20),         # measured 0.211, 0.449, 0.173 (still learning)
])
def test_tracking_bounds(runs, name, out, rms_b, max_b, sig_b):
    r = runs[name]
    assert _m(r, "rms:last-half", out) < rms_b
    assert _m(r, "max:last-half", out) < max_b
    assert _m(r, "sigma:last-half", out) < sig_b


def test_ex2_tracking_against_the_noise_free_output(runs):
    r = runs["ex2"]
    assert _m(r, "rms:last-half", "plant.rho") < 0.015          # measured 0.0129
    assert _m(r, "max:last-half", "plant.rho") < 0.040          # measured 0.0352
    # the measured error is the noise: y - rho = zeta, uniform in [-0.1, 0.1]
    zeta = r["plant.y"] - r["plant.rho"]
    assert np.max(np.abs(zeta)) <= 0.1 and np.std(zeta) == pytest.approx(0.1 / math.sqrt(3), rel=0.02)
    # u_C follows u_E closely (Fig. 15a): their difference is sqrt(beta_C) e_C(k-1)
    h = len(r) // 2
    d = r["lnt.u_C"][h:] - r["lnt.u_E"][h:]
    assert np.max(np.abs(d)) < 0.002 and np.max(np.abs(r["lnt.u"][h:])) > 0.1   # measured 0.0017, 0.19


# --------------------------------------------------------------------- 6. against the baselines
def test_lnt_against_gdnn_steady_state(runs):
    """Paper: GDNN steady-state error about 10x the LNT's on Ex. 1; 'very large' on Ex. 2."""
    ratio = lambda a, b, out: _m(runs[a], "rms:last-half", out) / _m(runs[b], "rms:last-half", out)
    assert 150 < ratio("ex1_gd", "ex1_tuned", "arm.y") < 350        # measured 238 (40 s; 46 over 200 s)
    assert 9 < ratio("ex1_gd", "ex1_stable", "arm.y") < 16          # measured 12.4 (40 s; 3.6 over 200 s)
    assert 35 < ratio("ex1_gd_slow", "ex1_tuned", "arm.y") < 60     # measured 46.8 (40 s; 9.6 over 200 s)
    assert 2.0 < ratio("ex1_gd_slow", "ex1_stable", "arm.y") < 3.0  # measured 2.45 (40 s; 0.76 over 200 s)
    assert 3.2 < ratio("ex2_gd", "ex2", "plant.y") < 4.6            # measured 3.85 (noisy; 1.41 over 200 s)
    assert 14 < ratio("ex2_gd", "ex2", "plant.rho") < 21            # measured 17.1 (noise-free; 5.1 over 200 s)


def test_lnt_against_linear_adaptive_filter_transient_fig4(runs):
    """Fig. 4: 'LNT smooth, linear adaptive filter highly oscillatory' -- not reproduced.

    The two are the same recursion; with the LAF's default zero initial outputs the only difference is
    the start, where the LNT carries the random initial outputs of its networks and is the rougher one.
    """
    a, b = runs["rem_lnt"], runs["rem_laf"]
    t = a["time"]
    first = t <= 20.0
    tv = lambda u: float(np.sum(np.abs(np.diff(u[first]))))
    assert tv(a["lnt.u"]) > 2.0 * tv(b["laf.u"])                     # measured 4.49 vs 1.90
    e_lnt = np.max(np.abs((a["ref.y"] - a["plant.y"])[first]))
    e_laf = np.max(np.abs((b["ref.y"] - b["plant.y"])[first]))
    assert e_lnt > 2.0 * e_laf                                       # measured 0.332 vs 0.106
    late = t > 20.0
    assert np.max(np.abs(a["lnt.u"] - b["laf.u"])[late]) < 1e-4      # measured 6.5e-8: the same in steady state


# ----------------------------------------------------------------- reproducibility and errors
def test_same_seed_bit_identical_other_seed_differs(project_build):
    S = project_build.ssps["lnt_ex2_map"]
    a = simulate(S, stop_time=0.5)
    b = simulate(S, stop_time=0.5)
    c = simulate(S, stop_time=0.5, overrides=["plant.seed=8"])
    d = simulate(S, stop_time=0.5, overrides=["lnt.seed=2"])
    assert all(np.array_equal(a[n], b[n]) for n in a.dtype.names)
    assert not np.array_equal(a["plant.y"], c["plant.y"])
    assert not np.array_equal(a["lnt.u"], d["lnt.u"])


def test_lnt_fmu_state_restore_reproduces_the_trajectory(project_build):
    with load_system(project_build.ssps["lnt_ex2_map"]) as s:
        with Execution(s, stop_time=0.4) as ex:
            ex.advance(200)
            snap = ex.save()
            ex.advance(200)
            first = ex.result().copy()
            ex.restore(snap)
            ex.advance(200)
            again = ex.result()
            ex.free(snap)
    assert all(np.array_equal(first[n], again[n]) for n in first.dtype.names)


def test_guards_reach_the_fmu_log(project_build):
    """A vanishing S_j (x = 1e-14) and a saturated neuron (x = 100) are logged once, not NaN."""
    for x, text in [(1e-14, "fell below"), (100.0, "atanh argument")]:
        with load_system(project_build.ssps["lnt_ex2_map"], overrides=[f"lnt.x={x}"]) as s:
            with Execution(s, stop_time=0.05) as ex:
                ex.advance()
                r = ex.result()
                said = [m[3] for m in ex.messages() if m[0] == "lnt" and m[1] >= 1]
        assert any(text in m for m in said), said
        assert sum("reported once" in m for m in said) <= 2          # once per network
        assert np.all(np.isfinite(r["lnt.u"]))


def test_bad_parameters_are_refused_by_name(project_build):
    with pytest.raises(UserError, match="beta_E"):
        simulate(project_build.ssps["lnt_ex2_map"], stop_time=0.01, overrides=["lnt.beta_E=1.0"])
    with pytest.raises(UserError, match="ordering"):
        simulate(project_build.ssps["lnt_ex2_map"], stop_time=0.01, overrides=["lnt.ordering=3"])
    with pytest.raises(UserError, match="strictly proper"):
        simulate(project_build.ssps["lnt_rem42_linear"], stop_time=0.01, overrides=["plant.b[5]=1.0"])


# ------------------------------------------------------------------------ external importer
def test_every_lnt_loop_runs_the_same_in_libcosim(project_build):
    from cosim_harness import compare_with_libcosim

    for loop in LOOPS:
        worst = compare_with_libcosim(project_build.ssps[loop], rtol=1e-9, stop_time=0.3)
        assert max(worst.values()) <= 1e-9, loop
