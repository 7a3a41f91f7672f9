"""Shafiq 2005 (adaptive IMC): the experiments behind docs/reproduction.md, section Adaptive IMC.

Loops ``imc_nmp_sim`` (Sec. 5, eqs. 8-9), ``imc_heating``, ``imc_dcmotor``, ``imc_pump`` (Sec. 6) and an
open loop of the ARMA plant driven by i.i.d. levels.  Independent computations: the tracking floor of the
plant's zero at -1.2 by numpy least squares over all order-p FIR inverses (:func:`ls_tracking_floor`),
the NLMS inverse against the least-squares FIR inverse of the same data.
"""
from __future__ import annotations

import math
import shutil

import numpy as np
from scipy.signal import lfilter

from aicosim.experiments.lnt import _plt, _save
from aicosim.reproducing import experiment
from aicosim.ssdwrite import Comp, write_loop
from aicosim.stepping import simulate

TRUE = np.array([0.5, 0.1, 1.0, 1.2])      # (a1, a2, b0, b1) of [S05] eqs. (8)-(9)
A_TRUE, B_TRUE = np.array([1.0, 0.5, 0.1]), np.array([1.0, 1.2])


def rms(x):
    return float(np.sqrt(np.mean(np.square(x))))


def estimates(r):
    """(a1, a2, b0, b1) of the internal model, one row per sample."""
    return np.column_stack([r[f"imc.{k}"] for k in ("a[1]", "a[2]", "b[1]", "b[2]")])


def taps(r, p):
    """q_0 .. q_p of the FIR inverse, one row per sample."""
    return np.column_stack([r[f"imc.q[{i}]"] for i in range(1, p + 2)])


def ls_tracking_floor(r: np.ndarray, p: int, L: int, A=A_TRUE, B=B_TRUE, d: int = 1, start: int = 200) -> float:
    """min over FIR Q of order p of rms(r(k-L) - P Q r) / rms(r), P = z^-d B/A (numpy least squares)."""
    x = lfilter(np.r_[np.zeros(d), B], A, r)
    N = r.size
    X = np.column_stack([np.r_[np.zeros(i), x[:N - i]] for i in range(p + 1)])
    t = np.r_[np.zeros(L), r[:N - L]]
    q, *_ = np.linalg.lstsq(X[start:], t[start:], rcond=None)
    e = t[start:] - X[start:] @ q
    return float(np.sqrt(np.mean(e ** 2)) / np.sqrt(np.mean(r[start:] ** 2)))


def hold_end_errors(r, out, hold):
    """Mean |r - y| over the last quarter of every set-point hold."""
    t = r["time"]
    ends = np.arange(hold, t[-1] + 1e-9, hold)
    return np.array([np.mean(np.abs(r["ref.y"] - r[out])[(t > e - 0.25 * hold) & (t <= e)]) for e in ends])


def _rel_to_final(W):
    """||W(k) - W(end)|| / ||W(end)|| per sample."""
    return np.linalg.norm(W - W[-1], axis=1) / np.linalg.norm(W[-1])


def _bias(r):
    """Largest error of the mean estimates over k >= 2000."""
    return float(np.max(np.abs(estimates(r)[2000:].mean(axis=0) - TRUE)))


# ------------------------------------------------------------------ open loop: RLS alone, NLMS alone
def rls_alone(u, y, n: int = 3000) -> float:
    """App. A (lambda = 1, delta = 1000, no filter) on n samples of (u(k), y(k)): largest parameter error."""
    from aicosim.controllers.imc import RobustRLS

    rls = RobustRLS(2, 1, 1)
    for j in range(1, n + 1):
        rls.update(y[j], u[j - 1])                 # y(j), u(j-1)
    return float(np.max(np.abs(rls.alpha - TRUE)))


def nlms_against_least_squares(u, y, p: int = 10, L: int = 5) -> float:
    """App. B's NLMS inverse (mu = 0.01) over all samples against the least-squares FIR inverse of the same data,
    min sum (u(k-L) - sum_i q_i y(k-i))^2 (numpy): relative distance of the taps."""
    from aicosim.controllers.imc import NLMSInverse

    inv = NLMSInverse(p, mu=0.01, epsilon=1e-6)
    N = y.size
    for k in range(N):
        inv.update(y[k], u[k - L] if k >= L else 0.0)
    X = np.column_stack([np.r_[np.zeros(i), y[:N - i]] for i in range(p + 1)])
    target = np.r_[np.zeros(L), u[:N - L]]
    q_ls, *_ = np.linalg.lstsq(X[p + L:], target[p + L:], rcond=None)
    return float(np.linalg.norm(inv.W - q_ls) / np.linalg.norm(q_ls))


@experiment("imc", "open_loop", fast=True, numbers={
    "imc.ol.rls": ".0e", "imc.ol.nlms": ".1f", "imc.ol.white": ".1f"})
def open_loop(ctx):
    """App. A and B alone on the ARMAPlant FMU (eqs. 8-9) driven by i.i.d. uniform levels, and the white-noise floor.

    RLS (lambda = 1, no filter) after 3000 samples: largest parameter error.  NLMS inverse (p = 10, L = 5,
    mu = 0.01) over 20000 samples: relative distance to the least-squares FIR inverse of the same data (%).
    White reference: the least-squares floor of an order-30 inverse against the closed form
    ``|z0|^-(L-d) sqrt(1 - |z0|^-2)`` of the zero z0 = -1.2, largest relative deviation over L = 1, 4, 8 (%).
    """
    folder = write_loop(ctx.tmp / "imc_open", "imc_open",
                        [Comp("src", "RandomLevels", [], ["y"], {"low": -1.0, "high": 1.0, "hold": 1.0, "seed": 3}),
                         Comp("plant", "ARMAPlant", ["u"], ["y"])],
                        [("src.y", "plant.u")], stop=20000.0, step=1.0)
    (folder / "resources").mkdir(exist_ok=True)
    for c in ("RandomLevels", "ARMAPlant"):
        shutil.copy(ctx.fmus[c], folder / "resources" / f"{c}.fmu")
    r = simulate(folder)
    u, y = r["plant.u"][1:], r["plant.y"][:-1]     # u[k] = u(k), y[k] = y(k)
    v = {"imc.ol.rls": rls_alone(u, y), "imc.ol.nlms": 100.0 * nlms_against_least_squares(u, y)}
    w = np.random.default_rng(7).standard_normal(20000)
    v["imc.ol.white"] = 100.0 * max(abs(ls_tracking_floor(w, 30, L) / (1.2 ** -(L - 1) * math.sqrt(1 - 1.2 ** -2)) - 1)
                                    for L in (1, 4, 8))
    return v


# ------------------------------------------------------------------ Sec. 5: the NMP plant
@experiment("imc", "nmp", fast=True, figures=("imc_nmp.png",), numbers={
    "imc.nmp.est1000": ".1e", "imc.nmp.est_end": ".1e", "imc.nmp.tap_late": ".1f", "imc.nmp.tap_settle": "d",
    "imc.nmp.rms": ".4f", "imc.nmp.floor": ".3f", "imc.nmp.ratio": ".2f", "imc.nmp.floor08": ".3f",
    "imc.nmp.u_max": ".2f", "imc.nmp.rho_start": ".3f", "imc.nmp.rho_after": ".3f", "imc.nmp.rho_end": ".3f",
    "imc.nmp.margin": ".2f", "imc.nmp.early_rms": ".3f", "imc.nmp.early_ratio": ".2f", "imc.nmp.early_taps": ".0f"})
def nmp(ctx):
    """Figs. 3-7 and Sec. 6's "converges while the estimates are still converging": ``imc_nmp_sim``, 4000 samples.

    Tracking error e(k) = r(k-L) - y(k) over k >= 2000 (the reference is a square wave +-1, rms 1), against the
    floor of the best order-10 FIR inverse of the true plant for the same reference (L = 5), and with the
    plant zero moved to -0.8.  D(z): the closed-loop polynomial of Sec. 4 (``imc.rho`` its largest root
    modulus), eq. (7) margin ``imc.margin7``.
    """
    r = simulate(ctx.ssps["imc_nmp_sim"])
    al, W = estimates(r), taps(r, 10)
    k = r["time"]
    d = _rel_to_final(W)
    e = r["imc.r_delayed"] - r["plant.y"]
    s = k >= 2000
    ours = rms(e[s]) / rms(r["ref.y"][s])
    floor = ls_tracking_floor(r["ref.y"], 10, 5)
    early = slice(120, 400)
    v = {"imc.nmp.est1000": float(np.max(np.abs(al[1000] - TRUE))),
         "imc.nmp.est_end": float(np.max(np.abs(al[-1] - TRUE))),
         "imc.nmp.tap_late": 100.0 * float(d[-1000:].max()),
         "imc.nmp.tap_settle": int(np.nonzero(d > 0.025)[0][-1] + 1),
         "imc.nmp.rms": ours, "imc.nmp.floor": floor, "imc.nmp.ratio": ours / floor,
         "imc.nmp.floor08": ls_tracking_floor(r["ref.y"], 10, 5, B=np.array([1.0, 0.8])),
         "imc.nmp.u_max": float(np.max(np.abs(r["imc.u"]))),
         "imc.nmp.rho_start": float(np.max(r["imc.rho"][k < 40])),
         "imc.nmp.rho_after": float(np.max(r["imc.rho"][k >= 40])),
         "imc.nmp.rho_end": float(r["imc.rho"][-1]),
         "imc.nmp.margin": float(np.min(r["imc.margin7"])),
         "imc.nmp.early_rms": rms(e[early]), "imc.nmp.early_ratio": rms(e[early]) / rms(e[2000:]),
         "imc.nmp.early_taps": 100.0 * float(d[early].min())}
    if ctx.figures is not None:
        _fig_nmp(ctx, r, ours, floor)
    return v


def _d_roots(r, k, p=10):
    from aicosim.controllers.imc import closed_loop_polynomial

    al = estimates(r)[k]
    return np.roots(closed_loop_polynomial(A_TRUE, B_TRUE, 1, np.r_[1.0, al[:2]], al[2:], 1, taps(r, p)[k]))


def _fig_nmp(ctx, r, ours, floor):
    plt = _plt()
    t = r["time"]
    fig, ax = plt.subplots(3, 2, figsize=(11, 10))
    w = t <= 300
    ax[0, 0].plot(t[w], r["imc.r_delayed"][w], "k--", lw=1, label="r(k-L)")
    ax[0, 0].plot(t[w], r["plant.y"][w], lw=1, label="y(k)")
    ax[0, 0].set_title("Fig. 3: desired output and plant output (first 300 samples)")
    ax[0, 0].legend(fontsize=7)
    w2 = t >= 3800
    ax[0, 1].plot(t[w2], r["imc.r_delayed"][w2], "k--", lw=1, label="r(k-L)")
    ax[0, 1].plot(t[w2], r["plant.y"][w2], lw=1, label="y(k)")
    ax[0, 1].set_title(f"Fig. 3 (end): rms error {ours:.3f}, floor {floor:.3f}")
    ax[1, 0].plot(t, r["imc.u"], lw=0.6, color="tab:green")
    ax[1, 0].set_title("Fig. 4: control input")
    al = estimates(r)
    for j, lab in enumerate(("a1", "a2", "b0", "b1")):
        ax[1, 1].plot(t, al[:, j], label=lab)
        ax[1, 1].axhline(TRUE[j], color="gray", lw=0.5, ls=":")
    ax[1, 1].set_xscale("symlog", linthresh=10)
    ax[1, 1].set_xlim(0, t[-1])
    ax[1, 1].set_title("Fig. 5: estimated parameters (true: dotted)")
    ax[1, 1].legend(fontsize=7, ncol=4)
    W = taps(r, 10)
    for i in range(11):
        ax[2, 0].plot(t, W[:, i], lw=0.8)
    ax[2, 0].set_title("Fig. 6: taps q_0..q_10 of the inverse")
    th = np.linspace(0, 2 * np.pi, 400)
    ax[2, 1].plot(np.cos(th), np.sin(th), "k", lw=0.6)
    for k in range(40, len(t), 40):
        z = _d_roots(r, k)
        ax[2, 1].plot(z.real, z.imag, ".", ms=2, color=plt.cm.viridis(k / len(t)))
    z = _d_roots(r, 0)
    ax[2, 1].plot(z.real, z.imag, "rx", ms=4, label="k = 0")
    ax[2, 1].set_aspect("equal")
    ax[2, 1].legend(fontsize=7)
    ax[2, 1].set_title("Fig. 7: zeros of D(z), k = 40 .. 4000 (dark to light)")
    for a in ax[:2].flat:
        a.set_xlabel("k")
    fig.tight_layout()
    _save(ctx, fig, "imc_nmp.png")


# ------------------------------------------------------------------ App. A: disturbances
DISTURBED = ("noise", "noise_filtered", "ripple", "ripple_filtered")


@experiment("imc", "disturbance", figures=("imc_disturbance.png",), numbers={
    "imc.dist.noise_bias": ".2f", "imc.dist.noise_f_bias": ".1f", "imc.dist.noise_rms": ".3f",
    "imc.dist.noise_f_rms": ".3f", "imc.dist.noise_rho": ".3f", "imc.dist.noise_f_rho": ".3f",
    "imc.dist.ripple_bias": ".2f", "imc.dist.ripple_f_bias": ".3f", "imc.dist.ripple_margin": ".2f",
    "imc.dist.ripple_f_margin": ".2f", "imc.dist.ripple_rho": ".3f", "imc.dist.ripple_f_rho": ".3f"})
def disturbance(ctx):
    """App. A's disturbance filter: white output noise (sigma 0.1) and a narrow-band disturbance (0.2 sin at
    0.9 Nyquist), each without and with the filter D(q)/F(q): bias of the mean estimates over k >= 2000,
    rms tracking of the noise-free output, largest root modulus of D(z) and the smallest eq. (7) margin
    after k = 40."""
    res = {name: simulate(ctx.ssps["imc_nmp_sim"], variant=name) for name in DISTURBED}
    v = {}
    for name, key in zip(DISTURBED, ("noise", "noise_f", "ripple", "ripple_f")):
        r = res[name]
        v[f"imc.dist.{key}_bias"] = _bias(r)
        after = r["time"] >= 40
        if name.startswith("noise"):
            v[f"imc.dist.{key}_rms"] = rms((r["imc.r_delayed"] - r["plant.y_true"])[2000:])
        else:
            v[f"imc.dist.{key}_margin"] = float(np.min(r["imc.margin7"][after]))
        v[f"imc.dist.{key}_rho"] = float(np.max(r["imc.rho"][after]))
    if ctx.figures is not None:
        plt = _plt()
        fig, ax = plt.subplots(1, 4, figsize=(15, 3.6), sharey=True)
        for a, name in zip(ax, DISTURBED):
            r = res[name]
            al = estimates(r)
            for i, lab in enumerate(("a1", "a2", "b0", "b1")):
                a.plot(r["time"], al[:, i], lw=0.8, label=lab)
                a.axhline(TRUE[i], color="gray", lw=0.5, ls=":")
            a.set_title(f"{name}: bias {_bias(r):.3f}")
            a.set_xlabel("k")
        ax[0].legend(fontsize=7, ncol=2)
        fig.tight_layout()
        _save(ctx, fig, "imc_disturbance.png")
    return v


@experiment("imc", "jacobi", fast=True, numbers={"imc.jac.d2": ".1e", "imc.jac.d1": ".2f"})
def jacobi(ctx):
    """Jacobi delays imc.u -> plant.u by one more sample: largest parameter error at the end with d = 2 and d = 1."""
    out = {}
    for d in (1, 2):
        r = simulate(ctx.ssps["imc_nmp_sim"], algorithm="jacobi",
                     overrides=[f"imc.d={d}", "imc.plant_known=false", "imc.diag_every=0"],
                     record=["imc.a[*]", "imc.b[*]"])
        out[f"imc.jac.d{d}"] = float(np.max(np.abs(estimates(r)[-1] - TRUE)))
    return out


# ------------------------------------------------------------------ Sec. 6: the lab loops
LAB = {"heating": ("imc_heating", "heater.y", 20.0), "motor": ("imc_dcmotor", "motor.v_tacho", 5.0),
       "pump": ("imc_pump", "pump.y", 8.0)}


def _at_limit(r):
    u = r["imc.u"]
    return 100.0 * float(np.mean((u <= 1e-9) | (u >= 10.0 - 1e-9)))      # an end of the D/A range 0-10 V


def _dc_gains(r):
    """The internal model's DC gain (b0 + b1) / (1 + a1 + a2) 0.1 s before the end of every 20 s hold."""
    t = r["time"]
    al = estimates(r)
    g = (al[:, 2] + al[:, 3]) / (1 + al[:, 0] + al[:, 1])
    idx = [np.searchsorted(t, e - 0.1) for e in np.arange(20.0, t[-1] + 1e-9, 20.0)]
    return g[idx], r["ref.y"][idx], r["heater.x1"][idx]


@experiment("imc", "lab", figures=("imc_heating.png", "imc_dcmotor.png", "imc_pump.png"), numbers={
    "imc.lab.heating_err": ".3f", "imc.lab.heating_pct": ".1f", "imc.lab.heating_limit": ".1f",
    "imc.lab.motor_err": ".3f", "imc.lab.motor_pct": ".1f", "imc.lab.motor_u_lo": ".0f", "imc.lab.motor_u_hi": ".0f",
    "imc.lab.motor_amp": ".1f", "imc.lab.motor_current": ".1f",
    "imc.lab.pump_err": "~.3f", "imc.lab.pump_pct": "~.1f", "imc.lab.pump_limit": ".2f", "imc.lab.pump_settle": "~.1f",
    "imc.lab.pump_pole": ".2f", "imc.lab.pump_pole_s": "~.1f", "imc.lab.pump_pole_pct": "~.0f",
    "imc.lab.pump_nogain_y": ".1f", "imc.lab.pump_nogain_da": ".2f", "imc.lab.pump_L5_taps": ".0f",
    "imc.lab.pump_L10_taps": ".1f",
    "imc.lab.dc_off": ".3f", "imc.lab.dc_off_spread": "~.1e", "imc.lab.dc_6": ".3f", "imc.lab.dc_25": "~.3f",
    "imc.lab.dc_follow": ".3f", "imc.lab.dc_low_pct": ".1f", "imc.lab.offset_25": ".3f",
    "imc.lab.heating_sum_a": "~.3f", "imc.lab.heating_sum_a_true": ".3f"})
def lab(ctx):
    """Figs. 9-17 (Sec. 6): heating process (drift off and on), DC motor, pump; the pump's init_gain and L.

    Hold-end error: mean |r - y| over the last quarter of every set-point hold (largest, V; and in % of the
    largest set-point).  Drift (assumption): the estimated DC gain against the plant's local gain
    K(x1) = 0.85 (1 - 0.05 (x1 - 5)).  Pump: time with an estimated pole at |z| >= 1 (after 2 s); settling
    to 5 % of a step after each set-point step; without ``init_gain`` and with L = 5.
    """
    from aicosim.plants.imc_plants import pt326_discrete

    S = ctx.ssps
    res = {k: simulate(S[loop]) for k, (loop, _, _) in LAB.items()}
    v = {}
    for k, (loop, out, hold) in LAB.items():
        r = res[k]
        err = hold_end_errors(r, out, hold)
        v[f"imc.lab.{k}_err"] = float(err.max())
        v[f"imc.lab.{k}_pct"] = 100.0 * float(err.max() / np.max(r["ref.y"]))
    v["imc.lab.heating_limit"] = _at_limit(res["heating"])
    v["imc.lab.pump_limit"] = _at_limit(res["pump"])
    m = res["motor"]
    v["imc.lab.motor_u_lo"], v["imc.lab.motor_u_hi"] = float(m["imc.u"].min()), float(m["imc.u"].max())
    v["imc.lab.motor_amp"] = float(np.max(np.abs(m["amp.v_a"])))
    v["imc.lab.motor_current"] = float(np.max(np.abs(m["motor.current"])))
    p = res["pump"]
    t = p["time"]
    h = float(t[1] - t[0])
    late = t > 2.0
    v["imc.lab.pump_pole"] = float(np.max(p["imc.rho_model"][late]))
    v["imc.lab.pump_pole_s"] = h * float(np.sum(p["imc.rho_model"][late] >= 1.0))
    v["imc.lab.pump_pole_pct"] = 100.0 * float(np.mean(p["imc.rho_model"][late] >= 1.0))
    ref, y = p["ref.y"], p["pump.y"]
    settle = 0.0
    for j in np.nonzero(np.diff(ref))[0] + 1:
        e = np.abs(ref[j:] - y[j:])[: int(round(8.0 / h))]
        out = np.nonzero(e > 0.05 * abs(ref[j] - ref[j - 1]))[0]
        settle = max(settle, h * (out[-1] + 1) if out.size else 0.0)
    v["imc.lab.pump_settle"] = settle
    p0 = simulate(S["imc_pump"], overrides=["imc.init_gain=0"], record=["pump.y", "daq_out.ao_out[1]"])
    v["imc.lab.pump_nogain_y"] = float(np.max(np.abs(p0["pump.y"])))
    v["imc.lab.pump_nogain_da"] = float(np.max(p0["daq_out.ao_out[1]"]))
    p5 = simulate(S["imc_pump"], overrides=["imc.L=5"], record=["imc.q[*]"])
    v["imc.lab.pump_L5_taps"] = float(np.max(np.abs(taps(p5, 10))))
    v["imc.lab.pump_L10_taps"] = float(np.max(np.abs(taps(p, 10))))
    drift = simulate(S["imc_heating"], variant="drift")
    g_off, _, _ = _dc_gains(res["heating"])
    g_on, levels, x1 = _dc_gains(drift)
    k_local = 0.85 * (1 - 0.05 * (x1 - 5.0))
    low = levels == 2.5
    v["imc.lab.dc_off"], v["imc.lab.dc_off_spread"] = float(np.mean(g_off)), float(np.ptp(g_off))
    v["imc.lab.dc_6"] = float(np.mean(g_on[levels == 6.0]))
    v["imc.lab.dc_25"] = float(np.mean(g_on[low]))
    v["imc.lab.dc_follow"] = float(np.max(np.abs(g_on[~low] - k_local[~low])))
    v["imc.lab.dc_low_pct"] = 100.0 * float(np.max(np.abs(g_on[low] / k_local[low] - 1.0)))
    v["imc.lab.offset_25"] = 2.5 - float(np.mean(drift["heater.y"][np.searchsorted(drift["time"], [99.9, 199.9])]))
    a_end = estimates(res["heating"])[-1]
    v["imc.lab.heating_sum_a"] = float(1 + a_end[0] + a_end[1])
    a, _, _ = pt326_discrete(0.85, 0.4, 0.15, 0.2, 0.1)
    v["imc.lab.heating_sum_a_true"] = 1 + a[0] + a[1]
    if ctx.figures is not None:
        _fig_lab(ctx, [("nominal", res["heating"]), ("drift", drift)], "heater.y", "Figs. 9-12: heating process",
                 "temperature (V)", "imc_heating.png")
        _fig_lab(ctx, [("nominal", m)], "motor.v_tacho", "Figs. 14-15: DC motor speed", "tachometer (V)",
                 "imc_dcmotor.png")
        _fig_lab(ctx, [("nominal", p)], "pump.y", "Figs. 16-17: pump flow", "F/V output (V)", "imc_pump.png")
    return v


def _fig_lab(ctx, runs, out, title, unit, name):
    plt = _plt()
    fig, ax = plt.subplots(4, len(runs), figsize=(6 * len(runs), 10), squeeze=False)
    for j, (label, r) in enumerate(runs):
        t = r["time"]
        ax[0, j].plot(t, r["ref.y"], "k--", lw=1, label="set-point")
        ax[0, j].plot(t, r[out], lw=1, label="output")
        ax[0, j].set_ylabel(unit)
        ax[0, j].set_title(f"{title} ({label})")
        ax[0, j].legend(fontsize=7)
        ax[1, j].plot(t, r["imc.u"], lw=0.7, color="tab:green")
        ax[1, j].set_ylabel("control (V)")
        al = estimates(r)
        for i, lab in enumerate(("a1", "a2", "b0", "b1")):
            ax[2, j].plot(t, al[:, i], lw=0.9, label=lab)
        ax[2, j].legend(fontsize=7, ncol=4)
        ax[2, j].set_ylabel("estimated model")
        p = max(i for i in range(1, 32) if f"imc.q[{i}]" in r.dtype.names) - 1
        W = taps(r, p)
        for i in range(p + 1):
            ax[3, j].plot(t, W[:, i], lw=0.8)
        ax[3, j].set_ylabel(f"inverse taps q_0..q_{p}")
        ax[3, j].set_xlabel("time (s)")
    fig.tight_layout()
    _save(ctx, fig, name)


# ------------------------------------------------------------------ the delay L and the order p
SWEEP_L = (1, 2, 3, 4, 5, 6, 8, 10, 11, 12)
SWEEP_P = (2, 3, 4, 6, 9, 12, 16, 20)


@experiment("imc", "sweep", figures=("imc_sweep.png",), numbers={
    **{f"imc.sw.L{L}": ".3f" for L in (1, 5, 10, 12)},
    # the tap-count sweep's variances and tracking errors move in their third digit with the CPU's rounding
    **{f"imc.sw.var{p}": "~.3f" for p in (2, 4, 9, 16, 20)},
    **{f"imc.sw.rms{p}": "~.3f" for p in (2, 4, 9, 16, 20)},
    "imc.sw.p2_worse": ".0f", "imc.sw.p4_spread": ".0f", "imc.sw.a1_swing": ".2f", "imc.sw.a2_swing": "~.2f"})
def sweep(ctx):
    """Sec. 6 on the order p and the delay L (not in the paper).

    L on the NMP plant (p = 10, 4000 samples): rms(r(k-L) - y) over k >= 2000, with the least-squares floor
    for the figure.  p on the heating process with drift (L = 5), after 100 s: rms tracking and the relative
    change of the taps, max_k ||q(k) - mean q|| / ||mean q||.  Fig. 12's swing of the plant model: median over
    the set-point holds after the first of the range of a1 (a2) within the hold (p = 9).
    """
    S = ctx.ssps
    ours, floors = [], []
    for L in SWEEP_L:
        r = simulate(S["imc_nmp_sim"], overrides=[f"imc.L={L}", "imc.diag_every=0"],
                     record=["imc.r_delayed", "plant.y", "ref.y"])
        ours.append(rms((r["imc.r_delayed"] - r["plant.y"])[2000:]))
        floors.append(ls_tracking_floor(r["ref.y"], 10, L))
    v = {f"imc.sw.L{L}": o for L, o in zip(SWEEP_L, ours) if L in (1, 5, 10, 12)}
    track, var = {}, {}
    for p in SWEEP_P:
        r = simulate(S["imc_heating"], variant="drift", overrides=[f"imc.p={p}", "imc.diag_every=0"],
                     record=["imc.r_delayed", "heater.y", "ref.y", "imc.q[*]", "imc.a[*]"])
        s = r["time"] > 100.0
        W = taps(r, p)[s]
        wm = W.mean(axis=0)
        track[p] = rms((r["imc.r_delayed"] - r["heater.y"])[s])
        var[p] = float(np.linalg.norm(W - wm, axis=1).max() / np.linalg.norm(wm))
        if p == 9:
            t = r["time"]
            swings = [[np.ptp(r[f"imc.a[{i}]"][(t > e - 20.0) & (t <= e)]) for e in np.arange(40.0, t[-1] + 1e-9, 20.0)]
                      for i in (1, 2)]
            v["imc.sw.a1_swing"], v["imc.sw.a2_swing"] = (float(np.median(s_)) for s_ in swings)
    for p in (2, 4, 9, 16, 20):
        v[f"imc.sw.var{p}"], v[f"imc.sw.rms{p}"] = var[p], track[p]
    v["imc.sw.p2_worse"] = 100.0 * (track[2] / track[9] - 1.0)
    v["imc.sw.p4_spread"] = 100.0 * max(abs(track[p] / track[9] - 1.0) for p in (4, 16, 20))
    if ctx.figures is not None:
        plt = _plt()
        fig, ax = plt.subplots(1, 2, figsize=(11, 3.8))
        ax[0].semilogy(SWEEP_L, ours, "o-", label="adaptive IMC (rms r(k-L) - y)")
        ax[0].semilogy(SWEEP_L, floors, "s--", label="floor: best order-10 FIR inverse")
        ax[0].set_xlabel("L")
        ax[0].set_title("NMP plant, p = 10")
        ax[0].legend(fontsize=8)
        ax[1].plot(SWEEP_P, [track[p] for p in SWEEP_P], "o-", label="rms tracking error (V)")
        ax[1].plot(SWEEP_P, [var[p] for p in SWEEP_P], "s--", label="relative change of the taps")
        ax[1].set_xlabel("p")
        ax[1].set_title("heating process with drift, L = 5")
        ax[1].legend(fontsize=8)
        fig.tight_layout()
        _save(ctx, fig, "imc_sweep.png")
    return v
