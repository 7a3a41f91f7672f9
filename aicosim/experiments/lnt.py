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
    "lnt.r9.core0": ".1e", "lnt.r9.core1": ".1e", "lnt.r9.core2": ".1e", "lnt.r9.samples": "d",
    "lnt.r9.loop_du": ".1e", "lnt.r9.loop_stop": ".0f"})
def closed_form(ctx):
    """Row 9 (finding 2): the two networks equal the closed form of eqs. (9), (11).

    Core: LNT (beta_C 2.8, beta_E 0.985, seed 4) against the recursion of eqs. (9), (11) on 3000 random
    errors, every ordering: max relative difference.  Loop: LNTController against
    LinearAdaptiveFilterController started from the same outputs on Remark 4.2's plant, 40 s.
    """
    from controllers.lnt import LNT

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


@experiment("lnt", "diverge", numbers={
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
                     record=["arm.y"])
            raise RuntimeError(f"lnt_ex1_arm ordering {ordering} did not diverge in 30 s")
        except SimulationError as e:
            if e.component != "arm":
                raise
            v[f"lnt.r12.t{ordering}"] = float(e.time)
            if ordering == 0:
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
    return v
