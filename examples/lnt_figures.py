"""Figures and numbers of the LNT simulation examples (Aftab & Shafiq 2015, Secs. 4-5) from our FMUs.

    python examples/lnt_figures.py            # all figures into docs/figures/lnt_*.png (about 10 min)
    python examples/lnt_figures.py --quick    # 40 s runs instead of 200 s (about 2 min)

Every curve comes from the built FMUs and loops (``aicosim build`` first is done here), run by our
master.  The script prints the numbers quoted in docs/reproduction.md (section "LNT simulations").
Figures:

* lnt_fig6_arm_open_loop.png  -- Fig. 6: arm free response near 0 and near pi, without and with K = 3
* lnt_fig12_map_step.png      -- Figs. 12-13: unit-step response of eq. (21), u against y in Ex. 2
* lnt_ex1_paper.png           -- Ex. 1 with the paper's parameters: the divergence
* lnt_ex1.png                 -- Figs. 8-10: LNT (variants stable and tuned) against GDNN on Ex. 1
* lnt_ex2.png                 -- Figs. 14-16: LNT against GDNN on Ex. 2 (noisy and noise-free output)
* lnt_rem42.png               -- Fig. 4: LNT against the linear adaptive filter (eqs. 9, 11) on eq. (18)
* lnt_fig11_sigma_x.png       -- Fig. 11: sigma = max|e| / max|r| over x from 0.01 to 10 (Ex. 1, tuned)
"""
from __future__ import annotations

import argparse
import math
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from aicosim import metrics  # noqa: E402
from aicosim.building import build  # noqa: E402
from aicosim.errors import SimulationError  # noqa: E402
from aicosim.ssdwrite import Comp, write_loop  # noqa: E402
from aicosim.stepping import simulate  # noqa: E402
from aicosim.controllers.lnt import LNT  # noqa: E402

FIG = ROOT / "docs" / "figures"


def m(r, spec, out, ref="ref.y"):
    return metrics.compute(r, spec, ref, out)


def summary(label, r, out):
    s = {k: m(r, f"{k}:last-half", out) for k in ("rms", "max", "sigma")}
    print(f"  {label:34s} rms {s['rms']:.4g}  max {s['max']:.4g}  sigma {s['sigma']:.4g}   (last half)")
    return s


def open_loop(b, tmp, name, comps, conns, stop, step):
    folder = write_loop(Path(tmp) / name, name, comps, conns, stop=stop, step=step)
    (folder / "resources").mkdir(exist_ok=True)
    for c in {c.fmu for c in comps}:
        shutil.copy(b.fmus[c], folder / "resources" / f"{c}.fmu")
    return simulate(folder)


def fig6_and_12(b, tmp):
    fig, ax = plt.subplots(1, 3, figsize=(13, 3.4))
    for y0 in (0.5, 3.0):
        r = open_loop(b, tmp, f"arm_free_{y0}", [Comp("arm", "SingleLinkArm", ["u"], ["y"], {"y0": y0})], [],
                      stop=20.0, step=1e-3)
        ax[0].plot(r["time"], r["arm.y"], label=f"y(0) = {y0}")
        fb = [Comp("zero", "SineSource", outputs=["y"]),
              Comp("fb", "OutputFeedback", ["u", "y"], ["u_new"], {"gain": 1.0, "K": 3.0}),
              Comp("arm", "SingleLinkArm", ["u"], ["y"], {"y0": y0})]
        r = open_loop(b, tmp, f"arm_fb_{y0}", fb, [("zero.y", "fb.u"), ("arm.y", "fb.y"), ("fb.u_new", "arm.u")],
                      stop=20.0, step=1e-3)
        ax[1].plot(r["time"], r["arm.y"], label=f"y(0) = {y0}")
    ax[0].set_title("(a) open loop, u = 0 (pi is unstable)", fontsize=9)
    ax[1].set_title("(b) with u_new = u - 3 y, u = 0", fontsize=9)
    step = [Comp("u", "SineSource", outputs=["y"], params={"step_time": 0.0, "step_value": 1.0}),
            Comp("fb", "OutputFeedback", ["u", "y"], ["u_new"], {"gain": 1.0, "K": 3.0}),
            Comp("arm", "SingleLinkArm", ["u"], ["y"])]
    r = open_loop(b, tmp, "arm_step", step, [("u.y", "fb.u"), ("arm.y", "fb.y"), ("fb.u_new", "arm.u")],
                  stop=20.0, step=1e-3)
    t, y = r["time"], r["arm.y"]
    yss = y[-1]
    t05, t95 = t[np.argmax(y >= 0.05 * yss)], t[np.argmax(y >= 0.95 * yss)]
    t10, t90 = t[np.argmax(y >= 0.1 * yss)], t[np.argmax(y >= 0.9 * yss)]
    ax[2].plot(t, y)
    ax[2].axhline(yss, color="gray", lw=0.6)
    ax[2].set_title(f"(b') unit step: y_SYS = {yss:.4f} rad, rise 5-95 % {t95 - t05:.3f} s", fontsize=9)
    print(f"Fig. 6(b): stabilised arm unit step: y_SYS = {yss:.5f} rad, rise 10-90 % {t90 - t10:.3f} s, "
          f"5-95 % {t95 - t05:.3f} s, beta_C (eq. 17) = {(t95 - t05) / yss:.3f} (5-95) / "
          f"{(t90 - t10) / yss:.3f} (10-90); paper 0.7 / 0.25 = 2.8")
    for a in ax:
        a.set_xlabel("time (s)")
        a.legend(fontsize=7) if a.get_legend_handles_labels()[0] else None
    ax[0].set_ylabel("arm angle y (rad)")
    fig.suptitle("LNT Fig. 6 from our FMUs: single-link arm, eq. (19)", fontsize=10)
    fig.tight_layout()
    fig.savefig(FIG / "lnt_fig6_arm_open_loop.png", dpi=110)
    plt.close(fig)

    r = open_loop(b, tmp, "map_step", [Comp("u", "SineSource", outputs=["y"], params={"step_time": 0.0, "step_value": 1.0}),
                                       Comp("plant", "NoisyNonlinearMap", ["u"], ["y", "rho"], {"noise": 0.0})],
                  [("u.y", "plant.u")], stop=0.03, step=1e-3)
    fig, ax = plt.subplots(1, 2, figsize=(10, 3.4))
    ax[0].plot(r["time"] * 1e3, r["plant.rho"], "o-", ms=3)
    ax[0].axhline(r["plant.rho"][-1], color="gray", lw=0.6)
    ax[0].set_xlabel("time (ms)")
    ax[0].set_title(f"Fig. 12: unit step of eq. (21), DC gain {r['plant.rho'][-1]:.4f}", fontsize=9)
    print(f"Fig. 12: map unit step: first samples {np.round(r['plant.rho'][:6], 4)}, DC gain "
          f"{r['plant.rho'][-1]:.5f}; t_SYS = 3.6426/6 T = {3.6426 / 6 * 1e-3 * 1e3:.3f} ms, "
          f"beta_C = {3.6426 / 6 * 1e-3 / r['plant.rho'][-1]:.3g} (paper 0.00016)")
    fig.tight_layout()
    return fig, ax


def ex1(b, stop, quick):
    S = b.ssps
    print("Ex. 1 (arm), paper parameters beta_C = 2.8, beta_E = 0.985:")
    try:
        simulate(S["lnt_ex1_arm"], stop_time=stop)
        paper = None
    except SimulationError as e:
        paper = e.result
        print(f"  diverges: {str(e).splitlines()[0]} ... {str(e).splitlines()[-1].strip()}")
    for ordering in (1, 2):
        try:
            simulate(S["lnt_ex1_arm"], stop_time=stop, overrides=[f"lnt.ordering={ordering}"])
            print(f"  ordering {ordering}: no divergence")
        except SimulationError as e:
            print(f"  ordering {ordering}: diverges at t = {e.time:.3f} s ({e.component})")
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
    fig.savefig(FIG / "lnt_ex1_paper.png", dpi=110)
    plt.close(fig)

    res = {"stable": simulate(S["lnt_ex1_arm"], stop_time=stop, variant="stable"),
           "tuned": simulate(S["lnt_ex1_arm"], stop_time=stop, variant="tuned"),
           "gdnn": simulate(S["gdnn_ex1_arm"], stop_time=stop),
           "gdnn_slow": simulate(S["gdnn_ex1_arm"], stop_time=stop, variant="slow")}
    s = {k: summary(f"Ex. 1 {k}", r, "arm.y") for k, r in res.items()}
    for g in ("gdnn", "gdnn_slow"):
        print(f"  {g} / LNT rms: {s[g]['rms'] / s['tuned']['rms']:.3g} (tuned), "
              f"{s[g]['rms'] / s['stable']['rms']:.3g} (stable); paper about 10")
    for k in ("stable", "tuned"):
        r = res[k]
        h = len(r) // 2
        eE, eC = r["lnt.e_E"][h:], r["lnt.e_C"][h:]
        print(f"  {k}: e_C(k-1)/e_E(k) slope {eE @ eC / (eE @ eE):.5g}; max |u_C - u_E| (last half) "
              f"{np.max(np.abs(r['lnt.u_C'][h:] - r['lnt.u_E'][h:])):.3g}; max |u| {np.max(np.abs(r['lnt.u'])):.3g}")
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
    fig.suptitle("LNT Figs. 8-10 from our FMUs: Ex. 1, single-link arm" + (" (40 s runs)" if quick else ""),
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(FIG / "lnt_ex1.png", dpi=100)
    plt.close(fig)
    return res


def ex2(b, stop, quick, fig12):
    S = b.ssps
    res = {"lnt": simulate(S["lnt_ex2_map"], stop_time=stop), "gdnn": simulate(S["gdnn_ex2_map"], stop_time=stop)}
    print("Ex. 2 (noisy map), paper parameters:")
    s = {k: summary(f"Ex. 2 {k}, noisy y", r, "plant.y") for k, r in res.items()}
    s0 = {k: summary(f"Ex. 2 {k}, noise-free rho", r, "plant.rho") for k, r in res.items()}
    print(f"  GDNN / LNT rms: {s['gdnn']['rms'] / s['lnt']['rms']:.3g} (y), "
          f"{s0['gdnn']['rms'] / s0['lnt']['rms']:.3g} (rho)")
    r = res["lnt"]
    h = len(r) // 2
    eE, eC = r["lnt.e_E"][h:], r["lnt.e_C"][h:]
    print(f"  e_C(k-1)/e_E(k) slope {eE @ eC / (eE @ eE):.5g} (-1/sqrt(beta_C) = {-1 / math.sqrt(0.00016):.5g}, "
          f"gamma = {math.sqrt(0.75 / 0.00016):.4g}); corr(e_C(k), e_E(k)) = {np.corrcoef(eE[:-1], eC[1:])[0, 1]:.3f}")
    fax = fig12[1]
    fax[1].plot(r["lnt.u"], r["plant.y"], ".", ms=0.5)
    fax[1].set_xlabel("u")
    fax[1].set_ylabel("y")
    same = np.mean(np.sign(r["lnt.u"][h:]) == np.sign(r["plant.rho"][h:]))
    fax[1].set_title(f"Fig. 13: u against y in the LNT loop (same sign in {100 * same:.1f} % of the last half)",
                     fontsize=9)
    fig12[0].savefig(FIG / "lnt_fig12_map_step.png", dpi=110)
    plt.close(fig12[0])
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
    fig.suptitle("LNT Figs. 14-16 from our FMUs: Ex. 2, noisy nonlinear plant" + (" (40 s runs)" if quick else ""),
                 fontsize=10)
    fig.tight_layout()
    fig.savefig(FIG / "lnt_ex2.png", dpi=100)
    plt.close(fig)


def rem42(b, stop, quick):
    S = b.ssps
    uC0, uE0 = LNT(beta_C=0.65, beta_E=0.985, seed=1).initial_outputs
    res = {"lnt": simulate(S["lnt_rem42_linear"], stop_time=stop),
           "laf": simulate(S["laf_rem42_linear"], stop_time=stop),
           "laf_matched": simulate(S["laf_rem42_linear"], stop_time=stop,
                                   overrides=[f"laf.u_C0={uC0!r}", f"laf.u_E0={uE0!r}"])}
    print("Remark 4.2 (eq. 18), beta_C = 0.65, beta_E = 0.985:")
    for k, r in res.items():
        summary(f"Rem. 4.2 {k}", r, "plant.y")
    a, c, d = res["lnt"], res["laf"], res["laf_matched"]
    t = a["time"]
    first = t <= 20
    tv = lambda u: float(np.sum(np.abs(np.diff(u[first]))))
    print(f"  first 20 s: TV(u) LNT {tv(a['lnt.u']):.3g}, LAF {tv(c['laf.u']):.3g}; max|e| LNT "
          f"{np.max(np.abs((a['ref.y'] - a['plant.y'])[first])):.3g}, LAF "
          f"{np.max(np.abs((c['ref.y'] - c['plant.y'])[first])):.3g}")
    print(f"  max |u_LNT - u_LAF|: {np.max(np.abs(a['lnt.u'] - c['laf.u'])):.3g} (LAF from zero), "
          f"{np.max(np.abs(a['lnt.u'] - d['laf.u'])):.3g} (LAF from the LNT's initial outputs)")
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
    fig.suptitle("LNT Fig. 4 from our FMUs: eq. (18); the two controllers differ only by their initial outputs"
                 + (" (40 s runs)" if quick else ""), fontsize=10)
    fig.tight_layout()
    fig.savefig(FIG / "lnt_rem42.png", dpi=100)
    plt.close(fig)


def fig11(b, stop, quick):
    xs = [0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0]
    s_all, s_half = [], []
    for x in xs:
        r = simulate(b.ssps["lnt_ex1_arm"], stop_time=stop, variant="tuned", overrides=[f"lnt.x={x}"])
        s_all.append(m(r, "sigma", "arm.y"))
        s_half.append(m(r, "sigma:last-half", "arm.y"))
    print("Fig. 11 (Ex. 1, tuned): x, sigma over the run, sigma over the last half")
    for x, a, h in zip(xs, s_all, s_half):
        print(f"  x = {x:5g}: sigma {a:.5g}   last half {h:.6g}")
    fig, ax = plt.subplots(figsize=(6, 3.6))
    ax.semilogx(xs, s_all, "o-", label="whole run")
    ax.semilogx(xs, s_half, "s-", label="last half")
    ax.set_xlabel("excitation x")
    ax.set_ylabel("sigma = max|e| / max|r|")
    ax.legend(fontsize=8)
    ax.set_title("LNT Fig. 11 from our FMUs (Ex. 1, variant tuned): x acts only through\n"
                 "the initial network outputs", fontsize=9)
    fig.tight_layout()
    fig.savefig(FIG / "lnt_fig11_sigma_x.png", dpi=110)
    plt.close(fig)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="40 s runs instead of 200 s")
    args = ap.parse_args()
    stop = 40.0 if args.quick else 200.0
    FIG.mkdir(parents=True, exist_ok=True)
    t0 = time.time()
    b = build(ROOT)
    with tempfile.TemporaryDirectory() as tmp:
        f12 = fig6_and_12(b, tmp)
    ex1(b, stop, args.quick)
    ex2(b, stop, args.quick, f12)
    rem42(b, stop, args.quick)
    fig11(b, stop, args.quick)
    print(f"done in {time.time() - t0:.0f} s; figures in {FIG}")


if __name__ == "__main__":
    main()
    from aicosim.fmi import exit_process  # pythonfmu FMUs may abort a normal exit

    exit_process()
