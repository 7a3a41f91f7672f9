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
    "lffc.nr.single_fail": ".0f", "lffc.nr.single_n": "d", "lffc.nr.lattice_fail": "d", "lffc.nr.residual": ".0e",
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
    "lffc.seeds.const_lo": ".1f", "lffc.seeds.const_hi": ".1f", "lffc.seeds.adapt_lo": ".1f",
    "lffc.seeds.adapt_hi": ".1f", "lffc.seeds.pi": ".2f", "lffc.seeds.robot_lo": ".3f",
    "lffc.seeds.robot_hi": ".3f", "lffc.seeds.robot_pid": ".4f"})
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


@experiment("lffc", "stiff_strings", numbers={"lffc.stiff.pid": ".3f", "lffc.stiff.lffc": ".3f"})
def stiff_strings(ctx):
    """Strings three times stiffer (k and k3 of both joints x 3): joint-2 MSE over 20-60 s, PID and LFFC + PID."""
    out = {}
    for key, loop in (("pid", "robot_pid_load"), ("lffc", "robot_lffc_load")):
        out[f"lffc.stiff.{key}"] = _robot_mse(simulate(ctx.ssps[loop], overrides=STIFF), "20-60")[1]
    return out


@experiment("lffc", "ff_reference", numbers={
    "lffc.t7.pi1": ".1f", "lffc.t7.pi2": ".1f", "lffc.t7.const1": ".1f", "lffc.t7.const2": ".1f",
    "lffc.t7.adapt1": ".1f", "lffc.t7.adapt2": ".1f", "lffc.ffref.diff": ".0f"})
def ff_reference(ctx):
    """The heat-exchanger MSEs (y1, y2; the loops' 300 s) of the PI alone and the online LFFC (constant and
    adaptive rate), and the largest relative change of the LFFC's when A0 in the inverse is evaluated on the
    measured outputs (``lffc.ff_from_reference = false``) instead of the desired ones."""
    S = ctx.ssps
    v = {}
    pi = _hx_mse(simulate(S["lffc_heatex_pi"]))
    v["lffc.t7.pi1"], v["lffc.t7.pi2"] = pi
    worst = 0.0
    for key, loop in (("const", "lffc_heatex_const"), ("adapt", "lffc_heatex_adaptive")):
        a = _hx_mse(simulate(S[loop]))
        b = _hx_mse(simulate(S[loop], overrides=["lffc.ff_from_reference=false"]))
        v[f"lffc.t7.{key}1"], v[f"lffc.t7.{key}2"] = a
        worst = max(worst, *(abs(y / x - 1.0) for x, y in zip(a, b)))
    v["lffc.ffref.diff"] = 100.0 * worst
    return v


ROBOT = ("pid_noload", "pid_load", "lffc_noload", "lffc_load", "npid_load", "apd_load", "aic_load", "uimc_load")


@experiment("lffc", "robot", numbers={
    "lffc.f9.j1": ".4f", "lffc.f9.j2": ".4f", "lffc.f10.j1": ".4f", "lffc.f10.j2": ".4f",
    "lffc.f11.load1": ".4f", "lffc.f11.load2": ".4f", "lffc.f11.noload1": ".4f", "lffc.f11.noload2": ".4f",
    "lffc.f11.rise1": ".0f", "lffc.f11.rise2": ".0f",
    "lffc.f12.load1": ".4f", "lffc.f12.load2": ".4f", "lffc.f12.noload1": ".4f", "lffc.f12.noload2": ".4f",
    "lffc.f13.apd": ".2g", "lffc.f13.pid": ".2g", "lffc.f13.npid": ".2g", "lffc.f13.lffc": ".2g",
    "lffc.f13.aic": ".2g", "lffc.f13.uimc": ".3g"})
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
    return v
