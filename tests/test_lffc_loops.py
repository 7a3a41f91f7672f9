"""Ali et al. 2010 (U-model LFFC): the loops, built as FMUs and SSPs, against the paper's claims.

Measured numbers are in comments next to their bounds; docs/reproduction.md (section "U-model
LFFC") sets them beside the paper's.  Runs are shortened (heat exchanger 120 s of the loops'
300 s; robot loops at their 60 s).
"""
from __future__ import annotations

import shutil

import numpy as np
import pytest

from aicosim.errors import SimulationError, UserError
from aicosim.metrics import compute
from aicosim.stepping import simulate
from aicosim.plants.lffc_heatex import A_COEF, B_COEF, nonlinearity

HX_LOOPS = ["lffc_heatex_pi", "lffc_heatex_const", "lffc_heatex_adaptive", "lffc_heatex_oracle"]
ROBOT_LOOPS = ["robot_pid_noload", "robot_pid_load", "robot_lffc_noload", "robot_lffc_load",
               "robot_npid_load", "robot_apd_load", "robot_aic_load", "robot_uimc_load"]
HX_STOP = 120.0


def _hx_mse(r, window="all"):
    return np.array([compute(r, f"mse:{window}", f"ref.r[{i}]", f"plant.y_true[{i}]") for i in (1, 2)])


def _robot_mse(r, window="all"):
    return np.array([compute(r, f"mse:{window}", f"kin.theta_d[{i}]", f"arm.theta[{i}]") for i in (1, 2)])


@pytest.fixture(scope="module")
def hx(project_build):
    return {name.split("_")[-1]: simulate(project_build.ssps[name], stop_time=HX_STOP) for name in HX_LOOPS}


@pytest.fixture(scope="module")
def robot(project_build):
    return {name[len("robot_"):]: simulate(project_build.ssps[name]) for name in ROBOT_LOOPS}


# ------------------------------------------------------------------------------ heat exchanger
def test_heat_exchanger_fmu_has_the_x_t_minus_1_timing(hx):
    """Recorded rows: y(t_j) = -a1 y(t_j-1) - a2 y(t_j-2) + B f(u_(j-1)), u_(j-1) held in row j."""
    r = hx["pi"]
    y = np.column_stack([r["plant.y_true[1]"], r["plant.y_true[2]"]])
    u = np.column_stack([r["pid.u[1]"], r["pid.u[2]"]])
    pred = -A_COEF[:, 0] * y[1:-1] - A_COEF[:, 1] * y[:-2] + nonlinearity(u[2:]) @ B_COEF.T
    np.testing.assert_allclose(y[2:], pred, rtol=1e-12, atol=1e-9)


def test_heat_exchanger_mse_pi_online_lffc_and_well_identified_model(hx):
    """The independent finding holds: the online LFFC as written does worse than the PI alone;
    the same control law with a well-identified model (the true plant, frozen) does better."""
    m = {k: _hx_mse(v) for k, v in hx.items()}
    # measured (120 s, 20 dB noise; MSE of r - y_true for y1, y2):
    #   PI [2.66, 1.58]   const [27.6, 4.90]   adaptive [22.5, 4.36]   oracle [1.27, 0.49]
    assert np.all(m["pi"] < [3.2, 1.9]) and np.all(m["pi"] > [2.1, 1.3])
    assert np.all(m["const"] > [20.0, 3.5]) and np.all(m["const"] < [35.0, 6.5])
    assert np.all(m["adaptive"] > [15.0, 3.0]) and np.all(m["adaptive"] < [30.0, 6.0])
    assert np.all(m["oracle"] < [1.6, 0.65])
    assert np.all(m["const"] > 3.0 * m["pi"]) and np.all(m["adaptive"] > 2.0 * m["pi"])   # worse than PI
    assert np.all(m["oracle"] < 0.55 * m["pi"])                                              # 0.48, 0.31


def test_well_identified_model_without_noise_is_about_five_times_better_than_pi(project_build):
    ov = ["plant.noise=false"]
    pi = _hx_mse(simulate(project_build.ssps["lffc_heatex_pi"], stop_time=HX_STOP, overrides=ov))
    orc = _hx_mse(simulate(project_build.ssps["lffc_heatex_oracle"], stop_time=HX_STOP, overrides=ov))
    # measured: PI [1.86, 1.42], oracle [0.41, 0.28]
    assert np.all(orc < 0.3 * pi)


def test_adaptive_rate_obeys_eq38_on_every_sample_and_eq35_holds_while_the_constant_rate_breaks_it(hx):
    a = hx["adaptive"]
    mu, bound, gain = a["lffc.mu_t"][2:], a["lffc.mu_bound"][2:], a["lffc.loop_gain"][2:]
    assert np.all(mu > 0) and np.all(mu < bound)                 # eq. (38), strict, every sample
    assert np.all(mu <= 0.95 * bound * (1 + 1e-12))
    assert gain.max() < 1.0                                       # (N) of eq. (35) over the run: 0.9
    assert gain.max() == pytest.approx(0.9, abs=1e-9)
    c = hx["const"]
    # the paper's constant rate 0.05 violates the small-gain condition on this plant:
    # |y'| reaches about 80 (x'(u) up to ~400 at u = 1), so (N) = max|1 - 0.05 |y'|| > 1
    assert c["lffc.loop_gain"][2:].max() > 1.5                    # measured 3.0


def test_adaptive_rate_learns_worse_at_first_and_better_later_than_the_constant_rate(hx):
    """[A10] Sec. 4, Fig. 5: "initially the performance was not acceptable ... finer tracking after
    some time" -- measured against the constant rate of Fig. 4 on the same run."""
    first = {k: _hx_mse(hx[k], "0-30").sum() for k in ("const", "adaptive")}
    last = {k: _hx_mse(hx[k], "last-60").sum() for k in ("const", "adaptive")}
    # measured (sum of both outputs): first 30 s const 81.5, adaptive 78.5; last 60 s const 9.5,
    # adaptive 5.5.  Both start poorly; the adaptive rate ends about 40 % better.
    assert first["adaptive"] > 8.0 * last["adaptive"]
    assert last["adaptive"] < 0.8 * last["const"]


def test_lffc_applies_feedforward_plus_feedback_within_limits(hx):
    r = hx["const"]
    for i in (1, 2):
        np.testing.assert_allclose(r[f"lffc.u[{i}]"][1:],
                                   np.clip(r[f"lffc.u_ff[{i}]"][1:] + r[f"pid.u[{i}]"][1:], 0.3, 1.0), rtol=1e-15)
    # the well-identified model's inverse converges whenever the set-point is reachable in one step
    conv = hx["oracle"]["lffc.nr_converged"][1:]
    assert conv.mean() > 0.99                                     # measured 0.9997


# ----------------------------------------------------------------------------------- 2-link robot
def test_pid_degrades_a_little_under_the_varying_load_and_lffc_does_not(robot):
    """[A10] Figs. 9-12: MSE over 20-60 s (strings attached at 20 s in the load loops)."""
    m = {k: _robot_mse(robot[k], "20-60") for k in ("pid_noload", "pid_load", "lffc_noload", "lffc_load")}
    # measured: PID no load [0.00282, 0.00213], load [0.00298, 0.00246] (+6 %, +16 %)
    #           LFFC no load [0.0173, 0.0052], load [0.0068, 0.0046]
    assert np.all(m["pid_load"] > m["pid_noload"])
    assert np.all(m["pid_load"] < 1.3 * m["pid_noload"])
    assert np.all(m["lffc_load"] < 1.1 * m["lffc_noload"])
    # but the LFFC + PID tracks worse than the PID alone (no overshoot-free tracking here)
    assert np.all(m["lffc_noload"] > 2.0 * m["pid_noload"])


def test_fig13_mse_table_over_all_schemes(robot):
    """[A10] Fig. 13 (varying load): MSE (sum of both joints, whole 60 s run) as we find it."""
    t = {k: _robot_mse(robot[k]).sum() for k in ("pid_load", "lffc_load", "npid_load", "apd_load", "aic_load",
                                                 "uimc_load")}
    # measured: adaptive PD 0.0064, PID 0.0077, nonlinear PID 0.0081, LFFC + PID 0.022,
    #           adaptive inverse control 0.094, U-model IMC 2.24
    assert t["apd_load"] < t["pid_load"] < t["lffc_load"] < t["aic_load"] < t["uimc_load"]
    assert t["npid_load"] < t["lffc_load"]
    assert t["pid_load"] < 0.01 and t["apd_load"] < 0.008
    assert 0.015 < t["lffc_load"] < 0.05
    # the paper's claim "LFFC best under varying load" does not reproduce
    assert min(t, key=t.get) != "lffc_load"


def test_robot_end_effector_follows_the_targets_with_pid(robot):
    r = robot["pid_noload"]
    late = r["time"] > 2.5
    ex = r["refx.y"][late] - r["kin.x_eff"][late]
    # the joint errors settle within each 3 s hold; the end-effector error at the end of holds is small
    hold_end = np.isclose(np.mod(r["time"][late], 3.0), 2.99, atol=1e-6)
    assert np.max(np.abs(ex[hold_end])) < 2e-3                   # m; measured 1.2e-3


def test_kinematics_fmu_stops_the_run_outside_the_workspace(project_build):
    ssp = project_build.ssps["robot_pid_noload"]
    # a first target out of reach: initialisation fails, naming the component and the target
    with pytest.raises(UserError, match=r"(?s)'kin'.*\(0\.6, -0\.14\d+\) m is outside the workspace"):
        simulate(ssp, stop_time=1.0, overrides=["refx.low=0.6", "refx.high=0.6"])
    # x targets in [0.30, 0.60] (seed 11): the third target (0.480, -0.162) is out of reach at t = 6 s
    with pytest.raises(SimulationError, match="outside the workspace") as info:
        simulate(ssp, stop_time=10.0, overrides=["refx.low=0.30", "refx.high=0.60"])
    assert info.value.component == "kin" and info.value.time == pytest.approx(6.0, abs=0.011)
    assert len(info.value.result) >= 590          # the results up to the error are kept


# ------------------------------------------------------------------------ co-simulation checks
def test_same_seed_is_bit_identical_and_another_seed_differs(project_build):
    ssp = project_build.ssps["lffc_heatex_adaptive"]
    a = simulate(ssp, stop_time=5.0)
    b = simulate(ssp, stop_time=5.0)
    c = simulate(ssp, stop_time=5.0, overrides=["plant.seed=6"])
    for name in a.dtype.names:
        assert np.array_equal(a[name], b[name]), name
    assert not np.array_equal(a["plant.y[1]"], c["plant.y[1]"])


def test_heat_exchanger_read_as_printed_is_an_algebraic_loop(project_build, tmp_path):
    """x(t) entering y(t) (direct feedthrough) with a controller that reads y: the master refuses it."""
    src = project_build.ssps["lffc_heatex_pi"]
    folder = tmp_path / "direct"
    (folder / "resources").mkdir(parents=True)
    import zipfile

    with zipfile.ZipFile(src) as zf:
        text = zf.read("SystemStructure.ssd").decode()
    text = text.replace("resources/HeatExchangerHammerstein.fmu", "resources/HeatExchangerHammersteinDirect.fmu")
    (folder / "SystemStructure.ssd").write_text(text)
    for name in ("HeatExchangerSetpoints", "PIDController", "HeatExchangerHammersteinDirect"):
        shutil.copy(project_build.fmus[name], folder / "resources" / f"{name}.fmu")
    with pytest.raises(UserError, match="algebraic loop"):
        simulate(folder, stop_time=0.1)


@pytest.mark.parametrize("loop", HX_LOOPS + ROBOT_LOOPS)
def test_each_lffc_loop_runs_in_libcosim_like_our_jacobi(project_build, loop):
    from cosim_harness import compare_with_libcosim

    worst = compare_with_libcosim(project_build.ssps[loop], rtol=1e-9, stop_time=0.5)
    assert worst and max(worst.values()) <= 1e-9
