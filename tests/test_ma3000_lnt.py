"""The MA3000 experiment of Aftab & Shafiq 2015, Sec. 6 (loop ``ma3000_lnt``, Fig. 18).

Three LNT controllers (Sec. 6.4 parameters) track eq. (23) through the MF624 D/A, AMC 30A8C
amplifiers, the MA3000Arm, potentiometers and the MF624 A/D, with Delta = u - 10 theta_V per
joint before the D/A.  Runs are shortened to 50 s (the paper's figure spans 500 s:
``aicosim reproduce lnt.ma3000``).  Numbers the paper does not state (steady-state errors) are
ours, measured, with the measured value next to each bound.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from aicosim.experiments.ma3000 import degrees_reading
from aicosim.loading import load_system
from aicosim.stepping import Execution, simulate

# joint: (beta_C, beta_E, DAQ channel, deg/V, pot zero in deg)   [LNT] Sec. 6.2, 6.4
JOINTS = {"elbow": (0.75, 0.35, 3, 30.0, 0.0), "shoulder": (0.3, 0.1, 2, 20.0, 180.0),
          "waist": (0.225, 0.1, 1, 40.0, 0.0)}
# eq. (23), amplitude (deg) and period (s) with k read as seconds (docs/models.md#sine-references)
REF = {"elbow": (60.0, 500.0), "shoulder": (30.0, 50.0), "waist": (80.0, 500.0)}
# gamma of eq. (13) as printed in Sec. 6.4 (sqrt(beta_E/beta_C) for elbow and shoulder; beta_E/beta_C
# for the waist)
PAPER_GAMMA = {"elbow": 0.683, "shoulder": 0.577, "waist": 0.444}
STOP = 50.0
STEADY = 25.0        # the initial oscillations are over by about 15 s


@pytest.fixture(scope="module")
def runs(project_build):
    ssp = project_build.ssps["ma3000_lnt"]
    return {"coupled": simulate(ssp, stop_time=STOP), "decoupled": simulate(ssp, stop_time=STOP, variant="decoupled")}


def _err(r, j):
    return r[f"ref_{j}.y"] - r[f"arm.angle_{j}"]


def test_each_joint_tracks_its_reference_with_commands_inside_the_card_range(runs):
    """Fig. 19 a, d, g: smooth, stable tracking after a few initial oscillations."""
    r = runs["coupled"]
    t = r["time"]
    ss = t >= STEADY
    err = {j: _err(r, j) for j in JOINTS}
    ss_max = {j: float(np.max(np.abs(e[ss]))) for j, e in err.items()}
    # measured max |r - theta| over 25-50 s: elbow 0.206, shoulder 1.052, waist 0.304 deg.  Each is
    # the reference speed times a lag of about 0.28 s (0.75, 3.8, 1.0 deg/s peak)
    assert ss_max["elbow"] < 0.25
    assert ss_max["shoulder"] < 1.2
    assert ss_max["waist"] < 0.35
    # the initial oscillations (measured peaks 0.51, 2.01, 1.22 deg in the first 10 s) decay: the last
    # 10 s hold at most 0.6 of it (measured ratios 0.38, 0.52, 0.23)
    for j, e in err.items():
        first, last = np.max(np.abs(e[t < 10.0])), np.max(np.abs(e[t > STOP - 10.0]))
        assert first < 2.5 and last < 0.6 * first, j
    # in steady state the error is a velocity lag: e = tau dr/dt with tau = 0.286, 0.273, 0.310 s
    # (least squares over 25-50 s), leaving 1.5 %, 8.2 %, 1.0 % of the error's rms
    for j, (amp, period) in REF.items():
        rdot = amp * 2.0 * math.pi / period * np.cos(2.0 * math.pi * t[ss] / period)
        e = err[j][ss]
        tau = float(rdot @ e / (rdot @ rdot))
        assert 0.25 < tau < 0.34, j
        assert np.sqrt(np.mean((e - tau * rdot) ** 2)) < 0.12 * np.sqrt(np.mean(e ** 2)), j
    # what the LNT computes and what reaches the card: u is K theta_V + Delta (|u| up to 11.9, 15.7,
    # 12.1 V here, ~10 x the reference in volts, inside the controller computer); the D/A commands Delta
    # stay far inside +-10 V (measured max 0.35, 2.29, 0.91 V), so the card never clips
    for j, (_bc, _be, ch, _c, _o) in JOINTS.items():
        delta = r[f"fb_{j}.u_new"]
        assert np.max(np.abs(delta)) < 3.0
        np.testing.assert_allclose(r[f"daq_ao.ao_out[{ch}]"], delta, atol=20.0 / 2 ** 14)
        # Delta(k) = u(k) - 10 theta_V(k): the LNT's u(k) was computed at the previous sample from
        # e(k-1) (its outputs are state outputs), theta_V(k) is this sample's A/D reading
        np.testing.assert_allclose(delta, r[f"fb_{j}.u"] - 10.0 * r[f"fb_{j}.y"], rtol=1e-12, atol=1e-12)
        assert np.array_equal(r[f"fb_{j}.y"], r[f"daq_ai.ai_out[{ch}]"])
        assert np.array_equal(r[f"fb_{j}.u"][11:], r[f"lnt_{j}.u"][1:-10])


def test_measured_position_is_the_potentiometer_reading_through_the_14_bit_a_d(runs):
    r = runs["coupled"]
    for j, (_bc, _be, ch, cal, zero) in JOINTS.items():
        theta_v = (r[f"arm.angle_{j}"] - zero) / cal
        # the A/D samples every 10 ms: row 10 k + 1 holds the reading of the angle at t = 10 k ms (row 10 k)
        v = r[f"daq_ai.ai_out[{ch}]"]
        k = np.arange(1, len(v) - 10, 10)
        assert np.max(np.abs(v[k] - theta_v[k - 1])) <= 20.0 / 2 ** 14 / 2 + 1e-12
        assert np.max(np.abs(r[f"lnt_{j}.y"] - v)) == 0.0          # the controller reads volts


def test_e_C_against_e_E_per_joint_and_gamma(runs):
    """The paper (eq. 13, Fig. 19 c/f/i) states e_C = gamma e_E with gamma = sqrt(beta_E/beta_C) =
    0.683, 0.577, 0.667 (0.444 printed for the waist).  With the shared LNTController (ordering 0,
    estimator first) what holds is eq. (12) with its minus sign, e_E(k) = -sqrt(beta_C) e_C(k-1), to
    rounding, so the e_C-e_E scatter is a line of slope -1/sqrt(beta_C) = -1.155, -1.826, -2.108:
    |slope| is gamma / sqrt(beta_E), not gamma."""
    r = runs["coupled"]
    t = r["time"]
    rows = np.arange(0, len(t), 10)            # one row per controller sample
    ss = t[rows] >= STEADY
    for j, (bc, be, _ch, _c, _o) in JOINTS.items():
        eC, eE = r[f"lnt_{j}.e_C"][rows], r[f"lnt_{j}.e_E"][rows]
        # recorded row holds e_E(k) and e_C(k-1): eq. (12) row by row; measured residual 5e-14..2e-13
        assert np.max(np.abs(eE + math.sqrt(bc) * eC)) < 1e-11 * np.max(np.abs(eE))
        slope = np.polyfit(eE[ss], eC[ss], 1)[0]
        assert slope == pytest.approx(-1.0 / math.sqrt(bc), rel=1e-9)
        assert abs(abs(slope) - PAPER_GAMMA[j]) > 0.4              # the printed gamma does not hold


def test_coupling_on_against_off_the_decentralised_scheme_copes(runs):
    """Same loop, arm.coupling = 1 (full RRR dynamics) against 0 (three independent joints)."""
    c, d = runs["coupled"], runs["decoupled"]
    t = c["time"]
    ss = t >= STEADY
    for j, (_bc, _be, ch, _cal, _o) in JOINTS.items():
        ec, ed = np.max(np.abs(_err(c, j)[ss])), np.max(np.abs(_err(d, j)[ss]))
        # tracking errors agree within 1.5 % (measured 0.2055/0.2082, 1.0523/1.0474, 0.3041/0.3039 deg)
        assert ec == pytest.approx(ed, rel=0.015), j
        # ... because the controllers absorb the coupling torques: their D/A commands differ
        # (measured max difference 0.054, 0.041, 0.013 V)
        diff = np.max(np.abs(c[f"fb_{j}.u_new"] - d[f"fb_{j}.u_new"]))
        assert diff > (0.005 if j == "waist" else 0.02), j
    # the trajectories themselves differ by less than 0.01 deg (measured 0.0092, 0.0061, 0.0015)
    for j in JOINTS:
        assert np.max(np.abs(c[f"arm.angle_{j}"] - d[f"arm.angle_{j}"])) < 0.015


def test_controllers_fed_in_degrees_diverge_with_this_arm_model(project_build, tmp_path):
    """Why the loop's controllers work in volts: in degrees the LNT's effective loop gain is 20-40 x
    larger (the calibration), its type-2 loop loses its phase margin to the arm's mechanical lag and
    the sample delay, and the oscillation grows until the amplifiers' current limits."""
    folder = degrees_reading(project_build.ssps["ma3000_lnt"], tmp_path / "deg")
    r = simulate(folder, stop_time=20.0)
    t = r["time"]
    for j in JOINTS:
        e = np.abs(_err(r, j))
        early, late = np.max(e[t < 5.0]), np.max(e[(t > 15.0)])
        # measured (5 s / 15-20 s): elbow 2.0 / 14, shoulder 7.5 / 19, waist 6.5 / 21 deg
        assert late > 2.0 * early and late > 10.0, j


def test_same_seeds_bit_identical_other_seed_other_transient(project_build):
    ssp = project_build.ssps["ma3000_lnt"]
    a = simulate(ssp, stop_time=2.0)
    b = simulate(ssp, stop_time=2.0)
    assert a.tobytes() == b.tobytes()
    c = simulate(ssp, stop_time=2.0, overrides=["lnt_elbow.seed=11"])
    assert np.max(np.abs(a["arm.angle_elbow"] - c["arm.angle_elbow"])) > 1e-3


def test_real_time_pacing_of_a_short_run(project_build):
    """The master paces to the wall clock (aicosim run --real-time): 1 s at factor 1 takes about 1 s."""
    with load_system(project_build.ssps["ma3000_lnt"]) as system, Execution(system, stop_time=1.0) as ex:
        ex.initialize()
        ex.advance(real_time=1.0)
        rt = ex.real_time
        res = ex.result()
    assert rt.steps == 1000 and len(res) == 1001
    assert 0.9 <= rt.wall <= 3.0                # generous: a loaded CI machine may overrun
    assert isinstance(rt.overruns, int) and 0 <= rt.overruns <= rt.steps
    assert rt.max_late >= 0.0
    assert "overruns" in str(rt)


@pytest.mark.parametrize("loop", ["ma3000_lnt", "ma3000_stab"])
def test_libcosim_runs_the_ma3000_loops_like_our_jacobi(project_build, loop):
    from cosim_harness import compare_with_libcosim

    worst = compare_with_libcosim(project_build.ssps[loop], rtol=1e-9, stop_time=1.0)
    assert max(worst.values()) <= 1e-9
