"""Aftab & Shafiq 2015 (LNT), simulation examples: the experiments behind docs/reproduction.md, section LNT.

Each function runs loops through the library and returns the row's numbers (names ``lnt.r<row>.*``).
"""
from __future__ import annotations

import math
import shutil

import numpy as np

from aicosim import metrics
from aicosim.errors import SimulationError
from aicosim.reproducing import experiment
from aicosim.ssdwrite import Comp, write_loop
from aicosim.stepping import simulate


def _open_loop(ctx, name, comps, conns, stop, step):
    folder = write_loop(ctx.tmp / name, name, comps, conns, stop=stop, step=step)
    (folder / "resources").mkdir(exist_ok=True)
    for c in {c.fmu for c in comps}:
        shutil.copy(ctx.fmus[c], folder / "resources" / f"{c}.fmu")
    return simulate(folder)


def _step():
    return Comp("u", "SineSource", outputs=["y"], params={"step_time": 0.0, "step_value": 1.0})


def _rise(t, y, lo, hi, final):
    return float(t[np.argmax(y >= hi * final)] - t[np.argmax(y >= lo * final)])


@experiment("lnt", "open_loop", fast=True, figures=("lnt_fig6_arm_open_loop.png",), numbers={
    "lnt.r1.y_sys": ".4f", "lnt.r1.rise1090": ".3f", "lnt.r1.rise0595": ".3f",
    "lnt.r1.beta1090": ".2f", "lnt.r1.beta0595": ".2f", "lnt.r1.overshoot": ".0f",
    "lnt.r3.dc": ".4f", "lnt.r3.s1": ".1f", "lnt.r3.s2": ".3f", "lnt.r3.s3": ".3f",
    "lnt.r3.t_sys_ms": ".3f", "lnt.r3.beta": ".3g",
    "lnt.r4.dc": ".1f", "lnt.r4.peak": ".2f", "lnt.r4.rise": ".2f", "lnt.r4.beta": ".2f"})
def open_loop(ctx):
    """Rows 1, 3, 4 (Figs. 6(b), 12, eqs. (17), (18)): unit-step responses of the three plants.

    eq. (17): beta_C = t_SYS / y_SYS from the open-loop (stabilised) unit-step response.
    """
    v = {}
    fb = Comp("fb", "OutputFeedback", ["u", "y"], ["u_new"], {"gain": 1.0, "K": 3.0})
    arm = _open_loop(ctx, "arm_step", [_step(), fb, Comp("arm", "SingleLinkArm", ["u"], ["y", "dy"])],
                     [("u.y", "fb.u"), ("arm.y", "fb.y"), ("fb.u_new", "arm.u")], stop=20.0, step=1e-3)
    t, y = arm["time"], arm["arm.y"]
    yss = float(y[-1])
    v["lnt.r1.y_sys"] = yss
    v["lnt.r1.rise1090"] = _rise(t, y, 0.1, 0.9, yss)
    v["lnt.r1.rise0595"] = _rise(t, y, 0.05, 0.95, yss)
    v["lnt.r1.beta1090"] = v["lnt.r1.rise1090"] / yss
    v["lnt.r1.beta0595"] = v["lnt.r1.rise0595"] / yss
    v["lnt.r1.overshoot"] = 100.0 * (float(np.max(y)) / yss - 1.0)
    mp = _open_loop(ctx, "map_step", [_step(), Comp("plant", "NoisyNonlinearMap", ["u"], ["y", "rho"], {"noise": 0.0})],
                    [("u.y", "plant.u")], stop=0.05, step=1e-3)
    rho = mp["plant.rho"]
    v["lnt.r3.dc"] = float(rho[-1])
    v["lnt.r3.s1"], v["lnt.r3.s2"], v["lnt.r3.s3"] = (float(x) for x in rho[1:4])
    T = 1e-3
    t_sys = rho[-1] / rho[1] * T                       # linear interpolation of the first sample to the DC gain
    v["lnt.r3.t_sys_ms"] = float(t_sys * 1e3)
    v["lnt.r3.beta"] = float(t_sys / rho[-1])
    tf = _open_loop(ctx, "tf_step", [_step(), Comp("plant", "TransferFunction", ["u"], ["y"])],
                    [("u.y", "plant.u")], stop=100.0, step=0.02)
    t, y = tf["time"], tf["plant.y"]
    dc = float(y[-1])
    v["lnt.r4.dc"] = dc
    v["lnt.r4.peak"] = float(np.max(y))
    v["lnt.r4.rise"] = _rise(t, y, 0.1, 0.9, dc)
    v["lnt.r4.beta"] = v["lnt.r4.rise"] / dc
    if ctx.figures is not None:
        _fig6(ctx, arm)
    return v


def _fig6(ctx, step_run):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from aicosim.observing import atomic_savefig

    fig, ax = plt.subplots(1, 3, figsize=(13, 3.4))
    for y0 in (0.5, 3.0):
        r = _open_loop(ctx, f"arm_free_{y0}", [Comp("arm", "SingleLinkArm", ["u"], ["y"], {"y0": y0})], [],
                       stop=20.0, step=1e-3)
        ax[0].plot(r["time"], r["arm.y"], label=f"y(0) = {y0}")
        fb = [Comp("zero", "SineSource", outputs=["y"]),
              Comp("fb", "OutputFeedback", ["u", "y"], ["u_new"], {"gain": 1.0, "K": 3.0}),
              Comp("arm", "SingleLinkArm", ["u"], ["y"], {"y0": y0})]
        r = _open_loop(ctx, f"arm_fb_{y0}", fb, [("zero.y", "fb.u"), ("arm.y", "fb.y"), ("fb.u_new", "arm.u")],
                       stop=20.0, step=1e-3)
        ax[1].plot(r["time"], r["arm.y"], label=f"y(0) = {y0}")
    ax[0].set_title("(a) open loop, u = 0 (pi is unstable)", fontsize=9)
    ax[1].set_title("(b) with u_new = u - 3 y, u = 0", fontsize=9)
    t, y = step_run["time"], step_run["arm.y"]
    yss = y[-1]
    ax[2].plot(t, y)
    ax[2].axhline(yss, color="gray", lw=0.6)
    ax[2].set_title(f"(b') unit step: y_SYS = {yss:.4f} rad, rise 5-95 % {_rise(t, y, 0.05, 0.95, yss):.3f} s",
                    fontsize=9)
    for a in ax:
        a.set_xlabel("time (s)")
        if a.get_legend_handles_labels()[0]:
            a.legend(fontsize=7)
    ax[0].set_ylabel("arm angle y (rad)")
    fig.suptitle("LNT Fig. 6 from our FMUs: single-link arm, eq. (19)", fontsize=10)
    fig.tight_layout()
    atomic_savefig(fig, ctx.figures / "lnt_fig6_arm_open_loop.png")
    plt.close(fig)


def _closed_form(errs, ordering, sC, sE, uC, uE):
    """Eqs. (9), (11) with the chosen ordering (an independent recursion of the closed form)."""
    eE = uE - uC
    out = []
    for e in errs:
        if ordering == 0:
            uE = sE * eE + uC
            uC = sC * e + uE
        elif ordering == 1:
            uC = sC * e + uE
            uE = sE * eE + uC
        else:
            uE, uC = sE * eE + uC, sC * e + uE
        eE = uE - uC
        out.append((uC, uE, eE))
    return np.array(out)


@experiment("lnt", "closed_form", fast=True, numbers={
    "lnt.r9.core0": "~.1e", "lnt.r9.core1": "~.1e", "lnt.r9.core2": "~.1e", "lnt.r9.samples": "d",
    "lnt.r9.loop_du": "~.1e", "lnt.r9.loop_stop": ".0f"})
def closed_form(ctx):
    """Row 9 (finding 2): the two networks equal the closed form of eqs. (9), (11).

    Core: LNT (beta_C 2.8, beta_E 0.985, seed 4) against the recursion of eqs. (9), (11) on 3000 random
    errors, every ordering: max relative difference.  Loop: LNTController against
    LinearAdaptiveFilterController started from the same outputs on Remark 4.2's plant, 40 s.
    """
    from aicosim.controllers.lnt import LNT

    v = {}
    n = 3000
    errs = np.random.default_rng(8).normal(0, 0.5, n)
    errs[0] = 0.0
    for ordering in (0, 1, 2):
        c = LNT(beta_C=2.8, beta_E=0.985, ordering=ordering, seed=4)
        uC0, uE0 = c.initial_outputs
        got = np.array([(c.sample(float(e)), c.u_E, c.e_E) for e in errs])
        ref = _closed_form(errs, ordering, math.sqrt(2.8), math.sqrt(0.985), uC0, uE0)
        v[f"lnt.r9.core{ordering}"] = float(np.max(np.abs(got - ref)) / np.max(np.abs(ref)))
    v["lnt.r9.samples"] = n
    stop = 40.0
    uC0, uE0 = LNT(beta_C=0.65, beta_E=0.985, seed=1).initial_outputs
    a = simulate(ctx.ssps["lnt_rem42_linear"], stop_time=stop, record=["lnt.u"])
    b = simulate(ctx.ssps["laf_rem42_linear"], stop_time=stop, record=["laf.u"],
                 overrides=[f"laf.u_C0={uC0!r}", f"laf.u_E0={uE0!r}"])
    v["lnt.r9.loop_du"] = float(np.max(np.abs(a["lnt.u"] - b["laf.u"])))
    v["lnt.r9.loop_stop"] = stop
    return v


@experiment("lnt", "diverge", figures=("lnt_ex1_paper.png",), numbers={
    "lnt.r12.t0": ".3f", "lnt.r12.t1": ".3f", "lnt.r12.t2": ".3f", "lnt.r12.y_fail": ".2f",
    "lnt.r12.rows": "d", "lnt.r12.kp": ".3f", "lnt.r12.ki": ".1f", "lnt.r12.ki10": ".2f",
    "lnt.r12.sigma200": ".3f", "lnt.r12.sigma40": ".3f"})
def diverge(ctx):
    """Row 12 (finding 4): Ex. 1 with beta_C = 2.8, beta_E = 0.985, T = 1 ms diverges in every ordering.

    Equivalent incremental PI (Lemma 1 with eqs. (9), (11)): Kp = sqrt(beta_C beta_E),
    Ki = sqrt(beta_C) (1 - sqrt(beta_E)) / T.
    """
    v = {}
    for ordering in (0, 1, 2):
        try:
            simulate(ctx.ssps["lnt_ex1_arm"], stop_time=30.0, overrides=[f"lnt.ordering={ordering}"],
                     record=None if ordering == 0 else ["arm.y"])
            raise RuntimeError(f"lnt_ex1_arm ordering {ordering} did not diverge in 30 s")
        except SimulationError as e:
            if e.component != "arm":
                raise
            v[f"lnt.r12.t{ordering}"] = float(e.time)
            if ordering == 0:
                paper = e.result
                v["lnt.r12.rows"] = len(e.result)
                import re

                v["lnt.r12.y_fail"] = float(re.search(r"= (-?[\d.]+) left the divergence bound", str(e)).group(1))
    bC, bE = 2.8, 0.985
    v["lnt.r12.kp"] = math.sqrt(bC * bE)
    v["lnt.r12.ki"] = math.sqrt(bC) * (1 - math.sqrt(bE)) / 1e-3
    v["lnt.r12.ki10"] = math.sqrt(bC) * (1 - math.sqrt(bE)) / 1e-2
    for stop, key in ((200.0, "sigma200"), (40.0, "sigma40")):
        r = simulate(ctx.ssps["lnt_ex1_arm"], stop_time=stop, step_size=0.01, record=["arm.y", "ref.y"])
        v[f"lnt.r12.{key}"] = metrics.compute(r, "sigma:last-half", "ref.y", "arm.y")
    if ctx.figures is not None:
        plt = _plt()
        fig, ax = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
        ax[0].plot(paper["time"], paper["ref.y"], "k--", lw=1, label="r")
        ax[0].plot(paper["time"], paper["arm.y"], lw=1, label="y")
        ax[0].set_ylim(-20, 20)
        ax[0].legend(fontsize=7)
        ax[0].set_ylabel("rad")
        ax[1].semilogy(paper["time"], np.abs(paper["lnt.w_max"]), lw=1)
        ax[1].set_ylabel("largest |weight|")
        ax[1].set_xlabel("time (s)")
        fig.suptitle("LNT Ex. 1 with the paper's parameters (beta_C = 2.8, beta_E = 0.985, T = 1 ms): divergence;\n"
                     "the arm stops the run at |y| = 1000 rad", fontsize=9)
        fig.tight_layout()
        _save(ctx, fig, "lnt_ex1_paper.png")
    return v


# ------------------------------------------------------------------ the 200 s runs (Figs. 4, 8-16)
STOP = 200.0


def _last(r, spec, out, ref="ref.y"):
    return metrics.compute(r, f"{spec}:last-half", ref, out)


def _slope_corr(r):
    """Last half: slope of e_C(k-1) on e_E(k) (same row), and the correlation of same-sample e_C(k), e_E(k)."""
    h = len(r) // 2
    eE, eC = r["lnt.e_E"][h:], r["lnt.e_C"][h:]
    return float(eE @ eC / (eE @ eE)), float(np.corrcoef(eE[:-1], eC[1:])[0, 1])


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(ctx, fig, name, dpi=100):
    from aicosim.observing import atomic_savefig

    atomic_savefig(fig, ctx.figures / name)
    _plt().close(fig)


@experiment("lnt", "ex1", figures=("lnt_ex1.png",), numbers={
    "lnt.r13.stable_rms": ".3g", "lnt.r13.stable_max": ".3g", "lnt.r13.stable_sigma": ".2g",
    "lnt.r13.ripple": ".1f",
    "lnt.r13.tuned_rms": ".2g", "lnt.r13.tuned_max": ".3g", "lnt.r13.tuned_sigma": ".2g",
    "lnt.r14.stable_du": ".2f", "lnt.r14.tuned_du": ".2f", "lnt.r14.u_max": ".2g",
    "lnt.r15.gd_rms": ".3g", "lnt.r15.gd_u": ".0f", "lnt.r15.slow_rms": ".3g",
    "lnt.r15.ratio_gd_tuned": ".1f", "lnt.r15.ratio_gd_stable": ".1f", "lnt.r15.ratio_slow_tuned": ".1f",
    "lnt.r15.ratio_slow_stable": ".2f",
    "lnt.r7.ex1_slope": ".3f", "lnt.r7.ex1_gamma": ".3f", "lnt.r7.tuned_slope": ".2f", "lnt.r7.ex1_gap": ".0e"})
def ex1(ctx):
    """Rows 7, 13-15 (Figs. 8-10): Ex. 1, the arm, 200 s: LNT variants stable and tuned, GDNN (paper eta, slow)."""
    S = ctx.ssps
    res = {"stable": simulate(S["lnt_ex1_arm"], stop_time=STOP, variant="stable"),
           "tuned": simulate(S["lnt_ex1_arm"], stop_time=STOP, variant="tuned"),
           "gdnn": simulate(S["gdnn_ex1_arm"], stop_time=STOP),
           "gdnn_slow": simulate(S["gdnn_ex1_arm"], stop_time=STOP, variant="slow")}
    v = {}
    for k in ("stable", "tuned"):
        for mname in ("rms", "max", "sigma"):
            v[f"lnt.r13.{k}_{mname}"] = _last(res[k], mname, "arm.y")
        r = res[k]
        h = len(r) // 2
        v[f"lnt.r14.{k}_du"] = float(np.max(np.abs(r["lnt.u_C"][h:] - r["lnt.u_E"][h:])))
    v["lnt.r14.u_max"] = max(float(np.max(np.abs(res[k]["lnt.u"]))) for k in ("stable", "tuned"))
    # the stable variant's ripple: the largest line of its error's spectrum above 1 rad/s, last half
    r = res["stable"]
    h = len(r) // 2
    e = (r["ref.y"] - r["arm.y"])[h:]
    dt = float(r["time"][1] - r["time"][0])
    spec = np.abs(np.fft.rfft(e - e.mean()))
    f = np.fft.rfftfreq(len(e), dt)
    w = 2 * math.pi * f
    fast = w > 1.0                      # above the reference's lines (2 pi/100, 2 pi/20 rad/s) and their lag
    v["lnt.r13.ripple"] = float(w[fast][np.argmax(spec[fast])])
    rms = {k: _last(res[k], "rms", "arm.y") for k in res}
    v["lnt.r15.gd_rms"], v["lnt.r15.slow_rms"] = rms["gdnn"], rms["gdnn_slow"]
    v["lnt.r15.gd_u"] = float(np.max(np.abs(res["gdnn"]["gdnn.u"])))
    v["lnt.r15.ratio_gd_tuned"] = rms["gdnn"] / rms["tuned"]
    v["lnt.r15.ratio_gd_stable"] = rms["gdnn"] / rms["stable"]
    v["lnt.r15.ratio_slow_tuned"] = rms["gdnn_slow"] / rms["tuned"]
    v["lnt.r15.ratio_slow_stable"] = rms["gdnn_slow"] / rms["stable"]
    v["lnt.r7.ex1_slope"], corr = _slope_corr(res["stable"])
    v["lnt.r7.ex1_gap"] = 1.0 + corr
    v["lnt.r7.ex1_gamma"] = math.sqrt(0.995 / 2.8)
    v["lnt.r7.tuned_slope"] = _slope_corr(res["tuned"])[0]
    if ctx.figures is not None:
        _fig_ex1(ctx, res)
    return v


def _fig_ex1(ctx, res):
    plt = _plt()
    fig, ax = plt.subplots(4, 4, figsize=(18, 10))
    for j, (k, title) in enumerate([("tuned", "LNT, variant tuned (beta_C = 1e4, beta_E = 0.999)"),
                                    ("stable", "LNT, variant stable (beta_C = 2.8, beta_E = 0.995)"),
                                    ("gdnn", "GDNN, eta = 0.001 (paper)"),
                                    ("gdnn_slow", "GDNN, variant slow (eta = 0.0001)")]):
        r = res[k]
        t = r["time"]
        c = "gdnn" if k.startswith("gdnn") else "lnt"
        ax[0, j].plot(t, r["ref.y"], "k--", lw=1, label="r")
        ax[0, j].plot(t, r["arm.y"], lw=0.9, label="y")
        ax[0, j].set_title(title, fontsize=9)
        ax[0, j].legend(fontsize=7)
        ax[1, j].plot(t, r["ref.y"] - r["arm.y"], lw=0.8, color="tab:red")
        ax[1, j].set_ylabel("e = r - y (rad)")
        if c == "lnt":
            ax[2, j].plot(t, r["lnt.u_C"], lw=0.9, label="u_C (NNC)")
            ax[2, j].plot(t, r["lnt.u_E"], "--", lw=0.9, label="u_E (NNE)")
            ax[3, j].plot(r["lnt.e_E"], r["lnt.e_C"], ".", ms=0.8)
            ax[3, j].set_xlabel("e_E")
            ax[3, j].set_ylabel("e_C")
            ax[3, j].set_title("Fig. 10(c): slope -1/sqrt(beta_C); paper gamma = sqrt(beta_E/beta_C)", fontsize=8)
        else:
            ax[2, j].plot(t, r["gdnn.u"], lw=0.9, label="u")
            ax[3, j].plot(t, r["gdnn.w_max"], lw=0.9)
            ax[3, j].set_ylabel("largest |weight|")
        ax[2, j].set_ylabel("torque (N m)")
        ax[2, j].legend(fontsize=7)
    fig.suptitle("LNT Figs. 8-10 from our FMUs: Ex. 1, single-link arm", fontsize=10)
    fig.tight_layout()
    _save(ctx, fig, "lnt_ex1.png")


@experiment("lnt", "ex2", figures=("lnt_ex2.png", "lnt_fig12_map_step.png"), numbers={
    "lnt.r16.rms_y": ".3g", "lnt.r16.noise_std": ".3g", "lnt.r16.max_y": ".3g",
    "lnt.r16.rms_rho": ".3g", "lnt.r16.max_rho": ".2g", "lnt.r16.sigma_rho": ".2g",
    "lnt.r17.rms_y": ".2g", "lnt.r17.rms_rho": ".2g", "lnt.r17.max_rho": ".2g",
    "lnt.r17.ratio_y": ".1f", "lnt.r17.ratio_rho": ".1f",
    "lnt.r18.du": ".2g", "lnt.r18.u_max": ".2g", "lnt.r18.sqrt_beta": ".3g",
    "lnt.r7.ex2_slope": ".2f", "lnt.r7.ex2_gamma": ".3g", "lnt.r7.ex2_corr": ".3f"})
def ex2(ctx):
    """Rows 7, 16-18 (Figs. 12-16): Ex. 2, the noisy map eq. (21), paper parameters, 200 s, LNT and GDNN."""
    S = ctx.ssps
    res = {"lnt": simulate(S["lnt_ex2_map"], stop_time=STOP), "gdnn": simulate(S["gdnn_ex2_map"], stop_time=STOP)}
    a, g = res["lnt"], res["gdnn"]
    v = {"lnt.r16.rms_y": _last(a, "rms", "plant.y"), "lnt.r16.max_y": _last(a, "max", "plant.y"),
         "lnt.r16.noise_std": float(np.std(a["plant.y"] - a["plant.rho"])),
         "lnt.r16.rms_rho": _last(a, "rms", "plant.rho"), "lnt.r16.max_rho": _last(a, "max", "plant.rho"),
         "lnt.r16.sigma_rho": _last(a, "sigma", "plant.rho"),
         "lnt.r17.rms_y": _last(g, "rms", "plant.y"), "lnt.r17.rms_rho": _last(g, "rms", "plant.rho"),
         "lnt.r17.max_rho": _last(g, "max", "plant.rho")}
    v["lnt.r17.ratio_y"] = v["lnt.r17.rms_y"] / v["lnt.r16.rms_y"]
    v["lnt.r17.ratio_rho"] = v["lnt.r17.rms_rho"] / v["lnt.r16.rms_rho"]
    h = len(a) // 2
    v["lnt.r18.du"] = float(np.max(np.abs(a["lnt.u_C"][h:] - a["lnt.u_E"][h:])))
    v["lnt.r18.u_max"] = float(np.max(np.abs(a["lnt.u"][h:])))
    v["lnt.r18.sqrt_beta"] = math.sqrt(0.00016)
    v["lnt.r7.ex2_slope"], v["lnt.r7.ex2_corr"] = _slope_corr(a)
    v["lnt.r7.ex2_gamma"] = math.sqrt(0.75 / 0.00016)
    if ctx.figures is not None:
        _fig_ex2(ctx, res)
    return v


def _fig_ex2(ctx, res):
    plt = _plt()
    mp = _open_loop(ctx, "map_step", [_step(), Comp("plant", "NoisyNonlinearMap", ["u"], ["y", "rho"], {"noise": 0.0})],
                    [("u.y", "plant.u")], stop=0.03, step=1e-3)
    r = res["lnt"]
    h = len(r) // 2
    fig, fax = plt.subplots(1, 2, figsize=(10, 3.4))
    fax[0].plot(mp["time"] * 1e3, mp["plant.rho"], "o-", ms=3)
    fax[0].axhline(mp["plant.rho"][-1], color="gray", lw=0.6)
    fax[0].set_xlabel("time (ms)")
    fax[0].set_title(f"Fig. 12: unit step of eq. (21), DC gain {mp['plant.rho'][-1]:.4f}", fontsize=9)
    fax[1].plot(r["lnt.u"], r["plant.y"], ".", ms=0.5)
    fax[1].set_xlabel("u")
    fax[1].set_ylabel("y")
    same = np.mean(np.sign(r["lnt.u"][h:]) == np.sign(r["plant.rho"][h:]))
    fax[1].set_title(f"Fig. 13: u against y in the LNT loop (same sign in {100 * same:.1f} % of the last half)",
                     fontsize=9)
    fig.tight_layout()
    _save(ctx, fig, "lnt_fig12_map_step.png")
    fig, ax = plt.subplots(4, 2, figsize=(12, 10))
    for j, k in enumerate(("lnt", "gdnn")):
        r = res[k]
        t = r["time"]
        ax[0, j].plot(t, r["plant.y"], lw=0.5, color="tab:blue", label="y (noisy)")
        ax[0, j].plot(t, r["plant.rho"], lw=0.8, color="tab:orange", label="rho (noise-free)")
        ax[0, j].plot(t, r["ref.y"], "k--", lw=1, label="r")
        ax[0, j].set_ylim(-3, 3)
        ax[0, j].legend(fontsize=7)
        ax[0, j].set_title("LNT (beta_C = 0.00016, beta_E = 0.75)" if k == "lnt" else "GDNN (eta = 0.0001)",
                           fontsize=9)
        ax[1, j].plot(t, r["ref.y"] - r["plant.y"], lw=0.5, color="tab:red", label="r - y")
        ax[1, j].plot(t, r["ref.y"] - r["plant.rho"], lw=0.8, color="k", label="r - rho")
        ax[1, j].set_ylim(-0.6, 0.6)
        ax[1, j].legend(fontsize=7)
        if k == "lnt":
            ax[2, j].plot(t, r["lnt.u_C"], lw=0.8, label="u_C (NNC)")
            ax[2, j].plot(t, r["lnt.u_E"], "--", lw=0.8, label="u_E (NNE)")
            ax[2, j].set_ylim(-0.5, 0.5)
            ax[3, j].plot(r["lnt.e_E"][h:], r["lnt.e_C"][h:], ".", ms=0.8)
            ax[3, j].set_xlabel("e_E")
            ax[3, j].set_ylabel("e_C")
            ax[3, j].set_title("Fig. 16(c), last half: same row = e_C(k-1), e_E(k)", fontsize=8)
        else:
            ax[2, j].plot(t, r["gdnn.u"], lw=0.8, label="u")
            ax[3, j].plot(t, r["gdnn.w_max"], lw=0.9)
            ax[3, j].set_ylabel("largest |weight|")
        ax[2, j].legend(fontsize=7)
    fig.suptitle("LNT Figs. 14-16 from our FMUs: Ex. 2, noisy nonlinear plant", fontsize=10)
    fig.tight_layout()
    _save(ctx, fig, "lnt_ex2.png")


@experiment("lnt", "rem42", figures=("lnt_rem42.png",), numbers={
    "lnt.r19.du": "~.0e", "lnt.r19.tv_lnt": ".3g", "lnt.r19.tv_laf": ".3g", "lnt.r19.e_lnt": ".3g",
    "lnt.r19.e_laf": ".3g", "lnt.r19.rms": ".2g", "lnt.r19.sigma": ".2g", "lnt.r19.rms_laf": ".2g",
    "lnt.r19.sigma_laf": ".2g",
    "lnt.r7.rem_slope": ".3f", "lnt.r7.rem_gamma": ".3f", "lnt.r7.rem_gap": ".0e"})
def rem42(ctx):
    """Rows 7, 19 (Fig. 4, Remark 4.2, eq. (18)): LNT against the linear adaptive filter of eqs. (9), (11), 200 s."""
    from aicosim.controllers.lnt import LNT

    S = ctx.ssps
    uC0, uE0 = LNT(beta_C=0.65, beta_E=0.985, seed=1).initial_outputs
    a = simulate(S["lnt_rem42_linear"], stop_time=STOP)
    c = simulate(S["laf_rem42_linear"], stop_time=STOP)
    d = simulate(S["laf_rem42_linear"], stop_time=STOP, overrides=[f"laf.u_C0={uC0!r}", f"laf.u_E0={uE0!r}"])
    first = a["time"] <= 20.0
    tv = lambda u: float(np.sum(np.abs(np.diff(u[first]))))      # noqa: E731
    v = {"lnt.r19.du": float(np.max(np.abs(a["lnt.u"] - d["laf.u"]))),
         "lnt.r19.tv_lnt": tv(a["lnt.u"]), "lnt.r19.tv_laf": tv(c["laf.u"]),
         "lnt.r19.e_lnt": float(np.max(np.abs((a["ref.y"] - a["plant.y"])[first]))),
         "lnt.r19.e_laf": float(np.max(np.abs((c["ref.y"] - c["plant.y"])[first]))),
         "lnt.r19.rms": _last(a, "rms", "plant.y"), "lnt.r19.sigma": _last(a, "sigma", "plant.y"),
         "lnt.r19.rms_laf": _last(c, "rms", "plant.y"), "lnt.r19.sigma_laf": _last(c, "sigma", "plant.y")}
    v["lnt.r7.rem_slope"], corr = _slope_corr(a)
    v["lnt.r7.rem_gap"] = 1.0 + corr
    v["lnt.r7.rem_gamma"] = math.sqrt(0.985 / 0.65)
    if ctx.figures is not None:
        plt = _plt()
        fig, ax = plt.subplots(2, 2, figsize=(12, 6), sharex=True)
        for j, (r, c_, title) in enumerate([(a, "lnt", "(a) LNT controller"),
                                            (c, "laf", "(b) controller built with eqs. (9) and (11)")]):
            ax[0, j].plot(r["time"], r["ref.y"], "k--", lw=1, label="r")
            ax[0, j].plot(r["time"], r["plant.y"], lw=0.9, label="y")
            ax[0, j].set_title(title, fontsize=9)
            ax[0, j].legend(fontsize=7)
            ax[1, j].plot(r["time"], r[f"{c_}.u"], lw=0.9, color="tab:green")
            ax[1, j].set_ylabel("u")
            ax[1, j].set_xlabel("time (s)")
        fig.suptitle("LNT Fig. 4 from our FMUs: eq. (18); the two controllers differ only by their initial outputs",
                     fontsize=10)
        fig.tight_layout()
        _save(ctx, fig, "lnt_rem42.png")
    return v


def _initial_outputs(seed, x, alpha=1.0, m=4, n=4, w=1.0):
    """u_C(-1), u_E(-1) from the documented draw order (NNC w1, w2, then NNE w1, w2), independently."""
    rng = np.random.default_rng(seed)
    outs = []
    for _ in range(2):
        w1 = rng.uniform(-w, w, (n, m))
        w2 = rng.uniform(-w, w, n)
        outs.append(float(w2 @ np.tanh(alpha * w1 @ np.full(m, x))))
    return outs


FIG11_X = (0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0)


@experiment("lnt", "fig11", figures=("lnt_fig11_sigma_x.png",), numbers={
    "lnt.r11.sigma_lo": ".3g", "lnt.r11.sigma_hi": ".3g", "lnt.r11.half": ".5g", "lnt.r11.half_spread": "~.0e",
    "lnt.r10.closed_form": "~.0e"})
def fig11(ctx):
    """Rows 10, 11 (Fig. 11): sigma = max|e| / max|r| over x from 0.01 to 10, Ex. 1 variant tuned, 200 s.

    Each run is also compared with the closed form of eqs. (9), (11) (ordering 0) started from the
    random networks' initial outputs at k = -1, the only place x enters.
    """
    cC, cE = math.sqrt(1e4), math.sqrt(0.999)
    s_all, s_half, worst = [], [], 0.0
    for x in FIG11_X:
        r = simulate(ctx.ssps["lnt_ex1_arm"], stop_time=STOP, variant="tuned", overrides=[f"lnt.x={x}"],
                     record=["ref.y", "arm.y", "lnt.u", "lnt.e_C"])
        s_all.append(metrics.compute(r, "sigma", "ref.y", "arm.y"))
        s_half.append(_last(r, "sigma", "arm.y"))
        uC, uE = _initial_outputs(1, x)
        eC = r["lnt.e_C"]
        eE = uE - uC
        ref = np.empty(len(r))
        for j in range(len(r)):                          # eqs. (9), (11), ordering 0
            uE = cE * eE + uC
            uC = cC * (eC[j] if j else 0.0) + uE
            eE = uE - uC
            ref[j] = uC
        worst = max(worst, float(np.max(np.abs(r["lnt.u"] - ref)) / np.max(np.abs(ref))))
    v = {"lnt.r11.sigma_lo": s_all[0], "lnt.r11.sigma_hi": s_all[-1], "lnt.r11.half": float(np.mean(s_half)),
         "lnt.r11.half_spread": float(np.ptp(s_half)), "lnt.r10.closed_form": worst}
    if ctx.figures is not None:
        plt = _plt()
        fig, ax = plt.subplots(figsize=(6, 3.6))
        ax.semilogx(FIG11_X, s_all, "o-", label="whole run")
        ax.semilogx(FIG11_X, s_half, "s-", label="last half")
        ax.set_xlabel("excitation x")
        ax.set_ylabel("sigma = max|e| / max|r|")
        ax.legend(fontsize=8)
        ax.set_title("LNT Fig. 11 from our FMUs (Ex. 1, variant tuned): x acts only through\n"
                     "the initial network outputs", fontsize=9)
        fig.tight_layout()
        _save(ctx, fig, "lnt_fig11_sigma_x.png")
    return v


@experiment("lnt", "identities", fast=True, numbers={
    "lnt.r5.lemma_E": "~.1e", "lnt.r5.lemma_C": "~.1e", "lnt.r5.lyapunov": "~.0e", "lnt.r6.ratio": "+.3f",
    "lnt.r8.drift": "~.0e", "lnt.r20.alpha": "~.0e"})
def identities(ctx):
    """Rows 5, 6, 8, 20 (Lemma 1, Theorem 1, findings 1 and 3) on the running FMUs and the standalone network.

    Lemma 1 / eqs. (8), (9), (11): u_E(k) = delta_E(k), u_C(k) = delta_C(k); Theorem 1 / eq. (7):
    V(k) = beta V(k-1) for the network whose error is its own (ordering 1, the NNE).
    """
    from aicosim.controllers.lnt import LyapunovNetwork
    from aicosim.core import Core

    v = {}
    r = simulate(ctx.ssps["lnt_ex2_map"], stop_time=10.0, record=["lnt.*"])
    cC, cE = math.sqrt(0.00016), math.sqrt(0.75)
    uC, uE, eC, eE = r["lnt.u_C"], r["lnt.u_E"], r["lnt.e_C"], r["lnt.e_E"]
    v["lnt.r5.lemma_E"] = float(np.max(np.abs(uE[1:] - (cE * eE[:-1] + uC[:-1]))))
    v["lnt.r5.lemma_C"] = float(np.max(np.abs(uC[1:] - (cC * eC[1:] + uE[1:]))))
    drift = float(np.max(r["lnt.s_drift"]))
    r = simulate(ctx.ssps["lnt_ex2_map"], stop_time=1.0, overrides=["lnt.ordering=1"], record=["lnt.*"])
    e = r["lnt.e_E"]
    live = np.abs(e[:-1]) > 1e-6 * max(1.0, np.max(np.abs(r["lnt.u"])))
    V = e ** 2
    v["lnt.r5.lyapunov"] = float(np.max(np.abs(V[1:][live] / (0.75 * V[:-1][live]) - 1.0)))
    r = simulate(ctx.ssps["lnt_ex1_arm"], stop_time=2.0, record=["lnt.*"])
    uC, uE, eC = r["lnt.u_C"], r["lnt.u_E"], r["lnt.e_C"]
    dV = (uC[1:] - uE[1:]) ** 2 - eC[1:] ** 2
    nz = eC[1:] ** 2 > 1e-20
    ratio = dV[nz] / eC[1:][nz] ** 2
    if np.ptp(ratio) > 1e-6:
        raise RuntimeError(f"dV / e_C(k-1)^2 is not constant: {ratio.min()} .. {ratio.max()}")
    v["lnt.r6.ratio"] = float(np.mean(ratio))
    for loop, variant in (("lnt_ex1_arm", "tuned"), ("lnt_rem42_linear", None)):
        r = simulate(ctx.ssps[loop], stop_time=10.0, variant=variant, record=["lnt.s_drift"])
        drift = max(drift, float(np.max(r["lnt.s_drift"])))
    v["lnt.r8.drift"] = drift
    deltas = np.random.default_rng(2).normal(0, 1.0, 300)
    outs = []
    for alpha in (0.1, 1.0, 5.0):
        net = LyapunovNetwork(4, 4, alpha, 0.5, 1.0, np.random.default_rng(1), Core(), "NN")
        outs.append([net.update(float(d)) for d in deltas])
    outs = np.array(outs)
    v["lnt.r20.alpha"] = float(np.max(np.abs(outs - outs[1])))
    return v
