"""Ali et al. 2010 (U-model LFFC): experiments behind docs/reproduction.md, section U-model LFFC.

So far the side studies the section quotes in its text (Newton-Raphson from a single start, the
weight seeds, stiffer strings, ``ff_from_reference = false``), the table rows they refer to
("Newton-Raphson", "LFFC better than the feedback alone") and the robot rows (Figs. 9-13, Sec. 5.4).
The other rows and the figures still come from examples/lffc_figures.py.
"""
from __future__ import annotations

import numpy as np

from aicosim.metrics import compute
from aicosim.reproducing import experiment
from aicosim.stepping import simulate


def _hx_mse(r, window="all"):
    return [compute(r, f"mse:{window}", f"ref.r[{i}]", f"plant.y_true[{i}]") for i in (1, 2)]


def _robot_mse(r, window="all"):
    return [compute(r, f"mse:{window}", f"kin.theta_d[{i}]", f"arm.theta[{i}]") for i in (1, 2)]


@experiment("lffc", "newton_single_start", fast=True, numbers={
    "lffc.nr.single_fail": ".0f", "lffc.nr.single_n": "d", "lffc.nr.lattice_fail": "d", "lffc.nr.residual": "~.0e",
    "lffc.nr.solved1": "d", "lffc.nr.solved2": "d", "lffc.nr.solved3": "d", "lffc.nr.cases1": "d",
    "lffc.nr.cases2": "d", "lffc.nr.cases3": "d", "lffc.nr.iter1": ".0f", "lffc.nr.iter2": ".0f", "lffc.nr.iter3": ".0f"})
def newton_single_start(ctx):
    """Newton-Raphson (eqs. 10-16) on random 2x2 U-models (M = 3) with a solution in range: how often a single
    random start fails without the restart lattice, and with it (same models, same starts)."""
    from aicosim.controllers.lffc_umodel import NewtonRaphsonInverse, RBFNetwork, UModel

    p, n = 2, 2000
    rng = np.random.default_rng(2010)
    lo, hi = -np.ones(p), np.ones(p)
    single = lattice = 0
    for _ in range(n):
        A = rng.normal(size=(3, p, p))
        m = UModel(p, 3, RBFNetwork(np.zeros((2, p)), 1.0), p, False, np.zeros((p, 2)), np.zeros((p, p)), A)
        x = rng.normal(size=p)
        U_star = rng.uniform(lo, hi)
        R = m.a0(x) + sum(A[j] @ (U_star ** (j + 1)) for j in range(3))
        start = rng.uniform(lo, hi)
        ok = NewtonRaphsonInverse(lo, hi, tol=1e-10, max_iter=400, remedy="pinv", restarts=False).solve(m, x, R, start)[1]
        single += not ok
        ok = NewtonRaphsonInverse(lo, hi, tol=1e-10, max_iter=400, remedy="pinv", grid=5).solve(m, x, R, start)[1]
        lattice += not ok
    v = {"lffc.nr.single_fail": 100.0 * single / n, "lffc.nr.single_n": n, "lffc.nr.lattice_fail": lattice}
    # with the lattice, from a random start, p = 1, 2, 3 (as test_newton_raphson_solves_whenever_a_solution_...)
    worst = 0.0
    for p in (1, 2, 3):
        rng = np.random.default_rng(100 + p)
        n, iters, fails = 150 if p < 3 else 60, [], 0
        lo, hi = -np.ones(p), np.ones(p)
        for _ in range(n):
            A = rng.normal(size=(3, p, p))
            m = UModel(p, 3, RBFNetwork(np.zeros((2, p)), 1.0), p, False, np.zeros((p, 2)), np.zeros((p, p)), A)
            x = rng.normal(size=p)
            a0 = m.a0(x)
            U_star = rng.uniform(lo, hi)
            R = a0 + sum(A[j] @ (U_star ** (j + 1)) for j in range(3))
            inv = NewtonRaphsonInverse(lo, hi, tol=1e-10, max_iter=400, remedy="pinv", grid=5)
            U, ok, it, _ = inv.solve(m, x, R, rng.uniform(lo, hi))
            fails += not ok
            worst = max(worst, float(np.max(np.abs(a0 + sum(A[j] @ (U ** (j + 1)) for j in range(3)) - R))))
            iters.append(it)
        v[f"lffc.nr.solved{p}"] = n - fails
        v[f"lffc.nr.cases{p}"] = n
        v[f"lffc.nr.iter{p}"] = float(np.mean(iters))
    v["lffc.nr.residual"] = worst
    return v


HX_SEED_STOP = 120.0


@experiment("lffc", "seeds", numbers={
    "lffc.seeds.const_lo": ".1f", "lffc.seeds.const_hi": ".1f", "lffc.seeds.adapt_lo": "~.1f",
    "lffc.seeds.adapt_hi": ".1f", "lffc.seeds.pi": ".2f", "lffc.seeds.robot_lo": "~.3f",
    "lffc.seeds.robot_hi": "~.3f", "lffc.seeds.robot_pid": ".4f"})
def seeds(ctx):
    """The findings over the LFFC's initial-weight seeds ``lffc.seed`` = 1, 2, 3: heat-exchanger MSE of y1 over
    120 s (constant and adaptive rate; the PI alone for scale) and the robot's LFFC + PID under load (MSE of
    both joints, 60 s; the PID alone for scale)."""
    S = ctx.ssps
    const, adapt, robot = [], [], []
    for seed in (1, 2, 3):
        const.append(_hx_mse(simulate(S["lffc_heatex_const"], stop_time=HX_SEED_STOP, overrides=[f"lffc.seed={seed}"]))[0])
        adapt.append(_hx_mse(simulate(S["lffc_heatex_adaptive"], stop_time=HX_SEED_STOP, overrides=[f"lffc.seed={seed}"]))[0])
        robot.append(sum(_robot_mse(simulate(S["robot_lffc_load"], overrides=[f"lffc.seed={seed}"]))))
    return {"lffc.seeds.const_lo": min(const), "lffc.seeds.const_hi": max(const),
            "lffc.seeds.adapt_lo": min(adapt), "lffc.seeds.adapt_hi": max(adapt),
            "lffc.seeds.pi": _hx_mse(simulate(S["lffc_heatex_pi"], stop_time=HX_SEED_STOP))[0],
            "lffc.seeds.robot_lo": min(robot), "lffc.seeds.robot_hi": max(robot),
            "lffc.seeds.robot_pid": sum(_robot_mse(simulate(S["robot_pid_load"])))}


STIFF = ["arm.k[1]=0.33", "arm.k[2]=0.132", "arm.k3[1]=0.066", "arm.k3[2]=0.0264"]


@experiment("lffc", "stiff_strings", numbers={"lffc.stiff.pid": ".3f", "lffc.stiff.lffc": "~.3f"})
def stiff_strings(ctx):
    """Strings three times stiffer (k and k3 of both joints x 3): joint-2 MSE over 20-60 s, PID and LFFC + PID."""
    out = {}
    for key, loop in (("pid", "robot_pid_load"), ("lffc", "robot_lffc_load")):
        out[f"lffc.stiff.{key}"] = _robot_mse(simulate(ctx.ssps[loop], overrides=STIFF), "20-60")[1]
    return out


HX = ("pi", "const", "adaptive", "oracle")


@experiment("lffc", "ff_reference", figures=tuple(f"lffc_heatex_{k}.png" for k in HX) + (
        "lffc_heatex_learning.png", "lffc_heatex_tracking.png"), numbers={
    "lffc.t7.pi1": ".1f", "lffc.t7.pi2": ".1f", "lffc.t7.const1": ".1f", "lffc.t7.const2": ".1f",
    "lffc.t7.adapt1": ".1f", "lffc.t7.adapt2": ".1f", "lffc.ffref.diff": ".0f",
    "lffc.orc.y1": ".2f", "lffc.orc.y2": ".2f", "lffc.orc.r1": ".1f", "lffc.orc.r2": ".1f"})
def ff_reference(ctx):
    """The heat-exchanger MSEs (y1, y2; the loops' 300 s) of the PI alone, the online LFFC (constant and
    adaptive rate) and the same control law with the true plant as its frozen U-model (``lffc_heatex_oracle``,
    and its ratio to the PI's), and the largest relative change of the LFFC's when A0 in the inverse is
    evaluated on the measured outputs (``lffc.ff_from_reference = false``) instead of the desired ones."""
    S = ctx.ssps
    v = {}
    res = {k: simulate(S[f"lffc_heatex_{k}"]) for k in HX}
    pi = _hx_mse(res["pi"])
    v["lffc.t7.pi1"], v["lffc.t7.pi2"] = pi
    worst = 0.0
    for key, loop in (("const", "const"), ("adapt", "adaptive")):
        a = _hx_mse(res[loop])
        b = _hx_mse(simulate(S[f"lffc_heatex_{loop}"], overrides=["lffc.ff_from_reference=false"]))
        v[f"lffc.t7.{key}1"], v[f"lffc.t7.{key}2"] = a
        worst = max(worst, *(abs(y / x - 1.0) for x, y in zip(a, b)))
    v["lffc.ffref.diff"] = 100.0 * worst
    orc = _hx_mse(res["oracle"])
    v["lffc.orc.y1"], v["lffc.orc.y2"] = orc
    v["lffc.orc.r1"], v["lffc.orc.r2"] = (p / o for p, o in zip(pi, orc))
    if ctx.figures is not None:
        _fig_heatex(ctx, res)
    return v


def _loop_plot(ctx, loop, r, name):
    from aicosim.building import project_root
    from aicosim.plotting import plot_result, read_plot_spec

    plot_result(r, ctx.figures / name, read_plot_spec(project_root() / "ssp" / loop / "SystemStructure.ssd"))


def _windows(r, ref, out, width):
    """MSE (sum over both channels) in consecutive windows of ``width`` seconds: window centres, values."""
    t = r["time"]
    edges = np.arange(0.0, t[-1] + 1e-9, width)
    mids, vals = [], []
    for a, b in zip(edges[:-1], edges[1:]):
        m = (t > a + 1e-9) & (t <= b + 1e-9)
        e = sum((r[f"{ref}[{i}]"][m] - r[f"{out}[{i}]"][m]) ** 2 for i in (1, 2))
        mids.append(0.5 * (a + b))
        vals.append(float(np.mean(e)))
    return np.array(mids), np.array(vals)


def _fig_heatex(ctx, res):
    from aicosim.experiments.lnt import _plt, _save

    for k, r in res.items():
        _loop_plot(ctx, f"lffc_heatex_{k}", r, f"lffc_heatex_{k}.png")
    plt = _plt()
    fig, ax = plt.subplots(figsize=(9, 4.2))
    for k, lab in zip(HX, ["PI alone", "LFFC, mu = 0.05 (Fig. 4)", "LFFC, adaptive mu (Fig. 5)",
                           "well-identified model"]):
        t, w = _windows(res[k], "ref.r", "plant.y_true", 15.0)
        ax.semilogy(t, w, "o-", ms=3, label=lab)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("MSE y1 + y2 over 15 s windows")
    ax.set_title("A10 heat exchanger: tracking error over the run (20 dB noise, error of the noise-free output)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    _save(ctx, fig, "lffc_heatex_learning.png")
    fig, axes = plt.subplots(4, 2, figsize=(11, 9), sharey="row")
    for row, (k, ch) in enumerate([("const", 1), ("const", 2), ("adaptive", 1), ("adaptive", 2)]):
        r = res[k]
        t = r["time"]
        for col, (a, b) in enumerate([(0.0, 30.0), (t[-1] - 30.0, t[-1])]):
            ax = axes[row, col]
            m = (t >= a) & (t <= b)
            ax.plot(t[m], r[f"plant.y[{ch}]"][m], color="0.75", lw=0.6, label="measured (20 dB)")
            ax.plot(t[m], r[f"plant.y_true[{ch}]"][m], "C0", lw=0.9, label="output")
            ax.plot(t[m], r[f"ref.r[{ch}]"][m], "k--", lw=1.0, label="reference")
            ax.set_ylim(-15, 55 if ch == 1 else 40)
            if col == 0:
                ax.set_ylabel(f"{'Fig. 4 const' if k == 'const' else 'Fig. 5 adaptive'}\ny{ch}")
            if row == 3:
                ax.set_xlabel("time (s)")
    axes[0, 0].legend(fontsize=7, loc="upper right")
    fig.suptitle("A10 Figs. 4-5 with our FMUs: heat exchanger with the LFFC, first and last 30 s of 300 s")
    fig.tight_layout()
    _save(ctx, fig, "lffc_heatex_tracking.png")


ROBOT = ("pid_noload", "pid_load", "lffc_noload", "lffc_load", "npid_load", "apd_load", "aic_load", "uimc_load")


@experiment("lffc", "robot", figures=tuple(f"lffc_robot_{k}.png" for k in ROBOT) + (
        "lffc_robot_load.png", "lffc_fig13.png"), numbers={
    "lffc.f9.j1": ".4f", "lffc.f9.j2": ".4f", "lffc.f10.j1": "~.4f", "lffc.f10.j2": "~.4f",
    "lffc.f11.load1": ".4f", "lffc.f11.load2": ".4f", "lffc.f11.noload1": ".4f", "lffc.f11.noload2": ".4f",
    "lffc.f11.rise1": ".0f", "lffc.f11.rise2": ".0f",
    "lffc.f12.load1": "~.4f", "lffc.f12.load2": "~.4f", "lffc.f12.noload1": "~.4f", "lffc.f12.noload2": "~.4f",
    "lffc.f13.apd": ".2g", "lffc.f13.pid": ".2g", "lffc.f13.npid": ".2g", "lffc.f13.lffc": "~.2g",
    "lffc.f13.aic": "~.2g", "lffc.f13.uimc": "~.3g"})
def robot(ctx):
    """Figs. 9-13 (Sec. 5.2-5.4): the two-link robot, 60 s, every scheme: MSE of r - theta per joint (whole run
    at no load; 20-60 s with and without the strings, attached at 20 s) and Fig. 13's sum over both joints."""
    res = {k: simulate(ctx.ssps[f"robot_{k}"]) for k in ROBOT}
    v = {}
    v["lffc.f9.j1"], v["lffc.f9.j2"] = _robot_mse(res["pid_noload"])
    v["lffc.f10.j1"], v["lffc.f10.j2"] = _robot_mse(res["lffc_noload"])
    for fig, ctrl in (("f11", "pid"), ("f12", "lffc")):
        load, noload = _robot_mse(res[f"{ctrl}_load"], "20-60"), _robot_mse(res[f"{ctrl}_noload"], "20-60")
        v[f"lffc.{fig}.load1"], v[f"lffc.{fig}.load2"] = load
        v[f"lffc.{fig}.noload1"], v[f"lffc.{fig}.noload2"] = noload
        if fig == "f11":
            v["lffc.f11.rise1"], v["lffc.f11.rise2"] = (100.0 * (a / b - 1.0) for a, b in zip(load, noload))
    for key in ("apd", "pid", "npid", "lffc", "aic", "uimc"):
        v[f"lffc.f13.{key}"] = sum(_robot_mse(res[f"{key}_load"]))
    if ctx.figures is not None:
        _fig_robot(ctx, res)
    return v


FIG13 = {"pid_load": "PID", "npid_load": "nonlinear\nPID", "apd_load": "adaptive PD",
         "aic_load": "adaptive\ninverse control", "uimc_load": "U-model IMC", "lffc_load": "U-model LFFC\n+ PID"}


def _fig_robot(ctx, res):
    from aicosim.experiments.lnt import _plt, _save

    for k, r in res.items():
        _loop_plot(ctx, f"robot_{k}", r, f"lffc_robot_{k}.png")
    plt = _plt()
    fig, ax = plt.subplots(figsize=(9, 4.2))
    for k, style in zip(ROBOT[:4], ["C0-", "C0--", "C1-", "C1--"]):
        t, w = _windows(res[k], "kin.theta_d", "arm.theta", 3.0)
        ax.semilogy(t, w, style, marker="o", ms=3, label=k)
    ax.axvline(20.0, color="gray", lw=0.8)
    ax.text(20.3, ax.get_ylim()[1] * 0.5, "strings attached (load loops)", fontsize=8, color="gray")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("MSE joint 1 + 2 per 3 s hold (rad^2)")
    ax.set_title("A10 2-link robot: PID and LFFC + PID, no load and varying load")
    ax.legend(fontsize=8)
    fig.tight_layout()
    _save(ctx, fig, "lffc_robot_load.png")
    vals = [sum(_robot_mse(res[k])) for k in FIG13]
    fig, ax = plt.subplots(figsize=(8, 4.2))
    bars = ax.bar(range(len(vals)), vals, color=["C0", "C2", "C4", "C5", "C3", "C1"])
    ax.set_yscale("log")
    ax.set_xticks(range(len(vals)))
    ax.set_xticklabels(list(FIG13.values()), fontsize=8)
    for b, x in zip(bars, vals):
        ax.text(b.get_x() + b.get_width() / 2, x * 1.1, f"{x:.4f}", ha="center", fontsize=8)
    ax.set_ylabel("MSE (rad^2), joints 1 + 2, 60 s")
    ax.set_title("A10 Fig. 13 with our FMUs: MSE under varying load (strings from 20 s)")
    fig.tight_layout()
    _save(ctx, fig, "lffc_fig13.png")



@experiment("lffc", "heatex", numbers={
    "lffc.eq38.ratio": ".2f", "lffc.eq38.mu_lo": ".3f", "lffc.eq38.mu_hi": ".0f",
    "lffc.n35.adapt": ".2f", "lffc.n35.const": ".1f", "lffc.n35.dy": ".0f",
    "lffc.f4.first": ".0f", "lffc.f4.last": ".1f", "lffc.f5.first": ".0f", "lffc.f5.last": ".1f", "lffc.f5.below": ".0f",
    "lffc.orc.nf1": ".2f", "lffc.orc.nf2": ".2f", "lffc.orc.pinf1": ".2f", "lffc.orc.pinf2": ".2f",
    "lffc.orc.nfr1": ".1f", "lffc.orc.nfr2": ".1f",
    "lffc.hx.pole1": ".2f", "lffc.hx.pole2": ".2f"})
def heatex(ctx):
    """The heat-exchanger rows (Sec. 4, Figs. 4-5, eqs. 35 and 38), 120 s runs (the tests' length) unless said.

    eq. (38): mu(t) against its bound 2/|y'| on every sample of the adaptive run (largest ratio), and the range of
    mu(t).  eq. (35): (N) = max |1 - mu |y'|| over the run, adaptive and constant rate; the largest |y'| of the
    constant-rate run.  Figs. 4-5: MSE (y1 + y2) over the first 30 s and the last 60 s.  The same control law with
    the true plant as its frozen U-model (``lffc_heatex_oracle``) without measurement noise, against the PI
    (MSE and ratio; the 300 s runs with noise are :func:`ff_reference`'s).  The plant's poles (eqs. 40-41).
    """
    from aicosim.plants.lffc_heatex import A_COEF

    S = ctx.ssps
    res = {k: simulate(S[f"lffc_heatex_{k}"], stop_time=HX_SEED_STOP) for k in HX}
    a, c = res["adaptive"], res["const"]
    mu, bound = a["lffc.mu_t"][2:], a["lffc.mu_bound"][2:]
    if not np.all(mu < bound):
        raise RuntimeError("eq. (38) violated on the adaptive run")
    v = {"lffc.eq38.ratio": float(np.max(mu / bound)), "lffc.eq38.mu_lo": float(mu.min()),
         "lffc.eq38.mu_hi": float(mu.max()),
         "lffc.n35.adapt": float(a["lffc.loop_gain"][2:].max()), "lffc.n35.const": float(c["lffc.loop_gain"][2:].max()),
         "lffc.n35.dy": float(c["lffc.dy"][2:].max())}
    for fig, k in (("f4", "const"), ("f5", "adaptive")):
        v[f"lffc.{fig}.first"] = sum(_hx_mse(res[k], "0-30"))
        v[f"lffc.{fig}.last"] = sum(_hx_mse(res[k], "last-60"))
    v["lffc.f5.below"] = 100.0 * (1.0 - v["lffc.f5.last"] / v["lffc.f4.last"])
    ov = ["plant.noise=false"]
    pinf = _hx_mse(simulate(S["lffc_heatex_pi"], stop_time=HX_SEED_STOP, overrides=ov))
    onf = _hx_mse(simulate(S["lffc_heatex_oracle"], stop_time=HX_SEED_STOP, overrides=ov))
    v["lffc.orc.nf1"], v["lffc.orc.nf2"] = onf
    v["lffc.orc.pinf1"], v["lffc.orc.pinf2"] = pinf
    v["lffc.orc.nfr1"], v["lffc.orc.nfr2"] = (p / o for p, o in zip(pinf, onf))
    v["lffc.hx.pole1"], v["lffc.hx.pole2"] = (float(np.max(np.abs(np.roots([1.0, *A_COEF[i]])))) for i in (0, 1))
    return v


@experiment("lffc", "kinematics", fast=True, numbers={"lffc.kin.pos": "~.0e", "lffc.kin.ang": "~.0e"})
def kinematics(ctx):
    """Eqs. 44-48: inverse then forward kinematics over a 41 x 41 grid of the workspace (primary link within
    +-60 deg, elbow 1e-3 rad off its singular poses): largest position (m) and angle (rad) error."""
    import math

    from aicosim.plants.lffc_arm import forward_kinematics, inverse_kinematics

    L1, L2, lim = 0.30, 0.19, math.radians(60.0)
    pos = ang = 0.0
    for th1 in np.linspace(-lim, lim, 41):
        for th2 in np.linspace(-math.pi + 1e-3, -1e-3, 41):
            x, y = forward_kinematics(th1, th2, L1, L2)
            a1, a2 = inverse_kinematics(x, y, L1, L2, lim + 1e-9)
            x2, y2 = forward_kinematics(a1, a2, L1, L2)
            pos = max(pos, math.hypot(x2 - x, y2 - y))
            ang = max(ang, abs(a1 - th1), abs(a2 - th2))
    return {"lffc.kin.pos": pos, "lffc.kin.ang": ang}
