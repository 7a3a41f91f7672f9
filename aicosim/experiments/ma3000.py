"""Aftab & Shafiq 2015 (LNT), Sec. 6: the MA3000 experiments behind docs/reproduction.md, section LNT MA3000.

Loops ``ma3000_lnt`` (Fig. 18: three LNT controllers, MF624 D/A and A/D, AMC amplifiers, the arm,
potentiometers; 500 s, one period of the elbow and waist references of eq. 23) and ``ma3000_stab`` (the
stabilised robot without LNT); the arm core ``MA3000Arm`` for the slew rate and the coupling in the plant.
The numbers belong to the paper ``lnt`` (names ``lnt.ma.*``); the experiments run with ``aicosim reproduce lnt``.
"""
from __future__ import annotations

import math
import zipfile

import numpy as np

from aicosim.experiments.lnt import _plt, _save
from aicosim.reproducing import experiment
from aicosim.stepping import simulate

# joint: (beta_C, beta_E, DAQ channel, deg/V, pot zero (deg), amplitude (deg), period (s))  [LNT] Sec. 6.2-6.4
JOINTS = {"elbow": (0.75, 0.35, 3, 30.0, 0.0, 60.0, 500.0),
          "shoulder": (0.3, 0.1, 2, 20.0, 180.0, 30.0, 50.0),
          "waist": (0.225, 0.1, 1, 40.0, 0.0, 80.0, 500.0)}
SHORT = ("el", "sh", "wa")
PAPER_GAMMA = {"elbow": 0.683, "shoulder": 0.577, "waist": 0.444}
STOP = 500.0
STEADY = 250.0                  # the last half
TEST_STOP, TEST_STEADY = 50.0, 25.0     # the window of tests/test_ma3000_lnt.py
K = 10.0                        # Delta = u - K theta_V (Sec. 6.3)
RECORD = [f"{c}_{j}.{v}" for j in JOINTS for c, v in (("ref", "y"), ("lnt", "u"), ("lnt", "e_C"), ("lnt", "e_E"),
                                                       ("fb", "u_new"))] + \
         [f"arm.angle_{j}" for j in JOINTS] + ["daq_ao.ao_out[*]"]


def err(r, j):
    return r[f"ref_{j}.y"] - r[f"arm.angle_{j}"]


def _nums(*keys, spec):
    return {f"lnt.ma.{k}_{s}": spec for k in keys for s in SHORT}


@experiment("lnt", "ma3000", figures=("ma3000_fig19.png", "ma3000_ec_ee.png", "ma3000_coupling.png"), numbers={
    **_nums("first", spec=".2f"), **_nums("max", "rms", "tmax", "tau", spec=".2f"),
    "lnt.ma.fit_lo": ".0f", "lnt.ma.fit_hi": ".0f",
    **_nums("delta", spec=".2f"), **_nums("u", spec=".1f"), "lnt.ma.lsb": ".2f",
    **_nums("slope", spec=".3f"), "lnt.ma.res_lo": "~.0e", "lnt.ma.res_hi": "~.0e",
    **_nums("cmax", "dmax", spec=".4f"), **_nums("ddelta", spec=".2g"),
    **_nums("scmax", "sdmax", spec=".3f"), "lnt.ma.stress_el": ".0f"})
def ma3000(ctx):
    """Fig. 19 and eq. (13) (Sec. 6.4) over 500 s, and the coupling study (Sec. 6.4's "effectively neutralized").

    Tracking: max|r - theta| in the first 15 s and over the last half, rms over the last half, and over
    25-50 s (the test's window).  Velocity lag: least-squares tau in e = tau dr/dt over the last half, and the
    rms left by the fit (% of the error's rms, smallest and largest joint).  Eq. (12): the residual of
    e_E(k) = -sqrt(beta_C) e_C(k-1) relative to max|e_E| (smallest and largest joint); the slope of e_C on e_E
    over the last half (one row per controller sample).  Coupling: the same loop with a decoupled arm
    (variant ``decoupled``), and a stress case (gear ratios 750/375/190, 2 kg payload, 100 s, last half).
    """
    ssp = ctx.ssps["ma3000_lnt"]
    r = simulate(ssp, stop_time=STOP, record=RECORD)
    dec = simulate(ssp, stop_time=STOP, variant="decoupled", record=RECORD)
    t = r["time"]
    ss = t >= STEADY
    tw = (t >= TEST_STEADY) & (t <= TEST_STOP)
    rows = np.arange(0, len(t), 10)              # one row per controller sample (10 ms)
    m = t[rows] >= STEADY
    v = {}
    fit, res = [], []
    for s, (j, (bc, be, ch, cal, zero, amp, period)) in zip(SHORT, JOINTS.items()):
        e = err(r, j)
        v[f"lnt.ma.first_{s}"] = float(np.max(np.abs(e[t < 15.0])))
        v[f"lnt.ma.max_{s}"] = float(np.max(np.abs(e[ss])))
        v[f"lnt.ma.rms_{s}"] = float(np.sqrt(np.mean(e[ss] ** 2)))
        v[f"lnt.ma.tmax_{s}"] = float(np.max(np.abs(e[tw])))
        rdot = amp * 2 * math.pi / period * np.cos(2 * math.pi * t[ss] / period)
        tau = float(rdot @ e[ss] / (rdot @ rdot))
        v[f"lnt.ma.tau_{s}"] = tau
        fit.append(100.0 * np.sqrt(np.mean((e[ss] - tau * rdot) ** 2)) / v[f"lnt.ma.rms_{s}"])
        delta = r[f"fb_{j}.u_new"]
        v[f"lnt.ma.delta_{s}"] = float(np.max(np.abs(delta)))
        v[f"lnt.ma.u_{s}"] = float(np.max(np.abs(r[f"lnt_{j}.u"])))
        v["lnt.ma.lsb"] = max(v.get("lnt.ma.lsb", 0.0),
                              float(np.max(np.abs(r[f"daq_ao.ao_out[{ch}]"] - delta)) / (20.0 / 2 ** 14)))
        eC, eE = r[f"lnt_{j}.e_C"][rows], r[f"lnt_{j}.e_E"][rows]
        res.append(float(np.max(np.abs(eE + math.sqrt(bc) * eC)) / np.max(np.abs(eE))))
        v[f"lnt.ma.slope_{s}"] = float(np.polyfit(eE[m], eC[m], 1)[0])
        v[f"lnt.ma.cmax_{s}"] = v[f"lnt.ma.max_{s}"]
        v[f"lnt.ma.dmax_{s}"] = float(np.max(np.abs(err(dec, j)[ss])))
        v[f"lnt.ma.ddelta_{s}"] = float(np.max(np.abs(delta - dec[f"fb_{j}.u_new"])))
    v["lnt.ma.fit_lo"], v["lnt.ma.fit_hi"] = min(fit), max(fit)
    v["lnt.ma.res_lo"], v["lnt.ma.res_hi"] = min(res), max(res)
    stress = ["arm.N[2]=375", "arm.N[3]=190", "arm.m_p=2.0"]
    sc = simulate(ssp, stop_time=100.0, overrides=stress, record=RECORD)
    sd = simulate(ssp, stop_time=100.0, overrides=stress + ["arm.coupling=0"], record=RECORD)
    late = sc["time"] >= 50.0
    for s, j in zip(SHORT, JOINTS):
        v[f"lnt.ma.scmax_{s}"] = float(np.max(np.abs(err(sc, j)[late])))
        v[f"lnt.ma.sdmax_{s}"] = float(np.max(np.abs(err(sd, j)[late])))
    v["lnt.ma.stress_el"] = 100.0 * (v["lnt.ma.scmax_el"] / v["lnt.ma.sdmax_el"] - 1.0)
    if ctx.figures is not None:
        _fig19(ctx, r)
        _fig_ec_ee(ctx, r)
        _fig_coupling(ctx, r, dec, sc, sd)
    return v


def _fig19(ctx, r):
    plt = _plt()
    t = r["time"]
    fig, ax = plt.subplots(3, 3, figsize=(15, 9), sharex=True)
    letters = "abcdefghi"
    for c, (j, (bc, be, ch, cal, *_x)) in enumerate(JOINTS.items()):
        a = ax[0, c]
        a.plot(t, r[f"ref_{j}.y"], "k--", lw=1.0, label="reference (eq. 23)")
        a.plot(t, r[f"arm.angle_{j}"], lw=0.9, label="position")
        a.set_title(f"({letters[3 * c]}) {j}: position tracking", fontsize=10)
        a.set_ylabel("deg")
        a.legend(fontsize=7, loc="lower left")
        a = ax[1, c]
        a.plot(t, r[f"lnt_{j}.u"], lw=0.9, color="tab:green", label="u (LNT output)")
        a.plot(t, r[f"fb_{j}.u_new"], lw=0.9, color="tab:orange", label="Delta = u - 10 theta_V (to D/A)")
        a.set_title(f"({letters[3 * c + 1]}) {j}: control effort", fontsize=10)
        a.set_ylabel("V")
        a.legend(fontsize=7, loc="lower left")
        a = ax[2, c]
        a.plot(t, err(r, j), lw=0.9, color="tab:red", label="r - theta (closed-loop error)", zorder=3)
        eE_deg = r[f"lnt_{j}.e_E"] * cal
        a.plot(t, -eE_deg / math.sqrt(bc), lw=0.8, ls="--", color="k", label="-e_E/sqrt(beta_C) (holds)")
        a.plot(t, math.sqrt(be / bc) * eE_deg, lw=0.8, color="tab:purple", label="gamma e_E (eq. 13)")
        a.set_title(f"({letters[3 * c + 2]}) {j}: closed-loop error", fontsize=10)
        a.set_ylabel("deg")
        a.set_xlabel("time (s)")
        a.legend(fontsize=7, loc="lower left")
    fig.suptitle("MA3000, decentralised LNT (Aftab & Shafiq 2015, Fig. 19 layout): our co-simulation", fontsize=11)
    fig.tight_layout()
    _save(ctx, fig, "ma3000_fig19.png")


def _fig_ec_ee(ctx, r):
    plt = _plt()
    t = r["time"]
    rows = np.arange(0, len(t), 10)
    m = t[rows] >= STEADY
    fig, ax = plt.subplots(1, 3, figsize=(14, 4.2))
    for a, (j, (bc, be, *_x)) in zip(ax, JOINTS.items()):
        eC, eE = r[f"lnt_{j}.e_C"][rows][m], r[f"lnt_{j}.e_E"][rows][m]
        a.plot(eE, eC, ".", ms=1.5, label=f"ours (t >= {STEADY:g} s)")
        x = np.array([eE.min(), eE.max()])
        a.plot(x, -x / math.sqrt(bc), "k--", lw=0.8, label=f"e_C = -e_E/sqrt(beta_C), slope {-1 / math.sqrt(bc):.3f}")
        a.plot(x, math.sqrt(be / bc) * x, color="tab:purple", lw=0.8,
               label=f"e_C = gamma e_E, gamma = {math.sqrt(be / bc):.3f} (paper {PAPER_GAMMA[j]})")
        a.set_xlabel("e_E (V)")
        a.set_ylabel("e_C (V)")
        a.set_title(j, fontsize=10)
        a.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    _save(ctx, fig, "ma3000_ec_ee.png")


def _fig_coupling(ctx, r, dec, sc, sd):
    plt = _plt()
    fig, ax = plt.subplots(2, 3, figsize=(15, 6.5))
    for c, j in enumerate(JOINTS):
        for row, (a_, b_, what) in enumerate(((r, dec, "default arm"), (sc, sd, "N = 750/375/190, 2 kg payload"))):
            ax[row, c].plot(a_["time"], err(a_, j), lw=0.8, label="coupled")
            ax[row, c].plot(b_["time"], err(b_, j), lw=0.8, ls="--", label="decoupled")
            ax[row, c].set_title(f"{j}: r - theta (deg), {what}", fontsize=10)
            ax[row, c].legend(fontsize=7, loc="upper right")
        ax[1, c].set_xlabel("time (s)")
    fig.tight_layout()
    _save(ctx, fig, "ma3000_coupling.png")


def degrees_reading(ssp, folder):
    """A copy of the loop whose controllers see degrees (A/D reading x deg/V + zero) and eq. (23) as is."""
    with zipfile.ZipFile(ssp) as z:
        z.extractall(folder)
    ssd = folder / "SystemStructure.ssd"
    s = ssd.read_text()
    for j, (_bc, _be, ch, cal, zero, *_r) in JOINTS.items():
        i = s.index(f'<ssd:Connection startElement="ref_{j}"')
        e = s.index("</ssd:Connection>", i) + len("</ssd:Connection>")
        s = s[:i] + (f'<ssd:Connection startElement="ref_{j}" startConnector="y" endElement="lnt_{j}" '
                     'endConnector="r"/>') + s[e:]
        old = (f'<ssd:Connection startElement="daq_ai" startConnector="ai_out[{ch}]" endElement="lnt_{j}" '
               'endConnector="y"/>')
        if old not in s:
            raise RuntimeError(f"ma3000_lnt: no connection {old}")
        s = s.replace(old, old[:-2] + f'><ssc:LinearTransformation factor="{cal!r}" offset="{zero!r}"/>'
                                      '</ssd:Connection>')
    ssd.write_text(s)
    return folder


@experiment("lnt", "ma3000_readings", figures=("ma3000_readings.png",), numbers={
    **_nums("deg_early", spec=".1f"), **_nums("deg_late", spec=".0f"), **_nums("f1_late", spec=".2g")})
def ma3000_readings(ctx):
    """The two readings the loop does not use, 30 s each: controllers fed in degrees, and the feedback form
    Delta = K (u - theta_V): max|r - theta| over 0-5 s and 25-30 s."""
    ssp = ctx.ssps["ma3000_lnt"]
    deg = simulate(degrees_reading(ssp, ctx.tmp / "deg"), stop_time=30.0, record=RECORD)
    form1 = simulate(ssp, stop_time=30.0, overrides=[f"fb_{j}.form=1" for j in JOINTS], record=RECORD)
    v = {}
    for s, j in zip(SHORT, JOINTS):
        for key, r in (("deg", deg), ("f1", form1)):
            e, t = np.abs(err(r, j)), r["time"]
            if key == "deg":
                v[f"lnt.ma.deg_early_{s}"] = float(np.max(e[t < 5.0]))
            v[f"lnt.ma.{key}_late_{s}"] = float(np.max(e[t >= 25.0]))
    if ctx.figures is not None:
        plt = _plt()
        fig, ax = plt.subplots(1, 2, figsize=(13, 4))
        for name, r, a in (("controllers fed in degrees", deg, ax[0]),
                           ("form 1: Delta = K (u - theta_V)", form1, ax[1])):
            for j in JOINTS:
                a.plot(r["time"], err(r, j), lw=0.8, label=j)
            a.set_title(name, fontsize=10)
            a.set_xlabel("time (s)")
            a.set_ylabel("r - theta (deg)")
            a.legend(fontsize=7, loc="upper left")
        fig.tight_layout()
        _save(ctx, fig, "ma3000_readings.png")
    return v


CAL = {"waist": (40.0, 0.0), "shoulder": (20.0, 180.0), "elbow": (30.0, 0.0)}    # deg/V, pot zero (deg)
TABLE1_SLEW = 22.5              # deg/s, Table 1 (major axes)


def slew(**params):
    """Steady speed (deg/s; waist, shoulder, elbow) at +-24 V after 0.5 s, averaged over both directions
    (gravity cancels); and the last arm core."""
    from aicosim.plants.ma3000 import MA3000Arm

    speeds = []
    for sign in (1.0, -1.0):
        arm = MA3000Arm(**params)
        for _ in range(500):
            arm.step((24.0 * sign,) * 3, 1e-3)
        speeds.append(sign * np.degrees(arm.omega))
    return 0.5 * (speeds[0] + speeds[1]), speeds, arm


def plant_coupling() -> float:
    """Shoulder driven (+-24 V, 1.5 s each), elbow motor at 0 V, arm core alone: the largest difference of
    the elbow angle (deg) with coupling against without."""
    from aicosim.plants.ma3000 import MA3000Arm

    runs = {}
    for c in (True, False):
        arm = MA3000Arm(coupling=int(c))
        el = []
        for k in range(3000):
            arm.step((0.0, 24.0 if k < 1500 else -24.0, 0.0), 1e-3)
            el.append(arm.theta[2])
        runs[c] = np.degrees(np.array(el))
    return float(np.max(np.abs(runs[True] - runs[False])))


def step_figures(r):
    """t_SYS (10-90 % rise time, s) and y_SYS (deg per V of command) of the 5 V steps at t = 1 s, per joint."""
    t = r["time"]
    out = {}
    for j, (cal, zero) in CAL.items():
        th = np.degrees(r[f"arm.theta_{j}"]) - zero
        y0 = th[np.searchsorted(t, 1.0)]
        dy = th[-1] - y0
        out[j] = (float(t[np.argmax(th - y0 >= 0.9 * dy)] - t[np.argmax(th - y0 >= 0.1 * dy)]), float(dy / 5.0))
    return out


@experiment("lnt", "ma3000_stab", numbers={
    "lnt.ma.open_speed": ".1f", "lnt.ma.open_grav": ".1f", "lnt.ma.open_stop": ".0f",
    **{f"lnt.ma.k10_{s}": ".2f" for s in ("wa", "sh", "el")}, "lnt.ma.grav_sh": ".1f", "lnt.ma.grav_el": ".1f",
    "lnt.ma.slew": ".2f", **{f"lnt.ma.alt_{s}": ".2f" for s in ("wa", "sh", "el")},
    **{f"lnt.ma.tsys_{s}": ".2f" for s in ("el", "sh", "wa")}, **{f"lnt.ma.ysys_{s}": ".2f" for s in ("el", "sh", "wa")},
    **{f"lnt.ma.beta_{s}": ".2f" for s in ("el", "sh", "wa")}, **{f"lnt.ma.tc_{s}": ".2f" for s in ("el", "sh", "wa")},
    "lnt.ma.rotor": ".0f", "lnt.ma.links": ".1f", "lnt.ma.plant_coupling": ".2f",
    "lnt.ma.gamma_el": ".3f", "lnt.ma.gamma_sh": ".3f", "lnt.ma.gamma_wa": ".3f", "lnt.ma.ratio_wa": ".3f"})
def ma3000_stab(ctx):
    """The stabilised robot without LNT (``ma3000_stab``, 20 s, a 5 V command from t = 1 s) and the arm core.

    K = 0 (variant ``open``): the joints' speed over 3-9 s (waist mean; the shoulder's gravity modulation as
    half the range), the final angle from the potentiometer zero.  K = 10: the final angles, and gravity's
    share (final - 0.1 x 5 V x calibration).  Remark 4.1 / eq. (17): t_SYS (10-90 %), y_SYS (deg per V)
    and beta_C = t_SYS / y_SYS; the first-order time constant calibration / slew rate (Table 1's 22.5
    deg/s).  Table 1: the no-load slew at full command (core, 24 V), and with gear ratios 750/375/190.
    Coupling in the plant alone: the elbow's trajectory with and without coupling as the shoulder swings.
    """
    ssp = ctx.ssps["ma3000_stab"]
    k10 = simulate(ssp, stop_time=20.0)
    opn = simulate(ssp, stop_time=20.0, variant="open")
    v = {}
    t = opn["time"]
    ramp = (t > 3.0) & (t < 9.0)
    v["lnt.ma.open_speed"] = float(np.mean(np.degrees(opn["arm.omega_waist"][ramp])))
    v["lnt.ma.open_grav"] = 0.5 * float(np.ptp(np.degrees(opn["arm.omega_shoulder"][ramp])))
    v["lnt.ma.open_stop"] = float(min(abs(np.degrees(opn[f"arm.theta_{j}"][-1]) - CAL[j][1]) for j in CAL))
    fig = step_figures(k10)
    for s, j in (("wa", "waist"), ("sh", "shoulder"), ("el", "elbow")):
        cal, zero = CAL[j]
        v[f"lnt.ma.k10_{s}"] = float(np.degrees(k10[f"arm.theta_{j}"][-1]) - zero)
        v[f"lnt.ma.tsys_{s}"], v[f"lnt.ma.ysys_{s}"] = fig[j]
        v[f"lnt.ma.beta_{s}"] = fig[j][0] / fig[j][1]
        v[f"lnt.ma.tc_{s}"] = cal / TABLE1_SLEW
    v["lnt.ma.grav_sh"] = v["lnt.ma.k10_sh"] - 0.1 * 5.0 * CAL["shoulder"][0]
    v["lnt.ma.grav_el"] = v["lnt.ma.k10_el"] - 0.1 * 5.0 * CAL["elbow"][0]
    full, _, arm = slew()
    v["lnt.ma.slew"] = float(np.mean(full))
    alt, _, _ = slew(N=(750.0, 375.0, 190.0))
    v["lnt.ma.alt_wa"], v["lnt.ma.alt_sh"], v["lnt.ma.alt_el"] = (float(x) for x in alt)
    v["lnt.ma.rotor"] = max(arm.Jr)
    v["lnt.ma.links"] = max(d - j for d, j in zip(arm.Mdiag0, arm.Jr))
    v["lnt.ma.plant_coupling"] = plant_coupling()
    for s, j in zip(SHORT, JOINTS):
        bc, be = JOINTS[j][:2]
        v[f"lnt.ma.gamma_{s}"] = math.sqrt(be / bc)
    v["lnt.ma.ratio_wa"] = JOINTS["waist"][1] / JOINTS["waist"][0]
    return v
