"""Shafiq & Butt 2011 (HONN U-model IMC): the experiments behind docs/reproduction.md, section HONN.

Each function runs loops through the library and returns the section's numbers (names ``honn.*``);
the figures ``docs/figures/honn_*.png`` are drawn from the same runs (moved from the former
``examples/honn_figures.py``).
"""
from __future__ import annotations

import numpy as np

from aicosim.errors import SimulationError
from aicosim.reproducing import experiment
from aicosim.stepping import simulate


def window(r, t0, t1):
    t = r["time"]
    return (t >= t0 - 1e-9) & (t <= t1 + 1e-9)


def mse(r, ref, out, t0=0.0, t1=np.inf):
    m = window(r, t0, t1)
    return float(np.mean((r[ref][m] - r[out][m]) ** 2))


def _rms(x):
    return float(np.sqrt(np.mean(np.square(x))))


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(ctx, fig, name):
    from aicosim.observing import atomic_savefig

    atomic_savefig(fig, ctx.figures / name)
    _plt().close(fig)


def fig_tracking(ctx, r, ref, out, ctrl, eps, title, ylab, ulab, name, zoom=None):
    plt = _plt()
    t = r["time"]
    rows = 4 if zoom else 3
    fig, ax = plt.subplots(rows, 1, figsize=(8, 2.2 * rows + 0.5), sharex=False)
    ax[0].plot(t, r[eps], lw=0.8, color="tab:purple")
    ax[0].set_ylabel("eps = y - y_M")
    ax[0].set_title("identification error (plant-model mismatch)", fontsize=9)
    ax[1].plot(t, r[ref], "k--", lw=1.0, label="reference r")
    ax[1].plot(t, r[out], lw=0.9, label="output y")
    ax[1].set_ylabel(ylab)
    ax[1].legend(fontsize=7, loc="upper right")
    ax[1].set_title("tracking", fontsize=9)
    i = 2
    if zoom:
        m = window(r, *zoom)
        ax[2].plot(t[m], r[ref][m], "k--", lw=1.0, label="r")
        ax[2].plot(t[m], r[out][m], lw=0.9, label="y")
        ax[2].set_ylabel(ylab)
        ax[2].set_title(f"magnified, {zoom[0]:g}-{zoom[1]:g} s (y lags r by one sample)", fontsize=9)
        ax[2].legend(fontsize=7)
        i = 3
    ax[i].plot(t, r[ctrl], lw=0.8, color="tab:green")
    ax[i].set_ylabel(ulab)
    ax[i].set_title("control signal", fontsize=9)
    ax[i].set_xlabel("time (s)")
    fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    _save(ctx, fig, name)


@experiment("honn", "hammerstein", fast=True, figures=("honn_hammerstein.png",), numbers={
    "honn.nr.iter_mean": ".1f", "honn.nr.residual": "~.0e",
    "honn.f4.eps": ".2g", "honn.f4.eps_lo": ".2g", "honn.f4.eps_hi": ".2g",
    "honn.f5.mse_late": ".3g", "honn.f5.lag": ".3g", "honn.f5.ahead": ".2g", "honn.f5.mse_all": ".2g",
    "honn.f6.u_lo": ".2f", "honn.f6.u_hi": ".2f", "honn.f6.du": ".3g",
    "honn.f6.wide_lo": "~.0f", "honn.f6.wide_hi": "~.0f"})
def hammerstein(ctx):
    """Figs. 4-6 and the Newton-Raphson of eqs. (17), (21)-(24) on the Hammerstein loop (eqs. 32-33), 60 s.

    The wide input range [-10, 10] (seeds 1-3) shows why the SSD confines u to [-2, 0.6].
    """
    r = simulate(ctx.ssps["honn_hammerstein"])
    v = {}
    conv = r["honn.converged"].astype(bool) & window(r, 1, 60)
    v["honn.nr.iter_mean"] = float(np.mean(r["honn.nr_iterations"][window(r, 1, 60)]))
    v["honn.nr.residual"] = float(np.max(np.abs(r["honn.nr_residual"][conv])))
    late = window(r, 30, 60)
    v["honn.f4.eps"] = _rms(r["honn.eps"][late])
    eps = [v["honn.f4.eps"]]
    for seed in (2, 3):
        rs = simulate(ctx.ssps["honn_hammerstein"], overrides=[f"honn.seed={seed}"])
        eps.append(_rms(rs["honn.eps"][window(rs, 30, 60)]))
    v["honn.f4.eps_lo"], v["honn.f4.eps_hi"] = min(eps), max(eps)
    v["honn.f5.mse_late"] = mse(r, "ref.y", "plant.y", 30, 60)
    v["honn.f5.lag"] = float(np.mean(np.diff(r["ref.y"])[late[1:]] ** 2))
    v["honn.f5.ahead"] = float(np.mean((r["ref.y"][:-1] - r["plant.y"][1:])[late[1:]] ** 2))
    v["honn.f5.mse_all"] = mse(r, "ref.y", "plant.y")
    u = r["honn.u"]
    v["honn.f6.u_lo"], v["honn.f6.u_hi"] = float(u[window(r, 10, 60)].min()), float(u[window(r, 10, 60)].max())
    v["honn.f6.du"] = float(np.max(np.abs(np.diff(u[late]))))
    wide = []
    for seed in (1, 2, 3):
        rs = simulate(ctx.ssps["honn_hammerstein"], overrides=[f"honn.seed={seed}", "honn.u_min=-10", "honn.u_max=10"])
        wide.append(mse(rs, "ref.y", "plant.y"))
    v["honn.f6.wide_lo"], v["honn.f6.wide_hi"] = min(wide), max(wide)
    if ctx.figures is not None:
        fig_tracking(ctx, r, "ref.y", "plant.y", "honn.u", "honn.eps",
                     "SB11 Figs. 4-6: Hammerstein plant (eqs. 32-33), HONN U-model IMC, Ts = 10 ms",
                     "y", "u", "honn_hammerstein.png")
    return v


@experiment("honn", "dcmotor", fast=True, figures=("honn_dcmotor.png",), numbers={
    "honn.f7.eps": ".2g", "honn.f7.mse": ".3g", "honn.f7.lag": ".3g", "honn.f7.u_lo": ".0f", "honn.f7.u_hi": ".0f",
    "honn.f7.burst_lo": "~.0f", "honn.f7.burst_hi": "~.0f"})
def dcmotor(ctx):
    """Figs. 7-9: DC-motor speed (eq. 34, rebuilt coefficients), HONN U-model IMC, 60 s."""
    r = simulate(ctx.ssps["honn_dcmotor"])
    late = window(r, 30, 60)
    u = r["honn.u"]
    v = {"honn.f7.eps": _rms(r["honn.eps"][late]), "honn.f7.mse": mse(r, "ref.y", "motor.y", 30, 60),
         "honn.f7.lag": float(np.mean(np.diff(r["ref.y"])[late[1:]] ** 2)),
         "honn.f7.u_lo": float(u[late].min()), "honn.f7.u_hi": float(u[late].max()),
         "honn.f7.burst_lo": float(u.min()), "honn.f7.burst_hi": float(u.max())}
    if ctx.figures is not None:
        fig_tracking(ctx, r, "ref.y", "motor.y", "honn.u", "honn.eps",
                     "SB11 Figs. 7-9: DC motor speed (eq. 34, rebuilt K1..K5), HONN U-model IMC, Ts = 10 ms",
                     "speed (rad/s)", "v_a (V)", "honn_dcmotor.png", zoom=(40.0, 40.5))
    return v


@experiment("honn", "eq31", fast=True, figures=("honn_eq31.png",), numbers={
    "honn.eq31.dc_h": "~.0e", "honn.eq31.dc_m": ".1e", "honn.eq31.first_h": ".3f",
    "honn.eq31.settle_h": ".2f", "honn.eq31.settle_m": ".1f"})
def eq31(ctx):
    """Eq. (31): DC gain one (step reference, 35-40 s) and rejection of a step output disturbance at 40 s.

    Settling: time after 40 s until \\|r - y\\| stays below 1e-4 (Hammerstein) / 0.01 rad/s (motor).
    """
    v = {}
    runs = {}
    for loop, out, key, tol in (("honn_hammerstein", "plant.y", "h", 1e-4), ("honn_dcmotor", "motor.y", "m", 0.01)):
        r = simulate(ctx.ssps[loop], variant="step_disturbance")
        runs[loop] = (r, out)
        spans = ((15, 19.99), (35, 39.99), (45, 60)) if key == "h" else ((35, 39.99),)
        v[f"honn.eq31.dc_{key}"] = max(float(np.max(np.abs(r[out][window(r, *w)] / r["ref.y"][window(r, *w)] - 1)))
                                       for w in spans)
        t, e = r["time"], np.abs(r["ref.y"] - r[out])
        v[f"honn.eq31.settle_{key}"] = float(t[np.nonzero((t > 40) & (e > tol))[0][-1]] - 40.0)
        if key == "h":
            v["honn.eq31.first_h"] = float(np.max(e[window(r, 40, 42)]))
    if ctx.figures is not None:
        plt = _plt()
        fig, ax = plt.subplots(2, 2, figsize=(11, 5.5))
        for j, (loop, lab) in enumerate((("honn_hammerstein", "Hammerstein y"), ("honn_dcmotor", "DC motor speed (rad/s)"))):
            r, out = runs[loop]
            t = r["time"]
            ax[0, j].plot(t, r["ref.y"], "k--", lw=1.0, label="r")
            ax[0, j].plot(t, r[out], lw=0.9, label="y")
            ax[0, j].set_ylabel(lab)
            ax[0, j].legend(fontsize=7)
            ax[0, j].set_title("step reference at 20 s, step output disturbance at 40 s", fontsize=9)
            ax[1, j].plot(t, r["ref.y"] - r[out], lw=0.8, color="tab:red")
            ax[1, j].set_ylabel("r - y")
            ax[1, j].set_xlabel("time (s)")
            ax[1, j].set_ylim(-0.5 if j == 0 else -5, 0.5 if j == 0 else 5)
        fig.suptitle("SB11 eq. (31): DC gain one, step disturbance rejected", fontsize=11)
        fig.tight_layout()
        _save(ctx, fig, "honn_eq31.png")
    return v


@experiment("honn", "timing", fast=True, figures=("honn_timing.png",), numbers={
    "honn.timing.gs": ".2g", "honn.timing.jac": "~.2g", "honn.timing.alpha": "~.0e", "honn.timing.jac2": ".2g",
    "honn.timing.gs2": ".2g"})
def timing(ctx):
    """The U-model's u(t-1): Gauss-Seidel vs Jacobi (one more sample), with delay 1 and 2, Hammerstein, MSE 20-30 s."""
    runs = [("gs", "Gauss-Seidel, delay = 1 (the loop)", dict(stop_time=30)),
            ("jac", "Jacobi, delay = 1 (one-sample slip)", dict(stop_time=30, algorithm="jacobi")),
            ("jac2", "Jacobi, delay = 2 (slip declared)", dict(stop_time=30, algorithm="jacobi", overrides=["honn.delay=2"])),
            ("gs2", "Gauss-Seidel, delay = 2 (wrong)", dict(stop_time=30, overrides=["honn.delay=2"]))]
    v, res = {}, []
    for key, lab, kw in runs:
        r = simulate(ctx.ssps["honn_hammerstein"], **kw)
        v[f"honn.timing.{key}"] = mse(r, "ref.y", "plant.y", 20, 30)
        res.append((lab, r))
        if key == "jac":
            v["honn.timing.alpha"] = _rms(r["honn.alpha1"][window(r, 20, 30)])
    if ctx.figures is not None:
        plt = _plt()
        fig, ax = plt.subplots(len(runs), 1, figsize=(8, 8), sharex=True)
        for a, (lab, r) in zip(ax, res):
            a.plot(r["time"], r["ref.y"], "k--", lw=1.0)
            a.plot(r["time"], r["plant.y"], lw=0.8)
            a.set_ylim(0, 4)
            a.set_title(f"{lab}: MSE 20-30 s = {mse(r, 'ref.y', 'plant.y', 20, 30):.3g}", fontsize=9)
        ax[-1].set_xlabel("time (s)")
        fig.suptitle("Hammerstein loop: the U-model needs the true u -> y delay", fontsize=11)
        fig.tight_layout()
        _save(ctx, fig, "honn_timing.png")
    return v


def _float_clock(ssp, overrides=()):
    from aicosim.loading import load_system
    from aicosim.stepping import Execution

    with load_system(ssp, overrides=list(overrides)) as system, Execution(system, clock="float") as ex:
        ex.advance()
        return ex.result()


@experiment("honn", "sec5", figures=("honn_scalar_comparison.png",), numbers={
    "honn.s5.bs": ".2g", "honn.s5.hn": "~.2g", "honn.s5.float": "~.2g",
    "honn.s5.limited": "~.0f", "honn.s5.eps": "~.2g",
    "honn.s5.sub_lo": "~.2g", "honn.s5.sub_hi": "~.2g", "honn.s5.bs_sub": "~.0e", "honn.s5.ny_fail": "~.1f"})
def sec5(ctx):
    """Sec. 5, eq. (38), 100 s at 1 ms: adaptive backstepping against the HONN U-model IMC (seed 1), and the
    sensitivity of the HONN run to numerical details: the clock (k*h instead of integer nanoseconds), one
    or four RK4 substeps instead of two, and y(t-1) added to the HONN's inputs (``honn.n_y = 1``: the
    weights diverge and the FMU stops the run; the time is the number).
    """
    S = ctx.ssps
    bs = simulate(S["backstepping_scalar"])
    hn = simulate(S["honn_scalar"])
    hf = _float_clock(S["honn_scalar"])
    bf = _float_clock(S["backstepping_scalar"])
    v = {"honn.s5.bs": mse(bs, "ref.y", "plant.y"), "honn.s5.hn": mse(hn, "ref.y", "plant.y"),
         "honn.s5.float": mse(hf, "ref.y", "plant.y"),
         "honn.s5.limited": 100.0 * float(np.mean(hn["honn.limited"])),
         "honn.s5.eps": _rms(hn["honn.eps"][window(hn, 20, 100)])}
    sub, bsub = [v["honn.s5.hn"], v["honn.s5.float"]], [abs(mse(bf, "ref.y", "plant.y") / v["honn.s5.bs"] - 1.0)]
    for n in (1, 4):
        r = simulate(S["honn_scalar"], overrides=[f"plant.substeps={n}"])
        sub.append(mse(r, "ref.y", "plant.y"))
        r = simulate(S["backstepping_scalar"], overrides=[f"plant.substeps={n}"])
        bsub.append(abs(mse(r, "ref.y", "plant.y") / v["honn.s5.bs"] - 1.0))
    v["honn.s5.sub_lo"], v["honn.s5.sub_hi"] = min(sub), max(sub)
    v["honn.s5.bs_sub"] = max(bsub)
    try:
        simulate(S["honn_scalar"], overrides=["honn.n_y=1"], record=["plant.y"])
        raise RuntimeError("honn_scalar with n_y = 1 ran to the end (the document says its weights diverge)")
    except SimulationError as e:
        if e.component != "honn" or "diverged" not in str(e):
            raise
        v["honn.s5.ny_fail"] = float(e.time)
    if ctx.figures is not None:
        plt = _plt()
        fig, ax = plt.subplots(3, 2, figsize=(12, 7.5), sharex=True)
        for j, (r, u, lab) in enumerate(((bs, "bs.u", "adaptive backstepping (Fig. 10)"),
                                         (hn, "honn.u", "HONN U-model IMC (Fig. 11)"))):
            t = r["time"]
            ax[0, j].plot(t, r["ref.y"], "k--", lw=1.0, label="y_d")
            ax[0, j].plot(t, r["plant.y"], lw=0.9, label="y")
            ax[0, j].legend(fontsize=7)
            ax[0, j].set_title(f"{lab}: MSE {mse(r, 'ref.y', 'plant.y'):.3g}", fontsize=9)
            ax[1, j].plot(t, r["ref.y"] - r["plant.y"], lw=0.8, color="tab:red")
            ax[1, j].set_ylabel("y_d - y")
            ax[2, j].plot(t, r[u], lw=0.5, color="tab:green")
            ax[2, j].set_ylabel("u")
            ax[2, j].set_xlabel("time (s)")
        fig.suptitle("SB11 Sec. 5: eq. (38), Ts = 1 ms (paper: MSE 0.145 backstepping, 2.13 HONN)", fontsize=11)
        fig.tight_layout()
        _save(ctx, fig, "honn_scalar_comparison.png")
    return v


SEEDS = range(1, 9)


@experiment("honn", "seeds", numbers={
    "honn.seeds.all_lo": "~.2g", "honn.seeds.all_hi": "~.2g", "honn.seeds.best": "~d", "honn.seeds.best_mid": "~.2g",
    "honn.seeds.bs_mid": ".2g", "honn.seeds.mid_lo": "~.2g", "honn.seeds.mid_hi": "~.2g",
    "honn.seeds.end_lo": "~.2g", "honn.seeds.end_hi": "~.3g", "honn.seeds.bs_end": ".2g", "honn.seeds.n_better_end": "d",
    "honn.seeds.wide_lo": "~.2g", "honn.seeds.wide_hi": "~.2g", "honn.seeds.wide_escape": "d"})
def seeds(ctx):
    """Sec. 5 over the HONN's weight seeds 1-8 (input range +-0.5, the loop's), and with the range +-1.

    Windows: 10-65 s (learned, before the end) and 80-100 s; a run that escapes (finite escape of eq. (38)
    below its unstable equilibrium, an FMU error) is counted.
    """
    S = ctx.ssps
    bs = simulate(S["backstepping_scalar"])
    mid, end, whole = {}, {}, {}
    for seed in SEEDS:
        r = simulate(S["honn_scalar"], overrides=[f"honn.seed={seed}"])
        mid[seed], end[seed], whole[seed] = (mse(r, "ref.y", "plant.y", 10, 65), mse(r, "ref.y", "plant.y", 80, 100),
                                             mse(r, "ref.y", "plant.y"))
    bs_mid, bs_end = mse(bs, "ref.y", "plant.y", 10, 65), mse(bs, "ref.y", "plant.y", 80, 100)
    better = [s for s in SEEDS if mid[s] < bs_mid]
    if len(better) != 1:
        raise RuntimeError(f"expected exactly one seed better than backstepping at 10-65 s, got {better}")
    best = better[0]
    others = [mid[s] for s in SEEDS if s != best]
    v = {"honn.seeds.all_lo": min(whole.values()), "honn.seeds.all_hi": max(whole.values()),
         "honn.seeds.best": best, "honn.seeds.best_mid": mid[best], "honn.seeds.bs_mid": bs_mid,
         "honn.seeds.mid_lo": min(others), "honn.seeds.mid_hi": max(others),
         "honn.seeds.end_lo": min(end.values()), "honn.seeds.end_hi": max(end.values()), "honn.seeds.bs_end": bs_end,
         "honn.seeds.n_better_end": sum(end[s] < bs_end for s in SEEDS)}
    wide, escaped = [], 0
    for seed in SEEDS:
        try:
            r = simulate(S["honn_scalar"], overrides=[f"honn.seed={seed}", "honn.u_min=-1", "honn.u_max=1"])
            wide.append(mse(r, "ref.y", "plant.y"))
        except SimulationError:
            escaped += 1
    v["honn.seeds.wide_lo"], v["honn.seeds.wide_hi"], v["honn.seeds.wide_escape"] = min(wide), max(wide), escaped
    return v


# (N, n) pairs of the regrouping check: order N, inputs n
REGROUP_CASES = ((1, 1), (4, 1), (2, 2), (3, 3), (3, 4), (5, 3), (7, 2), (4, 5))
MOTOR = dict(Ra=7.56, La=0.055, J=0.068, D=0.03475, K=3.475, xi=0.0039)   # docs/models.md, DC motor candidate set


@experiment("honn", "cores", fast=True, numbers={
    "honn.regroup.worst": "~.0e", "honn.regroup.n_max": "d", "honn.regroup.order_max": "d",
    "honn.eq34.printed_pole": ".3f", "honn.eq34.k1": ".4f", "honn.eq34.k2": ".5f", "honn.eq34.k3": ".2e",
    "honn.eq34.k4": ".2e", "honn.eq34.k5": ".5g", "honn.eq34.pole_re": ".3f", "honn.eq34.pole_im": ".3f",
    "honn.eq34.w_ss": ".2f", "honn.eq34.err10": ".1f", "honn.eq34.err1": ".2f"})
def cores(ctx):
    """Eqs. (13)-(16): the regrouping of the HONN into a polynomial in x_1 = u(t-1), against the HONN output
    (50 random points per case); eq. (34): the DC motor's coefficients as printed and as rebuilt, their poles,
    the exact steady state at 220 V and the discretisation error against the continuous motor (solve_ivp)."""
    import math

    from scipy.integrate import solve_ivp

    from aicosim.controllers.honn_umodel import HONN
    from aicosim.plants.honn_plants import DCMotorSpeed, dc_motor_coefficients, dc_motor_coefficients_as_printed

    v, worst = {}, 0.0
    for order, n in REGROUP_CASES:
        rng = np.random.default_rng(10 * n + order)
        h = HONN(n, order, seed=n + order)
        h.w = rng.normal(size=h.n_terms)
        for _ in range(50):
            x = rng.uniform(-1.5, 1.5, size=n)
            alpha = h.regroup(x)
            ref = h.output(x)
            worst = max(worst, abs(sum(alpha[j] * x[0] ** j for j in range(order + 1)) - ref) / max(1.0, abs(ref)))
    v["honn.regroup.worst"] = worst
    v["honn.regroup.order_max"] = max(c[0] for c in REGROUP_CASES)
    v["honn.regroup.n_max"] = max(c[1] for c in REGROUP_CASES)
    kp = dc_motor_coefficients_as_printed(**MOTOR, Ts=0.01)
    v["honn.eq34.printed_pole"] = float(max(abs(np.roots([1.0, -kp[0], -kp[1]]))))
    k10 = dc_motor_coefficients(**MOTOR, Ts=0.01)
    for i, k in enumerate(k10, 1):
        v[f"honn.eq34.k{i}"] = float(k)
    pole = max(np.roots([1.0, -k10[0], -k10[1]]), key=lambda z: z.imag)
    v["honn.eq34.pole_re"], v["honn.eq34.pole_im"] = float(pole.real), float(pole.imag)
    m = DCMotorSpeed(**MOTOR, Ts=0.01)
    for _ in range(3000):
        w = m.step(220.0)
    v["honn.eq34.w_ss"] = float(w)
    Ra, La, J, D, K, xi = (MOTOR[k] for k in ("Ra", "La", "J", "D", "K", "xi"))

    def f(t, s, u):
        i, w = s
        return [(u - Ra * i - K * w) / La, (K * i - D * w - xi * w * abs(w)) / J]

    T, u = 0.4, 150.0
    sol = solve_ivp(f, (0, T), [0.0, 0.0], args=(u,), rtol=1e-11, atol=1e-11, dense_output=True)
    for Ts, key in ((0.01, "err10"), (0.001, "err1")):
        m = DCMotorSpeed(**MOTOR, Ts=Ts)
        n = int(round(T / Ts))
        w = np.array([m.step(u) for _ in range(n)])
        t = (np.arange(n) + 1) * Ts
        v[f"honn.eq34.{key}"] = 100.0 * float(np.max(np.abs(w - sol.sol(t)[1]))) / 40.0   # % of 40 rad/s
    assert math.isfinite(v["honn.eq34.err1"])
    return v
