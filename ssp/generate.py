"""The generated loops of ``ssp/``: short descriptions of loops that repeat one pattern.

The SSDs they write are committed (they are what other importers read) and are the source of
truth for running; this module is the source of truth for *editing* them.  After changing a
description here, regenerate and commit both::

    python ssp/generate.py            # rewrite every generated SSD
    python ssp/generate.py --check    # exit 1 and name the SSDs that differ from what it writes

``tests/test_generated_loops.py`` fails when a committed SSD is not what this module writes.
The writer is :mod:`aicosim.ssdwrite`.  Generated here:

* the Ali et al. 2010 (U-model LFFC) loops (see docs/reproduction.md, section "U-model LFFC"):

  * ``lffc_heatex_pi``       heat exchanger, PI (decoupled) alone
  * ``lffc_heatex_const``    PI + U-model LFFC, constant rate 0.05 (Fig. 4)
  * ``lffc_heatex_adaptive`` PI + U-model LFFC, rate at 95 % of the eq. (38) bound (Fig. 5)
  * ``lffc_heatex_oracle``   PI + the same control law with a well-identified model (true plant, frozen)
  * ``robot_pid_noload``, ``robot_pid_load``       2-link robot, PID alone (Figs. 9, 11)
  * ``robot_lffc_noload``, ``robot_lffc_load``     PID + U-model LFFC (Figs. 10, 12)
  * ``robot_npid_load``, ``robot_apd_load``, ``robot_aic_load``, ``robot_uimc_load``: Fig. 13 schemes

* the TQ MA3000 loops of Aftab & Shafiq 2015, Sec. 6: ``ma3000_lnt`` (three LNT controllers,
  Fig. 18) and ``ma3000_stab`` (the stabilised joints alone), one joint chain per major axis.

Parameter sets beside the SSDs (``amplifier.ssv``, ``variants/*.ssv``) are written by hand.
"""
from __future__ import annotations

import math
import sys
from pathlib import Path
from xml.sax.saxutils import quoteattr

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
SSP = ROOT / "ssp"
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from aicosim.ssdwrite import Comp, Conn, Note, ssd_text, vector  # noqa: E402
from aicosim.plants.lffc_heatex import A_COEF, B_COEF, X_COEF  # noqa: E402  (eqs 39-41 of Ali et al. 2010)


def write_loop(folder: Path, name: str, comps, conns, **kw) -> Path:
    """Collect the loop instead of writing it: :func:`loops` returns them all."""
    _LOOPS[folder.name] = ssd_text(name, comps, conns, **kw)
    return folder


_LOOPS: dict[str, str] = {}


# ------------------------------------------------------------------ plant data used in parameters
G_DC = B_COEF / (1.0 + A_COEF.sum(axis=1))[:, None]
DEG_PER_VOLT = 18.0                       # potentiometers: +-180 deg over the +-10 V A/D range
RAD_PER_VOLT = DEG_PER_VOLT * math.pi / 180.0


# ------------------------------------------------------------------------------- heat exchanger
HX_PI = {"p": 2, **vector("kp", [0.05, 0.05]), **vector("ki", [6.0, 6.0]), **vector("kd", [0.0, 0.0]),
         **vector("G", np.pad(np.linalg.inv(G_DC) / 100.0, ((0, 2), (0, 2))).ravel()),
         **vector("tt", [0.05, 0.05]), "anti_windup": 2}
HX_LFFC = {"p": 2, "M": 3, "n_rbf": 2, "width": 1.0, **vector("centre_low", [0.0, 0.0]),
           **vector("centre_high", [35.0, 27.0]), "mu": 0.05, **vector("u_min", [0.3, 0.3]),
           **vector("u_max", [1.0, 1.0]), "seed": 1, "init_scale": 0.1}


def _numbers(a):
    return " ".join(repr(float(v)) for v in np.ravel(a))


def heatex(name, lffc_params=None, title="", header=""):
    ref = Comp("ref", "HeatExchangerSetpoints", outputs=["r[1]", "r[2]"],
               params={"u_low": 0.4, "u_high": 0.9, "hold": 3.0, "seed": 21},
               comment="random reachable set-points, 3 s hold (the steady state of random input levels)")
    plant = Comp("plant", "HeatExchangerHammerstein", inputs=["u[1]", "u[2]"],
                 outputs=["y[1]", "y[2]", "y_true[1]", "y_true[2]"],
                 params={"noise": True, "snr_db": 20.0, **vector("signal_rms", [13.6, 10.5]), "seed": 5,
                         **vector("y0", G_DC @ np.full(2, X_COEF @ 0.65 ** np.arange(1, 5)))},
                 comment="A10 eqs 39-41 with x(t-1), output noise at 20 dB SNR (seeded); starts at the steady state of u = 0.65")
    comps = [ref, plant]
    conns = [("ref.r[1]", "pid.r[1]"), ("ref.r[2]", "pid.r[2]"),
             ("plant.y[1]", "pid.y[1]"), ("plant.y[2]", "pid.y[2]")]
    if lffc_params is None:
        pid = Comp("pid", "PIDController", inputs=["r[1]", "r[2]", "y[1]", "y[2]"], outputs=["u[1]", "u[2]"],
                   params={**HX_PI, **vector("u0", [0.65, 0.65]), **vector("u_min", [0.3, 0.3]),
                           **vector("u_max", [1.0, 1.0])},
                   comment="PI alone: e = G (r - y), G = inverse DC gain / 100 (decoupling), u = 0.65 + PI, in [0.3, 1]")
        comps.insert(1, pid)
        conns += [("pid.u[1]", "plant.u[1]"), ("pid.u[2]", "plant.u[2]")]
        control = "pid.u"
        panels = []
    else:
        pid = Comp("pid", "PIDController", inputs=["r[1]", "r[2]", "y[1]", "y[2]"], outputs=["u[1]", "u[2]"],
                   params={**HX_PI, **vector("u_min", [-0.7, -0.7]), **vector("u_max", [0.7, 0.7])},
                   comment="P_C: the same PI as the PI-alone loop, as the feedback part (u_fb in +-0.7)")
        lffc = Comp("lffc", "UModelLFFC", inputs=["r[1]", "r[2]", "y[1]", "y[2]", "u_fb[1]", "u_fb[2]"],
                    outputs=["u[1]", "u[2]", "u_ff[1]", "u_ff[2]", "y_m[1]", "y_m[2]", "err[1]", "err[2]",
                             "mu_t", "mu_bound", "dy", "loop_gain", "eta", "nr_converged", "singular_count"],
                    params=lffc_params, comment="U-model LFFC (Fig. 2): u = u_ff + u_fb, learns from u")
        comps[1:1] = [pid, lffc]
        conns += [("ref.r[1]", "lffc.r[1]"), ("ref.r[2]", "lffc.r[2]"),
                  ("plant.y[1]", "lffc.y[1]"), ("plant.y[2]", "lffc.y[2]"),
                  ("pid.u[1]", "lffc.u_fb[1]"), ("pid.u[2]", "lffc.u_fb[2]"),
                  ("lffc.u[1]", "plant.u[1]"), ("lffc.u[2]", "plant.u[2]")]
        control = "lffc.u"
        panels = ['<aico:Panel label="learning rate and eq. 35 loop gain">',
                  '  <aico:Signal name="lffc.mu_t" label="mu(t)"/>',
                  '  <aico:Signal name="lffc.loop_gain" label="|1 - mu |y\'||"/>', '</aico:Panel>',
                  '<aico:Panel label="model error Y - Y_m">', '  <aico:Signal name="lffc.err[1]" label="err 1"/>',
                  '  <aico:Signal name="lffc.err[2]" label="err 2"/>', '</aico:Panel>',
                  '<aico:Panel label="feedforward U_ff">', '  <aico:Signal name="lffc.u_ff[1]" label="u_ff 1"/>',
                  '  <aico:Signal name="lffc.u_ff[2]" label="u_ff 2"/>', '</aico:Panel>']
    plot = [f'<aico:Plot xmlns:aico="urn:aicosim:plot" title={quoteattr(title)}>',
            f'  <aico:Tracking reference="ref.r[1]" output="plant.y[1]" control="{control}[1]" label="y1"/>',
            f'  <aico:Tracking reference="ref.r[2]" output="plant.y[2]" control="{control}[2]" label="y2"/>']
    plot += ["  " + p for p in panels] + ["</aico:Plot>"]
    return write_loop(SSP / name, name, comps, conns, stop=300.0, step=0.01, description=title,
                      header=header, plot=plot)


# ---------------------------------------------------------------------------------- robot parts
ROBOT_PID = {"p": 2, **vector("kp", [20.0, 20.0]), **vector("ki", [20.0, 40.0]), **vector("kd", [1.0, 0.2]),
             **vector("tf", [0.02, 0.02]), **vector("u_min", [-10.0, -10.0]), **vector("u_max", [10.0, 10.0]),
             **vector("tt", [0.1, 0.1]), "anti_windup": 2}
ROBOT_LFFC = {"p": 2, "M": 3, "n_rbf": 2, "width": 1.0, **vector("centre_low", [0.0, -1.8]),
              **vector("centre_high", [0.5, -1.0]), "mu": 0.05, **vector("u_min", [-10.0, -10.0]),
              **vector("u_max", [10.0, 10.0]), "seed": 1, "init_scale": 0.1}
Y_CONV = (RAD_PER_VOLT, 0.0)


def robot(name, load, controller, title, header):
    """The 2-link robot with its lab chain; ``controller(comps, conns)`` adds the controller(s).

    The controller reads ``kin.theta_d[i]`` (rad) and ``adc.ai_out[i]`` converted to rad on the
    connection, and must feed ``dac.ao_in[i]`` (V).  Returns the loop folder.
    """
    comps = [
        Comp("refx", "RandomLevels", outputs=["y"], params={"low": 0.25, "high": 0.42, "hold": 3.0, "seed": 11},
             comment="end-effector target x (m): random, 3 s hold, seeded"),
        Comp("refy", "RandomLevels", outputs=["y"], params={"low": -0.20, "high": 0.0, "hold": 3.0, "seed": 12},
             comment="end-effector target y (m)"),
        Comp("kin", "Kinematics", inputs=["x_d", "y_d", "theta[1]", "theta[2]"],
             outputs=["theta_d[1]", "theta_d[2]", "x_eff", "y_eff"], params={"L1": 0.30, "L2": 0.19},
             comment="A10 eqs 44-48: targets to joint set-points; joint angles to end-effector position"),
        Comp("dac", "DAQCard", inputs=["ao_in[1]", "ao_in[2]"], outputs=["ao_out[1]", "ao_out[2]"],
             params={"ao_channels": 2, "ao_bits": 12, "ao_min": -10.0, "ao_max": 10.0, "ai_channels": 0,
                     "ai_bits": 12},
             comment="PCI-1711 D/A (12 bit, +-10 V through the 33-301 interface), the card's D/A instance"),
        Comp("amp1", "ServoAmplifier", inputs=["v_cmd", "current"], outputs=["v_a"],
             params={"gain": 1.2, "v_supply": 12.0, "i_max": 2.0}, comment="SA150D servo amplifier, joint 1"),
        Comp("amp2", "ServoAmplifier", inputs=["v_cmd", "current"], outputs=["v_a"],
             params={"gain": 1.2, "v_supply": 12.0, "i_max": 2.0}, comment="SA150D servo amplifier, joint 2"),
        Comp("arm", "TwoLinkArm", inputs=["v[1]", "v[2]"],
             outputs=["theta[1]", "theta[2]", "omega[1]", "omega[2]", "current[1]", "current[2]", "tau_s[1]",
                      "tau_s[2]", "load_active"],
             params={**vector("theta0", [15.0, -80.0]), "load_on_time": 20.0 if load else -1.0,
                     "load_off_time": -1.0, "substeps": 10},
             comment=("A10 eqs 42-43, HN-GH27/HN-GH12 gearmotors; elastic strings attached at t = 20 s"
                      if load else "A10 eqs 42-43, HN-GH27/HN-GH12 gearmotors; no load")),
        Comp("pot1", "Potentiometer", inputs=["angle"], outputs=["v"], params={"deg_per_volt": DEG_PER_VOLT},
             comment="0-50 kOhm potentiometer, 18 deg/V (+-180 deg over +-10 V)"),
        Comp("pot2", "Potentiometer", inputs=["angle"], outputs=["v"], params={"deg_per_volt": DEG_PER_VOLT}),
        Comp("adc", "DAQCard", inputs=["ai_in[1]", "ai_in[2]"], outputs=["ai_out[1]", "ai_out[2]"],
             params={"ai_channels": 2, "ai_bits": 12, "ai_min": -10.0, "ai_max": 10.0, "ao_channels": 0,
                     "ao_bits": 12},
             comment="PCI-1711 A/D (12 bit, +-10 V), the card's A/D instance"),
    ]
    conns = [("refx.y", "kin.x_d"), ("refy.y", "kin.y_d"),
             ("arm.theta[1]", "kin.theta[1]"), ("arm.theta[2]", "kin.theta[2]"),
             ("dac.ao_out[1]", "amp1.v_cmd"), ("dac.ao_out[2]", "amp2.v_cmd"),
             ("amp1.v_a", "arm.v[1]"), ("amp2.v_a", "arm.v[2]"),
             ("arm.current[1]", "amp1.current"), ("arm.current[2]", "amp2.current"),
             ("arm.theta[1]", "pot1.angle"), ("arm.theta[2]", "pot2.angle"),
             ("pot1.v", "adc.ai_in[1]"), ("pot2.v", "adc.ai_in[2]")]
    ctrl_comps, ctrl_conns, control, panels = controller()
    controls = control if isinstance(control, tuple) else (f"{control}[1]", f"{control}[2]")
    comps[3:3] = ctrl_comps
    conns += ctrl_conns
    plot = [f'<aico:Plot xmlns:aico="urn:aicosim:plot" title={quoteattr(title)}>',
            f'  <aico:Tracking reference="kin.theta_d[1]" output="arm.theta[1]" control="{controls[0]}" '
            'label="primary link" unit="rad" control_unit="V"/>',
            f'  <aico:Tracking reference="kin.theta_d[2]" output="arm.theta[2]" control="{controls[1]}" '
            'label="secondary link" unit="rad" control_unit="V"/>',
            '  <aico:Panel label="end effector (m)">', '    <aico:Signal name="refx.y" label="x target" reference="true"/>',
            '    <aico:Signal name="kin.x_eff" label="x"/>', '    <aico:Signal name="refy.y" label="y target" reference="true"/>',
            '    <aico:Signal name="kin.y_eff" label="y"/>', '  </aico:Panel>',
            '  <aico:Panel label="string torque (N m)">', '    <aico:Signal name="arm.tau_s[1]" label="joint 1"/>',
            '    <aico:Signal name="arm.tau_s[2]" label="joint 2"/>', '  </aico:Panel>']
    plot += ["  " + p for p in panels] + ["</aico:Plot>"]
    return write_loop(SSP / name, name, comps, conns, stop=60.0, step=0.01, description=title,
                      header=header, plot=plot)


def _meas(dst):
    return [(f"adc.ai_out[{i}]", f"{dst}.y[{i}]", Y_CONV) for i in (1, 2)]


def _ref(dst):
    return [(f"kin.theta_d[{i}]", f"{dst}.r[{i}]") for i in (1, 2)]


def _direct(name, fmu, params, comment, extra_outputs=(), panels=()):
    """One 2x2 controller between the joint set-points, the A/D reading and the D/A."""
    c = Comp(name, fmu, inputs=["r[1]", "r[2]", "y[1]", "y[2]"], outputs=["u[1]", "u[2]", *extra_outputs],
             params=params, comment=comment)
    conns = _ref(name) + _meas(name) + [(f"{name}.u[1]", "dac.ao_in[1]"), (f"{name}.u[2]", "dac.ao_in[2]")]
    return [c], conns, f"{name}.u", list(panels)


def pid_only():
    return _direct("pid", "PIDController", ROBOT_PID, "PID tuned by hand at no load (per joint; A10 Sec. 5.2)")


def lffc_pid():
    pid = Comp("pid", "PIDController", inputs=["r[1]", "r[2]", "y[1]", "y[2]"], outputs=["u[1]", "u[2]"],
               params=ROBOT_PID, comment="P_C: the same PID as the PID-alone loops")
    lffc = Comp("lffc", "UModelLFFC", inputs=["r[1]", "r[2]", "y[1]", "y[2]", "u_fb[1]", "u_fb[2]"],
                outputs=["u[1]", "u[2]", "u_ff[1]", "u_ff[2]", "y_m[1]", "y_m[2]", "err[1]", "err[2]", "mu_t",
                         "loop_gain", "nr_converged"],
                params=ROBOT_LFFC, comment="U-model LFFC: M = 3, 2-neuron RBF of width 1 for A0, nLMS rate 0.05 (A10 Sec. 5.2)")
    conns = _ref("pid") + _meas("pid") + _ref("lffc") + _meas("lffc") + [
        ("pid.u[1]", "lffc.u_fb[1]"), ("pid.u[2]", "lffc.u_fb[2]"),
        ("lffc.u[1]", "dac.ao_in[1]"), ("lffc.u[2]", "dac.ao_in[2]")]
    panels = ['<aico:Panel label="feedforward U_ff (V)">', '  <aico:Signal name="lffc.u_ff[1]" label="joint 1"/>',
              '  <aico:Signal name="lffc.u_ff[2]" label="joint 2"/>', '</aico:Panel>']
    return [pid, lffc], conns, "lffc.u", panels


def npid():
    return _direct("npid", "NonlinearPIDController", NPID, "Han's nonlinear PID (fal), tuned at no load")


def apd():
    panels = ['<aico:Panel label="adaptive stiffness and bias estimates">',
              '  <aico:Signal name="apd.a_k[1]" label="k 1"/>', '  <aico:Signal name="apd.a_k[2]" label="k 2"/>',
              '  <aico:Signal name="apd.a_d[1]" label="d 1"/>', '  <aico:Signal name="apd.a_d[2]" label="d 2"/>',
              '</aico:Panel>']
    return _direct("apd", "AdaptivePDController", APD, "adaptive PD, decentralised Slotine-Li",
                   ["a_k[1]", "a_k[2]", "a_d[1]", "a_d[2]"], panels)


def _imc(kind):
    """One SISO controller per joint (inputs r, y; output u, a position command in rad) behind a
    proportional stabiliser ``fb_i`` (OutputFeedback form 1: V = gain K (u - y)): both IMC schemes
    need a stable plant and the joints are integrating at no load."""
    comps, conns = [], []
    for i in (1, 2):
        if kind == "aic":
            c = Comp(f"aic{i}", "AdaptiveIMCController", inputs=["r", "y"], outputs=["u", "yhat"], params=AIC,
                     comment=f"adaptive inverse control (Shafiq 2005 adaptive IMC, issue 7), joint {i}")
        else:
            c = Comp(f"uimc{i}", "HONNUModelController", inputs=["r", "y"], outputs=["u", "y_M"],
                     params={**UIMC, "seed": i},
                     comment=f"U-model IMC (HONN, Shafiq & Butt 2011, issue 5), joint {i}")
        fb = Comp(f"fb{i}", "OutputFeedback", inputs=["u", "y"], outputs=["u_new"],
                  params={"gain": 1.0, "K": STAB_K, "form": 1},
                  comment=f"proportional stabiliser of joint {i}: V = {STAB_K} (u - theta)")
        comps += [c, fb]
        conns += [(f"kin.theta_d[{i}]", f"{c.name}.r"), (f"adc.ai_out[{i}]", f"{c.name}.y", Y_CONV),
                  (f"{c.name}.u", f"fb{i}.u"), (f"adc.ai_out[{i}]", f"fb{i}.y", Y_CONV),
                  (f"fb{i}.u_new", f"dac.ao_in[{i}]")]
    return comps, conns


def aic():
    comps, conns = _imc("aic")
    return comps, conns, ("fb1.u_new", "fb2.u_new"), []


def uimc():
    comps, conns = _imc("uimc")
    return comps, conns, ("fb1.u_new", "fb2.u_new"), []


# Fig. 13 controllers: parameters from small tuning sweeps on this robot with the varying load
# (60 s runs; the best MSE sum of a few grid points each; see docs/reproduction.md)
NPID = {"p": 2, **vector("kp", [8.0, 8.0]), **vector("ki", [10.0, 20.0]), **vector("kd", [1.0, 0.2]),
        **vector("a_p", [0.5, 0.5]), **vector("a_i", [0.5, 0.5]), **vector("a_d", [1.5, 1.5]),
        **vector("delta", [0.05, 0.05]), **vector("tf", [0.02, 0.02])}
APD = {"p": 2, **vector("kD", [2.0, 0.4]), **vector("lam", [10.0, 50.0]), **vector("gamma_J", [1e-3, 1e-3]),
       **vector("gamma_b", [1e-2, 1e-2]), **vector("gamma_k", [1.0, 1.0]), **vector("gamma_d", [1.0, 1.0]),
       **vector("tf", [0.02, 0.02])}
STAB_K = 20.0
AIC = {"n": 2, "m": 2, "d": 1, "p": 10, "L": 5, "lam": 0.999, "mu": 0.5, "delta": 1000.0, "u_min": -3.0,
       "u_max": 3.0, "init_gain": 1.0}
UIMC = {"order": 3, "n_u": 3, "n_y": 1, "eta": 0.1, "u_scale": 2.0, "y_scale": 2.0, "w_low": -0.1, "w_high": 0.1,
        "u_min": -3.0, "u_max": 3.0}


def lffc_loops():
    """The Ali et al. 2010 (U-model LFFC) loops: four heat-exchanger loops, eight robot loops."""
    hx_head = ("Ali et al. 2010, Sec. 4: the 2x2 Hammerstein heat exchanger (eqs 39-41, x(t-1) timing, 20 dB output "
               "noise) tracking random reachable set-points (3 s hold), sample time 0.01 s (assumption). ")
    heatex("lffc_heatex_pi", None, "A10 heat exchanger: PI alone",
           hx_head + "Baseline: the decoupling PI alone.")
    heatex("lffc_heatex_const", {**HX_LFFC, "rate": 0}, "A10 Fig. 4: heat exchanger, LFFC with constant rate 0.05",
           hx_head + "PI + U-model LFFC (M = 3, 2-neuron RBF of width 1, nLMS rate 0.05): Fig. 4.")
    heatex("lffc_heatex_adaptive", {**HX_LFFC, "rate": 1, "fraction": 0.95},
           "A10 Fig. 5: heat exchanger, LFFC with adaptive rate (95 % of eq. 38)",
           hx_head + "PI + U-model LFFC with the learning rate at 95 % of the bound of eq. (38): Fig. 5.")
    A_true = np.array([B_COEF * c for c in X_COEF])
    L_true = np.array([[-0.82, 0.0, -0.75, 0.0], [0.0, -0.61, 0.0, -0.53]])
    heatex("lffc_heatex_oracle", {**HX_LFFC, "M": 4, "ny": 2, "a0_linear": True, "mu": 0.0,
                                  "A_init": _numbers(A_true), "L_init": _numbers(L_true), "W_init": _numbers(np.zeros(4))},
           "A10 heat exchanger: the LFFC law with a well-identified model",
           hx_head + ("The same PI + U-model inverse, but the U-model is the true plant (M = 4, A0 = L [y(t-1); "
                      "y(t-2)], A_j = B c_j from eqs 39-41) and is frozen (mu = 0): what the control law gives "
                      "with a well-identified model."))
    rb_head = ("Ali et al. 2010, Sec. 5: the 2-link robot (eqs 42-48) through the PCI-1711 D/A, SA150D amplifiers, "
               "potentiometers and the PCI-1711 A/D, sample time 0.01 s; end-effector targets random in "
               "[0.25, 0.42] x [-0.20, 0] m (3 s hold, seeded), converted to joint set-points by the inverse "
               "kinematics. The controllers work in rad (A/D volts times 18 deg/V on the connection) and volts. ")
    for load in (False, True):
        tag = "load" if load else "noload"
        what = ("with the elastic strings attached at t = 20 s (varying load, Sec. 5.3)" if load else "at no load")
        robot(f"robot_pid_{tag}", load, pid_only, f"A10 Fig. {11 if load else 9}: 2-link robot, PID {what}",
              rb_head + f"PID alone {what}.")
        robot(f"robot_lffc_{tag}", load, lffc_pid, f"A10 Fig. {12 if load else 10}: 2-link robot, LFFC + PID {what}",
              rb_head + f"U-model LFFC + the same PID {what}.")
    robot("robot_npid_load", True, npid, "A10 Fig. 13: nonlinear PID, varying load",
          rb_head + "Fig. 13 scheme: Han's nonlinear PID, strings attached at t = 20 s.")
    robot("robot_apd_load", True, apd, "A10 Fig. 13: adaptive PD, varying load",
          rb_head + "Fig. 13 scheme: decentralised Slotine-Li adaptive PD, strings attached at t = 20 s.")
    robot("robot_aic_load", True, aic, "A10 Fig. 13: adaptive inverse control, varying load",
          rb_head + ("Fig. 13 scheme: adaptive inverse control (the AdaptiveIMCController of Shafiq 2005, one per "
                     "joint) around a proportional stabiliser per joint; strings attached at t = 20 s."))
    robot("robot_uimc_load", True, uimc, "A10 Fig. 13: U-model IMC, varying load",
          rb_head + ("Fig. 13 scheme: U-model IMC (the HONNUModelController of Shafiq & Butt 2011, one per joint) "
                     "around a proportional stabiliser per joint; strings attached at t = 20 s."))




# ----------------------------------------------------------------------------------- MA3000
#: joint: (DAQ channel, potentiometer deg/V, potentiometer zero in deg)   [LNT] Sec. 6.2
MA3000_JOINTS = {"waist": (1, 40.0, 0.0), "shoulder": (2, 20.0, 180.0), "elbow": (3, 30.0, 0.0)}
#: the order of Fig. 19 (references, controllers and plot), against the channel order above
FIG19 = ("elbow", "shoulder", "waist")
#: eq. (23) in degrees, k read as time in seconds: offset, amplitude, period
MA3000_REF = {"elbow": (0.0, 60.0, 500.0), "shoulder": (180.0, 30.0, 50.0), "waist": (0.0, 80.0, 500.0)}
#: Sec. 6.4: beta_C, beta_E, seed of each joint's LNT controller
MA3000_LNT = {"elbow": (0.75, 0.35, 3), "shoulder": (0.3, 0.1, 2), "waist": (0.225, 0.1, 1)}
DAQ_T = 0.01                              # the MF624 sample time (StepSizeHint of the slow part)


def _ma3000_chain(lnt: bool) -> tuple[list, list]:
    """Feedback, card, amplifiers, arm, potentiometers of the three major axes (Sec. 6.3, Fig. 18).

    The command of joint j enters ``fb_j.u``; returns the components and connections after it.
    """
    comps = [Note("stabilising feedback Delta = u - K theta_V (LNT Sec. 6.3, K = 10), before the D/A")]
    comps += [Comp(f"fb_{j}", "OutputFeedback", ["u", "y"], ["u_new"], {"gain": 1.0, "K": 10.0, "form": 0},
                   step=DAQ_T) for j in MA3000_JOINTS]
    chans = range(1, len(MA3000_JOINTS) + 1)
    comps += [Note("Humusoft MF624, D/A direction (channels 1..3)"),
              Comp("daq_ao", "DAQCard", [f"ao_in[{i}]" for i in chans], [f"ao_out[{i}]" for i in chans],
                   {"ao_channels": 3, "ai_channels": 0}, step=DAQ_T),
              Note("AMC 30A8C servo amplifiers (voltage mode, 2.4 V/V, 24 V supply, 15 A current limit)")]
    comps += [Comp(f"amp_{j}", "ServoAmplifier", ["v_cmd", "current"], ["v_a"], param_source="amplifier.ssv")
              for j in MA3000_JOINTS]
    arm_out = [f"{q}_{j}" for q in ("theta", "omega", "current") + (("angle",) if lnt else ()) for j in MA3000_JOINTS]
    comps += [Note("the robot: docs/models.md#ma3000-arm defaults"),
              Comp("arm", "MA3000Arm", [f"v_{j}" for j in MA3000_JOINTS], arm_out,
                   {"coupling": 1, "substeps": 2}),
              Note("conductive-plastic potentiometers: LNT Sec. 6.2 calibration.  A potentiometer is static and "
                   "only the\nA/D reads it, so it is evaluated at the A/D's 10 ms sample times (same A/D readings "
                   "as at 1 ms)")]
    comps += [Comp(f"pot_{j}", "Potentiometer", ["angle"], ["v"], {"deg_per_volt": cal, "offset": zero},
                   step=DAQ_T) for j, (_ch, cal, zero) in MA3000_JOINTS.items()]
    comps += [Note("Humusoft MF624, A/D direction (channels 1..3)"),
              Comp("daq_ai", "DAQCard", [f"ai_in[{i}]" for i in chans], [f"ai_out[{i}]" for i in chans],
                   {"ao_channels": 0, "ai_channels": 3}, step=DAQ_T)]
    J = MA3000_JOINTS
    fb_order = FIG19 if lnt else tuple(J)
    conns = [(f"daq_ai.ai_out[{J[j][0]}]", f"fb_{j}.y") for j in fb_order]
    conns += [(f"fb_{j}.u_new", f"daq_ao.ao_in[{J[j][0]}]") for j in fb_order]
    conns += [Note("D/A -> amplifiers -> motors; motor currents back to the amplifiers' current limit")]
    conns += [(f"daq_ao.ao_out[{ch}]", f"amp_{j}.v_cmd") for j, (ch, _c, _z) in J.items()]
    conns += [(f"amp_{j}.v_a", f"arm.v_{j}") for j in J]
    conns += [(f"arm.current_{j}", f"amp_{j}.current") for j in J]
    conns += [Note("joint angles -> potentiometers -> A/D")]
    conns += [(f"arm.theta_{j}", f"pot_{j}.angle") for j in J]
    conns += [(f"pot_{j}.v", f"daq_ai.ai_in[{ch}]") for j, (ch, _c, _z) in J.items()]
    return comps, conns


MA3000_LNT_HEADER = """\
Aftab & Shafiq 2015, Sec. 6, Fig. 18: decentralised LNT position tracking of the TQ MA3000 major joints.

Per joint (waist = DAQ channel 1, shoulder = 2, elbow = 3), the signal chain of Sec. 6.3:
  ref_j (eq. 23, deg) -> lnt_j (LNT, 10 ms) -> u_j (V)
  -> fb_j: Delta = u - K theta_V, K = 10 (discrete time, in the controller computer, BEFORE the D/A:
     "the DT closed loop inputs Delta(k) = u(k) - theta(k) are converted into CT signals by the D/A")
  -> daq_ao (MF624 D/A, 14 bit, +-10 V, zero-order hold) -> amp_j (AMC 30A8C, 2.4 V/V, 24 V)
  -> arm (MA3000Arm, 1 ms, coupled) -> pot_j (40 / 20 / 30 deg/V; shoulder 0 V = 180 deg)
  -> daq_ai (MF624 A/D, 14 bit) -> theta_V (V) -> fb_j.y and lnt_j.y
The controllers work in volts, as the card delivers them (Sec. 6.2: the calibration is "used to
convert the system response from volts to degrees"); the references of eq. (23) are given in
degrees and converted to volts on their connection by the inverse calibration, (r - zero)/(deg/V).
(Controllers fed in degrees make the LNT loop 20-40 times stiffer and it diverges with this arm
model: docs/reproduction.md, examples/ma3000_figures.py.)
The card is two instances (D/A and A/D directions; plants/hardware_fmu.py).  References,
controllers, feedback and the card step at the 10 ms DAQ sample time (StepSizeHint); amplifiers
and arm at the 1 ms base step.
Variants: "decoupled" (arm.coupling = 0: three independent joints)."""

MA3000_STAB_HEADER = """\
TQ MA3000 major axes stabilised by output feedback alone (no LNT): the plant the LNT controllers
of Aftab & Shafiq 2015 Sec. 6 see, for step responses (Remark 4.1, eq. 17) and the stability tests.

Per joint (waist = channel 1, shoulder = 2, elbow = 3), as in Sec. 6.3 and Fig. 18:
  cmd_j.y (u, V) -> fb_j: Delta = u - K theta_V (K = 10, in the controller computer)
  -> daq_ao (MF624 D/A, 14 bit, +-10 V) -> amp_j (AMC 30A8C, 2.4 V/V, 24 V) -> arm
  -> pot_j (40 / 20 / 30 deg/V, shoulder offset 180 deg) -> daq_ai (MF624 A/D) -> fb_j.y
The card is two instances (D/A and A/D directions, plants/hardware_fmu.py).
Commands, feedback and the card run at the 10 ms DAQ sample time (StepSizeHint); amplifiers
and arm at the 1 ms base step.
Variant "open": K = 0 (no stabilising feedback; the D/A gets u itself)."""


def ma3000_lnt():
    refs = [Note("references of LNT eq. (23) in degrees, k read as time in seconds "
                 "(docs/models.md#sine-references)")]
    refs += [Comp(f"ref_{j}", "SineSource", [], ["y"], {"offset": off, "a[1]": amp, "T[1]": period}, step=DAQ_T)
             for j in FIG19 for off, amp, period in [MA3000_REF[j]]]
    lnts = [Note("decentralised LNT controllers (Sec. 6.4 parameters; m = n = 4 and alpha = 1 as in Sec. 5)")]
    lnts += [Comp(f"lnt_{j}", "LNTController", ["r", "y"], ["u", "u_C", "u_E", "e_C", "e_E"],
                  {"m": 4, "n": 4, "alpha": 1.0, "x": 0.25, "beta_C": bc, "beta_E": be, "w_init": 1.0,
                   "seed": seed, "ordering": 0}, step=DAQ_T)
             for j in FIG19 for bc, be, seed in [MA3000_LNT[j]]]
    chain, chain_conns = _ma3000_chain(lnt=True)
    conns = [Note("controller computer, all in volts: reference (deg -> V) and A/D reading -> LNT -> u;\n"
                  "Delta = u - K theta_V -> D/A")]
    for j in FIG19:
        ch, cal, zero = MA3000_JOINTS[j]
        conns += [Conn(f"ref_{j}.y", f"lnt_{j}.r", 1.0 / cal, (0.0 - zero) / cal,
                       f"deg -> V through the inverse calibration: (r - {zero:g}) / {cal:g}"),
                  (f"daq_ai.ai_out[{ch}]", f"lnt_{j}.y"), (f"lnt_{j}.u", f"fb_{j}.u")]
    plot = ['<aico:Plot xmlns:aico="urn:aicosim:plot" title="LNT Fig. 19: MA3000 elbow, shoulder, waist '
            '(position in deg, u in V)">']
    plot += [f'  <aico:Tracking reference="ref_{j}.y" output="arm.angle_{j}" control="lnt_{j}.u" label="{j}" '
             'unit="deg" control_unit="V"/>' for j in FIG19]
    plot += ['  <aico:Panel label="D/A command Delta (V)">']
    plot += [f'    <aico:Signal name="daq_ao.ao_out[{MA3000_JOINTS[j][0]}]" label="{j}"/>' for j in FIG19]
    plot += ["  </aico:Panel>"]
    plot += [f'  <aico:XY x="lnt_{j}.e_E" y="lnt_{j}.e_C" label="{j}: e_C against e_E"/>' for j in FIG19]
    plot += ["</aico:Plot>"]
    return write_loop(SSP / "ma3000_lnt", "ma3000_lnt", refs + lnts + chain, conns + chain_conns, stop=500.0,
                      step=0.001, header=MA3000_LNT_HEADER, plot=plot,
                      description="MA3000 waist/shoulder/elbow, three LNT controllers through MF624, AMC 30A8C, "
                                  "potentiometers")


def ma3000_stab():
    cmds = [Note("step commands u (V): 5 V at t = 1 s on every joint")]
    cmds += [Comp(f"cmd_{j}", "SineSource", [], ["y"], {"step_time": 1.0, "step_value": 5.0}, step=DAQ_T)
             for j in MA3000_JOINTS]
    chain, chain_conns = _ma3000_chain(lnt=False)
    conns = [Note("controller computer: command and A/D reading -> Delta -> D/A")]
    conns += [(f"cmd_{j}.y", f"fb_{j}.u") for j in MA3000_JOINTS]
    panels = [("A/D reading theta_V (V)", "daq_ai.ai_out[{ch}]"), ("D/A command Delta (V)", "daq_ao.ao_out[{ch}]"),
              ("motor current (A)", "arm.current_{j}")]
    plot = ['<aico:Plot xmlns:aico="urn:aicosim:plot" title="MA3000 stabilised by Delta = u - 10 theta_V: '
            '5 V command steps">']
    for label, signal in panels:
        plot += [f"  <aico:Panel label={quoteattr(label)}>"]
        plot += [f'    <aico:Signal name="{signal.format(ch=ch, j=j)}" label="{j}"/>'
                 for j, (ch, _c, _z) in MA3000_JOINTS.items()]
        plot += ["  </aico:Panel>"]
    plot += ["</aico:Plot>"]
    return write_loop(SSP / "ma3000_stab", "ma3000_stab", cmds + chain, conns + chain_conns, stop=20.0,
                      step=0.001, header=MA3000_STAB_HEADER, plot=plot,
                      description="MA3000 waist/shoulder/elbow with Delta = u - 10 theta_V, step commands")


# ------------------------------------------------------------------------------------- main
def loops() -> dict[str, str]:
    """Every generated loop: name -> the text of its SystemStructure.ssd."""
    _LOOPS.clear()
    lffc_loops()
    ma3000_lnt()
    ma3000_stab()
    return dict(_LOOPS)


def main(argv: list[str]) -> int:
    check = argv == ["--check"]
    if argv and not check:
        print("usage: python ssp/generate.py [--check]", file=sys.stderr)
        return 2
    stale = []
    for name, text in loops().items():
        path = SSP / name / "SystemStructure.ssd"
        if path.is_file() and path.read_text() == text:
            continue
        stale.append(name)
        if not check:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text)
    verb = "differ from what ssp/generate.py writes" if check else "written"
    print(f"{len(stale)} SSDs {verb}" + (": " + ", ".join(stale) if stale else ""))
    return 1 if check and stale else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
