"""MA3000 plant and lab hardware (Aftab & Shafiq 2015 Sec. 6; docs/models.md#ma3000-arm).

* the arm core: fixed-substep RK4 against solve_ivp, RK4 order, Lagrangian consistency (energy
  conservation, Coriolis terms against finite-difference Christoffel symbols), Table 1 slew rate,
  the +-135 deg end stops;
* the MF624 DAQ FMU driven alone through fmpy: the 14-bit step and the clipping at +-10 V;
* the stabilised plant (loop ``ma3000_stab``): without feedback a bounded command drives each
  joint like an integrator into its end stop; with K = 10 it settles (and the step response
  gives t_SYS, y_SYS of Remark 4.1, eq. 17).
"""
from __future__ import annotations

import math
import shutil

import numpy as np
from bits import same
import pytest
from scipy.integrate import solve_ivp

from aicosim.experiments.ma3000 import plant_coupling, step_figures
from aicosim.experiments.ma3000 import slew as ma3000_slew
from aicosim.core import rk4_substeps
from aicosim.plants.ma3000 import JOINTS, MA3000Arm

START = (10.0, 170.0, -20.0)


def _held_voltages():
    rng = np.random.default_rng(3)
    return rng.uniform(-15.0, 15.0, size=(20, 3))      # a new level every 50 ms


def _rk4_and_reference(coupling: bool, substeps: int, n: int = 1000, h: float = 1e-3):
    V = _held_voltages()
    a = MA3000Arm(coupling=int(coupling), substeps=substeps, theta_start_deg=START)
    x = a.x.copy()
    ours, ref = [], []
    for k in range(n):
        v = V[k // 50]
        a.step(v, h)
        sol = solve_ivp(lambda t, y: a.rhs(y, v), (0.0, h), x, method="DOP853", rtol=1e-12, atol=1e-12)
        x = sol.y[:, -1]
        ours.append(a.x.copy())
        ref.append(x.copy())
    ours, ref = np.array(ours), np.array(ref)
    return np.abs(ours - ref).max(axis=0) / np.abs(ref).max(axis=0)


@pytest.mark.parametrize("coupling", [True, False])
def test_rk4_substeps_match_solve_ivp_with_held_voltages(coupling):
    rel2 = _rk4_and_reference(coupling, substeps=2)
    # measured (coupled / decoupled): angles 4.4e-7 / 3.7e-7, velocities 9.5e-6 / 8.4e-6,
    # currents 5.1e-5 / 5.1e-5 (the armature transient after each voltage jump, tau_e = 1.5 ms)
    assert rel2[:3].max() < 2e-6
    assert rel2[3:6].max() < 5e-5
    assert rel2[6:].max() < 2e-4
    rel4 = _rk4_and_reference(coupling, substeps=4, n=300)
    rel2s = _rk4_and_reference(coupling, substeps=2, n=300)
    # fourth order: halving the substep divides the current error by ~16 (measured 17.6)
    assert 10.0 < rel2s[6:].max() / rel4[6:].max() < 25.0


def _christoffel_h(arm, q, w, eps=1e-6):
    """h_i = sum_jk (dM_ij/dq_k - 1/2 dM_jk/dq_i) w_j w_k with dM by central differences."""
    dM = []
    for k in range(3):
        qp, qm = list(q), list(q)
        qp[k] += eps
        qm[k] -= eps
        dM.append((np.array(arm.mass_matrix(qp)) - np.array(arm.mass_matrix(qm))) / (2 * eps))
    w = np.asarray(w)
    return np.array([sum((dM[k][i, j] - 0.5 * dM[i][j, k]) * w[j] * w[k] for j in range(3) for k in range(3))
                     for i in range(3)])


def test_coriolis_terms_are_the_christoffel_symbols_of_the_mass_matrix():
    arm = MA3000Arm()
    rng = np.random.default_rng(7)
    for _ in range(5):
        q = rng.uniform(-2.0, 2.0, 3).tolist()
        w = rng.uniform(-1.0, 1.0, 3).tolist()
        np.testing.assert_allclose(arm.coriolis(q, w), _christoffel_h(arm, q, w), rtol=1e-6, atol=1e-9)
        M = np.array(arm.mass_matrix(q))
        assert np.all(np.linalg.eigvalsh(M) > 0)
    dec = MA3000Arm(coupling=0)
    assert dec.coriolis([0.1, 3.0, 0.5], [1.0, 1.0, 1.0]) == (0.0, 0.0, 0.0)
    np.testing.assert_allclose(np.diag(dec.mass_matrix([1.0, 2.0, 0.3])), dec.Mdiag0)


def test_free_arm_conserves_energy():
    """No motor torque, no friction, no damping: T + V is constant (checks M, h and gravity together)."""
    arm = MA3000Arm(K_t=0.0, K_e=0.0, B_m=0.0, tau_f=(0.0, 0.0, 0.0), J_m=0.0, k_stop=0.0, c_stop=0.0)
    x0 = np.zeros(9)
    x0[:3] = np.radians([0.0, 150.0, 40.0])
    x0[3:6] = [1.5, -0.8, 2.0]

    def energy(x):
        M = np.array(arm.mass_matrix(x[:3].tolist()))
        return 0.5 * x[3:6] @ M @ x[3:6] + arm.potential_energy(x[:3].tolist())

    sol = solve_ivp(lambda t, y: arm.rhs(y, (0.0, 0.0, 0.0)), (0.0, 1.0), x0, method="DOP853",
                    rtol=1e-11, atol=1e-12, dense_output=True)
    E = np.array([energy(sol.sol(t)) for t in np.linspace(0.0, 1.0, 51)])
    assert np.ptp(np.degrees(sol.y[1])) > 20.0           # the arm really swung
    assert np.ptp(E) / abs(E[0]) < 1e-8                   # measured 3e-11
    # the check has teeth: a wrong Coriolis sign (in the reference assembly) breaks it
    arm.coriolis = lambda q, w, f=arm.coriolis: tuple(-c for c in f(q, w))
    sol = solve_ivp(lambda t, y: arm.rhs_reference(y, (0.0, 0.0, 0.0)), (0.0, 1.0), x0, method="DOP853",
                    rtol=1e-11, atol=1e-12, dense_output=True)
    E = np.array([energy(sol.sol(t)) for t in np.linspace(0.0, 1.0, 51)])
    assert np.ptp(E) / abs(E[0]) > 1e-3


@pytest.mark.parametrize("coupling", [True, False])
def test_fused_rhs_equals_the_assembled_equations(coupling):
    """rhs() (fused for speed) against rhs_reference() (mass_matrix, coriolis, gravity, numpy solve)."""
    arm = MA3000Arm(coupling=int(coupling))
    rng = np.random.default_rng(1)
    for _ in range(200):            # angles beyond the limits too: the end stops are included
        x = np.concatenate([rng.uniform(-3.0, 6.0, 3), rng.uniform(-1.0, 1.0, 3), rng.uniform(-10.0, 10.0, 3)])
        v = rng.uniform(-24.0, 24.0, 3)
        np.testing.assert_allclose(arm.rhs(x, v), arm.rhs_reference(x, v), rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("coupling", [0, 1])
def test_step_on_plain_floats_is_rk4_substeps_bit_for_bit(coupling):
    """step() (RK4 written out on lists) gives exactly core.rk4_substeps on numpy arrays of the same rhs."""
    arm = MA3000Arm(coupling=coupling, substeps=3)
    rng = np.random.default_rng(4)
    for _ in range(20):
        x0 = np.concatenate([np.radians([0.0, 180.0, 0.0]) + rng.uniform(-2.0, 2.0, 3),
                             rng.uniform(-0.5, 0.5, 3), rng.uniform(-5.0, 5.0, 3)])
        v = rng.uniform(-24.0, 24.0, 3)
        arm.x = x0.copy()
        arm.step(v, 1e-3)
        assert same(arm.x, rk4_substeps(arm.rhs, x0, v, 1e-3, 3))


def test_coupling_is_real_in_the_plant():
    """Shoulder driven, elbow motor at 0 V: with coupling the elbow feels the shoulder's motion
    (gravity of the forearm at q2 + q3, reaction torque M23 * shoulder acceleration); decoupled it does not."""
    diff = plant_coupling()
    # measured 0.079 deg: the elbow droops differently as the shoulder swings through 34 deg; small,
    # because N = 750 reflects 34 kg.m2 of rotor inertia onto each joint against ~1.5 kg.m2 of links
    assert 0.04 < diff < 0.2


def test_full_command_gives_the_table1_slew_rate():
    """24 V on every motor (10 V command x 2.4): steady speed 22.5 deg/s +- 2 % (Table 1, major axes)."""
    slew, (up, down), arm = ma3000_slew()
    # measured 22.70, 22.69, 22.69 deg/s (no-load speed 22.69 = V/(K_e N) less friction)
    np.testing.assert_allclose(slew, 22.5, rtol=0.02)
    assert slew[0] == pytest.approx(math.degrees(arm.no_load_speed(24.0, 0)), rel=1e-3)
    # gravity is a small velocity droop on shoulder and elbow (measured up 23.98 / down 21.39 deg/s
    # at the shoulder, docs/models.md#ma3000-arm "about 6 % of stall"), none on the waist
    assert abs(up[0] - down[0]) < 0.01 and 1.0 < up[1] - down[1] < 4.0
    # alternative Table 1 reading (waist 22.5, shoulder 45, elbow 90 deg/s): gear ratios 750, 375, 190
    alt, _, _ = ma3000_slew(N=(750.0, 375.0, 190.0))
    # measured 22.73, 45.18, 87.76 deg/s (the elbow loses 2.5 % to friction and viscous drag at N = 190)
    np.testing.assert_allclose(alt, [22.5, 45.0, 90.0], rtol=0.03)


def test_end_stops_hold_the_joints_at_135_degrees():
    arm = MA3000Arm()
    for _ in range(8000):                     # 8 s at full speed: 180 deg of travel wanted
        arm.step((24.0, -24.0, -24.0), 1e-3)
    dev = np.degrees(arm.theta) - np.array([0.0, 180.0, 0.0])
    # measured 135.25 deg on all three: 0.25 deg into the stop at stall torque (432 N.m / 1e5 N.m/rad), at rest
    np.testing.assert_allclose(np.abs(dev), 135.25, atol=0.05)
    assert np.all(np.abs(np.degrees(arm.omega)) < 0.01)


# ------------------------------------------------------------------ DAQ card alone
def _daq_outputs(fmu_path, params: dict, ao: np.ndarray, ai: np.ndarray):
    """Drive one DAQCard instance through fmpy: channel 1 of each direction, one value per 10 ms step."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(fmu_path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    folder = extract(str(fmu_path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="daq")
    fmu.instantiate()
    try:
        fmu.setupExperiment(startTime=0.0)
        for k, v in params.items():
            (fmu.setReal if isinstance(v, float) else fmu.setInteger)([vr[k]], [v])
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        out_ao, out_ai = [], []
        for k in range(len(ao)):
            fmu.setReal([vr["ao_in[1]"], vr["ai_in[1]"]], [float(ao[k]), float(ai[k])])
            fmu.doStep(currentCommunicationPoint=0.01 * k, communicationStepSize=0.01)
            a, b = fmu.getReal([vr["ao_out[1]"], vr["ai_out[1]"]])
            out_ao.append(a)
            out_ai.append(b)
        fmu.terminate()
    finally:
        fmu.freeInstance()
        shutil.rmtree(folder, ignore_errors=True)         # fmpy's extract leaves a tmp* folder otherwise
    return np.array(out_ao), np.array(out_ai)


@pytest.mark.parametrize("bits", [14, 12])
def test_daq_fmu_alone_shows_the_resolution_step_and_the_clipping(project_build, bits):
    lsb = 20.0 / 2 ** bits          # MF624 14 bit: 1.2207 mV; PCI-1711 12 bit: 4.883 mV
    fine = np.linspace(0.3, 0.3 + 40 * lsb, 4001)          # 100 samples per LSB
    wide = np.linspace(-12.0, 12.0, 241)
    ao_in = np.concatenate([fine, wide])
    ai_in = -ao_in
    ao, ai = _daq_outputs(project_build.fmus["DAQCard"], {"ao_bits": bits, "ai_bits": bits}, ao_in, ai_in)
    for x, y in ((ao_in, ao), (ai_in, ai)):
        n = len(fine)
        levels = np.unique(y[:n])
        steps = np.diff(levels)
        np.testing.assert_allclose(steps, lsb, rtol=1e-9)       # a staircase of exactly one LSB
        assert len(levels) in (40, 41)
        assert np.max(np.abs(y[:n] - x[:n])) <= lsb / 2 + 1e-12  # mid-tread rounding
        # clipping: everything beyond the range reads the end codes -10 V and 10 V - 1 LSB
        yw, xw = y[n:], x[n:]
        assert np.all(yw[xw >= 10.0] == pytest.approx(10.0 - lsb, abs=1e-12))
        assert np.all(yw[xw <= -10.0] == pytest.approx(-10.0, abs=1e-12))
        assert yw.max() == pytest.approx(10.0 - lsb) and yw.min() == pytest.approx(-10.0)
        inside = np.abs(xw) < 9.9
        assert np.max(np.abs(yw[inside] - xw[inside])) <= lsb / 2 + 1e-12


# ------------------------------------------------------------ stabilised plant loop
@pytest.fixture(scope="module")
def stab_runs(project_build):
    from aicosim.stepping import simulate

    ssp = project_build.ssps["ma3000_stab"]
    return {"K10": simulate(ssp, stop_time=20.0), "open": simulate(ssp, stop_time=20.0, variant="open")}


CAL = {"waist": (40.0, 0.0, 1), "shoulder": (20.0, 180.0, 2), "elbow": (30.0, 0.0, 3)}


def test_without_feedback_a_bounded_command_drives_every_joint_into_its_end_stop(stab_runs):
    """K = 0: Delta = u = 5 V from t = 1 s.  Each joint moves like an integrator (constant speed, no
    equilibrium) until the +-135 deg stop: bounded input, unbounded output but for the mechanics,
    so the arm alone does not satisfy the paper's Assumption 1 (BIBO)."""
    r = stab_runs["open"]
    t = r["time"]
    for j in JOINTS:
        cal, off, ch = CAL[j]
        th = np.degrees(r[f"arm.theta_{j}"]) - off
        w = np.degrees(r[f"arm.omega_{j}"])
        ramp = (t > 3.0) & (t < 9.0)
        # half command -> half the slew rate, 11.3 deg/s, modulated by gravity on shoulder and elbow:
        # measured 11.30 (waist, constant to 0.01), 10.8..12.4 (shoulder), 10.9..11.6 deg/s (elbow)
        assert w[ramp].min() > 10.0 and w[ramp].max() < 13.0
        if j == "waist":
            assert np.ptp(w[ramp]) < 0.05
        np.testing.assert_allclose(np.diff(th[ramp]), w[ramp][1:] * 1e-3, rtol=0.01)
        assert th[-1] == pytest.approx(135.1, abs=0.1)          # ended in the stop (measured 135.12)
        # the reading the controller sees: the pot voltage kept growing far past any reference
        assert r[f"daq_ai.ai_out[{ch}]"][-1] == pytest.approx(135.0 / cal, abs=0.05)


def test_with_K10_every_joint_settles_at_the_feedback_dc_gain(stab_runs):
    """Delta = u - 10 theta_V: first-order closed loop, DC gain theta_V/u = 0.1 (4, 2, 3 deg/V)."""
    r = stab_runs["K10"]
    t = r["time"]
    last = t > 15.0
    finals = {}
    for j in JOINTS:
        cal, off, ch = CAL[j]
        th = np.degrees(r[f"arm.theta_{j}"]) - off
        # at rest but for the creep the tanh-smoothed Coulomb friction allows (measured 0.056 deg in 5 s, waist)
        assert np.ptp(th[last]) < 0.1
        finals[j] = th[-1]
        delta = r[f"daq_ao.ao_out[{ch}]"]
        assert np.max(np.abs(delta)) <= 5.0 + 1e-9              # no D/A clipping
    # 5 V x 0.1 x calibration = 20, 10, 15 deg; gravity adds +1.1 (shoulder) and +0.5 (elbow) deg,
    # Coulomb friction leaves -0.04 deg on the waist: measured 19.96, 11.12, 15.49 deg
    assert finals["waist"] == pytest.approx(20.0, abs=0.1)
    assert finals["shoulder"] == pytest.approx(11.1, abs=0.2)
    assert finals["elbow"] == pytest.approx(15.5, abs=0.2)


def test_step_response_figures_of_remark_4_1(stab_runs):
    """eq. (17) beta_C = t_SYS / y_SYS from our model's step responses, beside the paper's choices."""
    fig = step_figures(stab_runs["K10"])
    # measured t_SYS: waist 3.89 s, shoulder 1.90 s, elbow 2.89 s (2.2 tau with tau = 1/(10 g) = 1.78,
    # 0.89, 1.33 s as docs/models.md#ma3000-arm derives); y_SYS 3.99, 2.08, 3.05 deg/V
    assert fig["waist"][0] == pytest.approx(2.2 * 1.78, rel=0.05)
    assert fig["shoulder"][0] == pytest.approx(2.2 * 0.89, rel=0.05)
    assert fig["elbow"][0] == pytest.approx(2.2 * 1.33, rel=0.05)
    beta = {j: t / y for j, (t, y) in fig.items()}
    # eq. (17) with our model: 0.97, 0.91, 0.95; the paper chose 0.225, 0.3, 0.75 (docs/reproduction.md)
    for j in JOINTS:
        assert 0.8 < beta[j] < 1.1


def test_arm_fmu_reports_bad_parameters_and_a_too_long_substep(project_build):
    from aicosim.errors import SimulationError, UserError

    ssp = project_build.ssps["ma3000_stab"]
    with pytest.raises(UserError, match=r"theta_start\[3\] = 170.*elbow must start within"):
        simulate_short(ssp, overrides=["arm.theta_start[3]=170"])
    with pytest.raises(UserError, match=r"invalid parameter eta = 1.5"):
        simulate_short(ssp, overrides=["arm.eta=1.5"])
    # 10 ms communication steps with 2 RK4 substeps: 5 ms > the stability limit for L/R = 1.5 ms
    with pytest.raises(SimulationError, match=r"substep 0.005 s is too long.*substeps >= 3"):
        simulate_short(ssp, step_size=0.01)


def simulate_short(ssp, **kw):
    from aicosim.stepping import simulate

    return simulate(ssp, stop_time=0.1, **kw)


def test_daq_converter_on_plain_floats_equals_vectorised_quantise():
    """The DAQ's per-channel conversion (issue 18) against numpy's quantise, bit for bit, on
    random voltages, exact half-LSB points (round half to even), both ends, NaN and +-inf."""
    from aicosim.plants.hardware import Converter, quantise

    c = Converter(12, -10.0, 10.0, 6)
    lsb = 20.0 / 4096
    rng = np.random.default_rng(3)
    special = [math.nan, math.inf, -math.inf, 0.0, -0.0, 10.0, -10.0, 12.0, -12.0]
    for k in range(3000):
        v = rng.uniform(-12, 12, 8)
        v[k % 8] = -10.0 + (rng.integers(0, 4096) + 0.5) * lsb           # a half-LSB point
        v[(k + 3) % 8] = special[k % len(special)]
        ref = np.zeros(8)
        ref[:6] = quantise(v[:6], 12, -10.0, 10.0)
        out = c.convert(v)
        assert np.array_equal(out, ref, equal_nan=True) and np.array_equal(np.signbit(out), np.signbit(ref))


def test_daq_counts_every_saturated_conversion_per_direction():
    """Each conversion with a clipped channel counts once under its bank; the first is reported, prefixed with it."""
    from aicosim.plants.hardware import DAQ

    daq = DAQ(ao_channels=2, ai_channels=1)
    commands = [([11.0, 0.0], [0.0]), ([0.0, -12.0], [10.5]), ([1.0, 2.0], [3.0]), ([20.0, 20.0], [-11.0]),
                ([0.0, 0.0], [0.0, 99.0])]             # the A/D's second channel is not in use: not clipped
    for ao, ai in commands:
        daq.convert(ao, ai)
    assert daq.counts == {"D/A saturation": 3, "A/D saturation": 2}
    assert daq.warnings == [f"{kind}: a channel left the range [-10, 10] V and was clipped (reported once; further "
                            "occurrences are counted)" for kind in ("D/A", "A/D")]
