"""Write the SSDs of the Ali et al. 2010 (U-model LFFC) loops into ssp/ (run once after editing this file).

The SSDs in ``ssp/lffc_heatex_*`` and ``ssp/robot_*`` are the source of truth and are committed;
this script only saves typing the many identical robot parts by hand.  Each SSD says what it is
in its header comment.  Usage: ``python examples/lffc_make_loops.py``.

Loops (see docs/reproduction.md, section "U-model LFFC"):

* ``lffc_heatex_pi``       heat exchanger, PI (decoupled) alone
* ``lffc_heatex_const``    PI + U-model LFFC, constant rate 0.05 (Fig. 4)
* ``lffc_heatex_adaptive`` PI + U-model LFFC, rate at 95 % of the eq. (38) bound (Fig. 5)
* ``lffc_heatex_oracle``   PI + the same control law with a well-identified model (true plant, frozen)
* ``robot_pid_noload``, ``robot_pid_load``       2-link robot, PID alone (Figs. 9, 11)
* ``robot_lffc_noload``, ``robot_lffc_load``     PID + U-model LFFC (Figs. 10, 12)
* ``robot_npid_load``, ``robot_apd_load``, ``robot_aic_load``, ``robot_uimc_load``: Fig. 13 schemes
"""
from __future__ import annotations

import math
from pathlib import Path
from xml.sax.saxutils import escape, quoteattr

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
SSP = ROOT / "ssp"

# ------------------------------------------------------------------ plant data used in parameters
A_COEF = np.array([[0.82, 0.75], [0.61, 0.53]])
B_COEF = np.array([[0.81, 0.53], [0.62, 0.22]])
X_COEF = np.array([-31.549, 41.732, 24.201, 68.634])
G_DC = B_COEF / (1.0 + A_COEF.sum(axis=1))[:, None]
DEG_PER_VOLT = 18.0                       # potentiometers: +-180 deg over the +-10 V A/D range
RAD_PER_VOLT = DEG_PER_VOLT * math.pi / 180.0


class Comp:
    def __init__(self, name, fmu, inputs=(), outputs=(), params=None, comment=""):
        self.name, self.fmu = name, fmu
        self.inputs, self.outputs = list(inputs), list(outputs)
        self.params = dict(params or {})
        self.comment = comment


def _value(v):
    if isinstance(v, bool):
        return f'<ssv:Boolean value="{str(v).lower()}"/>'
    if isinstance(v, int):
        return f'<ssv:Integer value="{v}"/>'
    if isinstance(v, float):
        return f'<ssv:Real value="{v!r}"/>'
    return f"<ssv:String value={quoteattr(v)}/>"


def _vec(name, values):
    return {f"{name}[{i + 1}]": float(v) for i, v in enumerate(values)}


def ssd(name, description, header, comps, connections, stop, plot):
    out = ['<?xml version="1.0" encoding="UTF-8"?>', "<!-- " + escape(header.strip()).replace("--", "-") + " -->",
           '<ssd:SystemStructureDescription xmlns:ssd="http://ssp-standard.org/SSP1/SystemStructureDescription"',
           '    xmlns:ssc="http://ssp-standard.org/SSP1/SystemStructureCommon"',
           '    xmlns:ssv="http://ssp-standard.org/SSP1/SystemStructureParameterValues"',
           '    xmlns:osp="http://opensimulationplatform.com/SSP/OSPAnnotations"',
           f'    version="1.0" name="{name}">',
           f"  <ssd:System name=\"{name}\" description={quoteattr(description)}>",
           "    <ssd:Elements>"]
    for c in comps:
        if c.comment:
            out.append(f"      <!-- {escape(c.comment)} -->")
        out.append(f'      <ssd:Component name="{c.name}" source="resources/{c.fmu}.fmu">')
        out.append("        <ssd:Connectors>")
        for n in c.inputs:
            out.append(f'          <ssd:Connector name="{n}" kind="input"><ssc:Real/></ssd:Connector>')
        for n in c.outputs:
            out.append(f'          <ssd:Connector name="{n}" kind="output"><ssc:Real/></ssd:Connector>')
        out.append("        </ssd:Connectors>")
        if c.params:
            out.append("        <ssd:ParameterBindings><ssd:ParameterBinding><ssd:ParameterValues>")
            out.append('          <ssv:ParameterSet version="1.0" name="default"><ssv:Parameters>')
            for k, v in c.params.items():
                out.append(f'            <ssv:Parameter name="{k}">{_value(v)}</ssv:Parameter>')
            out.append("          </ssv:Parameters></ssv:ParameterSet>")
            out.append("        </ssd:ParameterValues></ssd:ParameterBinding></ssd:ParameterBindings>")
        out.append("      </ssd:Component>")
    out.append("    </ssd:Elements>")
    out.append("    <ssd:Connections>")
    for conn in connections:
        a, b = conn[0], conn[1]
        se, _, sc = a.partition(".")
        ee, _, ec = b.partition(".")
        head = (f'      <ssd:Connection startElement="{se}" startConnector="{sc}" '
                f'endElement="{ee}" endConnector="{ec}"')
        if len(conn) > 2:
            f, o = conn[2]
            out.append(head + ">")
            out.append(f'        <ssc:LinearTransformation factor="{f!r}" offset="{o!r}"/>')
            out.append("      </ssd:Connection>")
        else:
            out.append(head + "/>")
    out.append("    </ssd:Connections>")
    out.append("  </ssd:System>")
    out.append(f'  <ssd:DefaultExperiment startTime="0.0" stopTime="{stop!r}">')
    out.append('    <ssd:Annotations><ssc:Annotation type="com.opensimulationplatform">'
               '<osp:Algorithm><osp:FixedStepAlgorithm baseStepSize="0.01"/></osp:Algorithm>'
               "</ssc:Annotation></ssd:Annotations>")
    out.append("  </ssd:DefaultExperiment>")
    out.append("  <ssd:Annotations>")
    out.append('    <ssc:Annotation type="org.aicosim">')
    out += ["      " + line for line in plot]
    out.append("    </ssc:Annotation>")
    out.append("  </ssd:Annotations>")
    out.append("</ssd:SystemStructureDescription>")
    folder = SSP / name
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "SystemStructure.ssd").write_text("\n".join(out) + "\n")
    return folder


# ------------------------------------------------------------------------------- heat exchanger
HX_PI = {"p": 2, **_vec("kp", [0.05, 0.05]), **_vec("ki", [6.0, 6.0]), **_vec("kd", [0.0, 0.0]),
         **_vec("G", np.pad(np.linalg.inv(G_DC) / 100.0, ((0, 2), (0, 2))).ravel()),
         **_vec("tt", [0.05, 0.05]), "anti_windup": 2}
HX_LFFC = {"p": 2, "M": 3, "n_rbf": 2, "width": 1.0, **_vec("centre_low", [0.0, 0.0]),
           **_vec("centre_high", [35.0, 27.0]), "mu": 0.05, **_vec("u_min", [0.3, 0.3]),
           **_vec("u_max", [1.0, 1.0]), "seed": 1, "init_scale": 0.1}


def _numbers(a):
    return " ".join(repr(float(v)) for v in np.ravel(a))


def heatex(name, lffc_params=None, title="", header=""):
    ref = Comp("ref", "HeatExchangerSetpoints", outputs=["r[1]", "r[2]"],
               params={"u_low": 0.4, "u_high": 0.9, "hold": 3.0, "seed": 21},
               comment="random reachable set-points, 3 s hold (the steady state of random input levels)")
    plant = Comp("plant", "HeatExchangerHammerstein", inputs=["u[1]", "u[2]"],
                 outputs=["y[1]", "y[2]", "y_true[1]", "y_true[2]"],
                 params={"noise": True, "snr_db": 20.0, **_vec("signal_rms", [13.6, 10.5]), "seed": 5,
                         **_vec("y0", G_DC @ np.full(2, X_COEF @ 0.65 ** np.arange(1, 5)))},
                 comment="A10 eqs 39-41 with x(t-1), output noise at 20 dB SNR (seeded); starts at the steady state of u = 0.65")
    comps = [ref, plant]
    conns = [("ref.r[1]", "pid.r[1]"), ("ref.r[2]", "pid.r[2]"),
             ("plant.y[1]", "pid.y[1]"), ("plant.y[2]", "pid.y[2]")]
    if lffc_params is None:
        pid = Comp("pid", "PIDController", inputs=["r[1]", "r[2]", "y[1]", "y[2]"], outputs=["u[1]", "u[2]"],
                   params={**HX_PI, **_vec("u0", [0.65, 0.65]), **_vec("u_min", [0.3, 0.3]),
                           **_vec("u_max", [1.0, 1.0])},
                   comment="PI alone: e = G (r - y), G = inverse DC gain / 100 (decoupling), u = 0.65 + PI, in [0.3, 1]")
        comps.insert(1, pid)
        conns += [("pid.u[1]", "plant.u[1]"), ("pid.u[2]", "plant.u[2]")]
        control = "pid.u"
        panels = []
    else:
        pid = Comp("pid", "PIDController", inputs=["r[1]", "r[2]", "y[1]", "y[2]"], outputs=["u[1]", "u[2]"],
                   params={**HX_PI, **_vec("u_min", [-0.7, -0.7]), **_vec("u_max", [0.7, 0.7])},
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
    return ssd(name, title, header, comps, conns, 300.0, plot)


# ---------------------------------------------------------------------------------- robot parts
ROBOT_PID = {"p": 2, **_vec("kp", [20.0, 20.0]), **_vec("ki", [20.0, 40.0]), **_vec("kd", [1.0, 0.2]),
             **_vec("tf", [0.02, 0.02]), **_vec("u_min", [-10.0, -10.0]), **_vec("u_max", [10.0, 10.0]),
             **_vec("tt", [0.1, 0.1]), "anti_windup": 2}
ROBOT_LFFC = {"p": 2, "M": 3, "n_rbf": 2, "width": 1.0, **_vec("centre_low", [0.0, -1.8]),
              **_vec("centre_high", [0.5, -1.0]), "mu": 0.05, **_vec("u_min", [-10.0, -10.0]),
              **_vec("u_max", [10.0, 10.0]), "seed": 1, "init_scale": 0.1}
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
             params={**_vec("theta0", [15.0, -80.0]), "load_on_time": 20.0 if load else -1.0,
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
    return ssd(name, title, header, comps, conns, 60.0, plot)


def _meas(dst):
    return [(f"adc.ai_out[{i}]", f"{dst}.y[{i}]", Y_CONV) for i in (1, 2)]


def _ref(dst):
    return [(f"kin.theta_d[{i}]", f"{dst}.r[{i}]") for i in (1, 2)]


def pid_only():
    c = Comp("pid", "PIDController", inputs=["r[1]", "r[2]", "y[1]", "y[2]"], outputs=["u[1]", "u[2]"],
             params=ROBOT_PID, comment="PID tuned by hand at no load (per joint; A10 Sec. 5.2)")
    return [c], _ref("pid") + _meas("pid") + [("pid.u[1]", "dac.ao_in[1]"), ("pid.u[2]", "dac.ao_in[2]")], \
        "pid.u", []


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
    c = Comp("npid", "NonlinearPIDController", inputs=["r[1]", "r[2]", "y[1]", "y[2]"], outputs=["u[1]", "u[2]"],
             params=NPID, comment="Han's nonlinear PID (fal), tuned at no load")
    return [c], _ref("npid") + _meas("npid") + [("npid.u[1]", "dac.ao_in[1]"), ("npid.u[2]", "dac.ao_in[2]")], \
        "npid.u", []


def apd():
    c = Comp("apd", "AdaptivePDController", inputs=["r[1]", "r[2]", "y[1]", "y[2]"],
             outputs=["u[1]", "u[2]", "a_k[1]", "a_k[2]", "a_d[1]", "a_d[2]"],
             params=APD, comment="adaptive PD, decentralised Slotine-Li")
    panels = ['<aico:Panel label="adaptive stiffness and bias estimates">',
              '  <aico:Signal name="apd.a_k[1]" label="k 1"/>', '  <aico:Signal name="apd.a_k[2]" label="k 2"/>',
              '  <aico:Signal name="apd.a_d[1]" label="d 1"/>', '  <aico:Signal name="apd.a_d[2]" label="d 2"/>',
              '</aico:Panel>']
    return [c], _ref("apd") + _meas("apd") + [("apd.u[1]", "dac.ao_in[1]"), ("apd.u[2]", "dac.ao_in[2]")], \
        "apd.u", panels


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
NPID = {"p": 2, **_vec("kp", [8.0, 8.0]), **_vec("ki", [10.0, 20.0]), **_vec("kd", [1.0, 0.2]),
        **_vec("a_p", [0.5, 0.5]), **_vec("a_i", [0.5, 0.5]), **_vec("a_d", [1.5, 1.5]),
        **_vec("delta", [0.05, 0.05]), **_vec("tf", [0.02, 0.02])}
APD = {"p": 2, **_vec("kD", [2.0, 0.4]), **_vec("lam", [10.0, 50.0]), **_vec("gamma_J", [1e-3, 1e-3]),
       **_vec("gamma_b", [1e-2, 1e-2]), **_vec("gamma_k", [1.0, 1.0]), **_vec("gamma_d", [1.0, 1.0]),
       **_vec("tf", [0.02, 0.02])}
STAB_K = 20.0
AIC = {"n": 2, "m": 2, "d": 1, "p": 10, "L": 5, "lam": 0.999, "mu": 0.5, "delta": 1000.0, "u_min": -3.0,
       "u_max": 3.0, "init_gain": 1.0}
UIMC = {"order": 3, "n_u": 3, "n_y": 1, "eta": 0.1, "u_scale": 2.0, "y_scale": 2.0, "w_low": -0.1, "w_high": 0.1,
        "u_min": -3.0, "u_max": 3.0}


def main():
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


if __name__ == "__main__":
    main()
    from aicosim.fmi import exit_process  # pythonfmu FMUs may abort a normal exit

    exit_process()
