"""Figures and numbers of Ali et al. 2010 (U-model LFFC) from our FMUs: docs/figures/lffc_*.png.

Runs every loop of the paper at its default stop time (heat exchanger 300 s, robot 60 s) and writes

* ``lffc_<loop>.png``: the loop's own plot (the paper's kind: reference and output per channel,
  control, error, and the loop's extra panels), for Figs. 4, 5, 9-12, the PI baseline, the
  well-identified model and the four Fig. 13 schemes;
* ``lffc_heatex_learning.png``: the tracking MSE in 15 s windows over the run for the PI alone,
  the LFFC with constant and adaptive rate and the well-identified model;
* ``lffc_robot_load.png``: MSE per 3 s hold over the run for PID and LFFC + PID, with and
  without the varying load (strings attached at 20 s);
* ``lffc_fig13.png``: the Fig. 13 bar chart, MSE of every scheme under the varying load.

It prints the numbers docs/reproduction.md quotes.  Usage: ``python examples/lffc_figures.py``.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from aicosim.building import build  # noqa: E402
from aicosim.metrics import compute  # noqa: E402
from aicosim.plotting import plot_result, read_plot_spec  # noqa: E402
from aicosim.stepping import simulate  # noqa: E402

FIG = ROOT / "docs" / "figures"
HX = ["lffc_heatex_pi", "lffc_heatex_const", "lffc_heatex_adaptive", "lffc_heatex_oracle"]
ROBOT = ["robot_pid_noload", "robot_pid_load", "robot_lffc_noload", "robot_lffc_load", "robot_npid_load",
         "robot_apd_load", "robot_aic_load", "robot_uimc_load"]
LABELS = {"robot_pid_load": "PID", "robot_lffc_load": "U-model LFFC\n+ PID", "robot_npid_load": "nonlinear\nPID",
          "robot_apd_load": "adaptive PD", "robot_aic_load": "adaptive\ninverse control",
          "robot_uimc_load": "U-model IMC"}


def hx_mse(r, window="all"):
    return [compute(r, f"mse:{window}", f"ref.r[{i}]", f"plant.y_true[{i}]") for i in (1, 2)]


def robot_mse(r, window="all"):
    return [compute(r, f"mse:{window}", f"kin.theta_d[{i}]", f"arm.theta[{i}]") for i in (1, 2)]


def windows(r, ref, out, width):
    t = r["time"]
    edges = np.arange(0.0, t[-1] + 1e-9, width)
    mids, vals = [], []
    for a, b in zip(edges[:-1], edges[1:]):
        m = (t > a + 1e-9) & (t <= b + 1e-9)
        e = sum((r[f"{ref}[{i}]"][m] - r[f"{out}[{i}]"][m]) ** 2 for i in (1, 2))
        mids.append(0.5 * (a + b))
        vals.append(float(np.mean(e)))
    return np.array(mids), np.array(vals)


def main():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    report = build(ROOT)
    FIG.mkdir(parents=True, exist_ok=True)
    results = {}
    for loop in HX + ROBOT:
        ssp = report.ssps[loop]
        r = simulate(ssp)
        results[loop] = r
        src = ROOT / "ssp" / loop / "SystemStructure.ssd"
        plot_result(r, FIG / f"lffc_{loop.removeprefix('lffc_')}.png", read_plot_spec(src))
        if loop in HX:
            print(f"{loop:24s} MSE y1, y2 (whole run): {np.round(hx_mse(r), 3)}   last half: "
                  f"{np.round(hx_mse(r, 'last-half'), 3)}")
        else:
            print(f"{loop:24s} MSE joint 1, 2 (whole run): {np.round(robot_mse(r), 5)}   20-60 s: "
                  f"{np.round(robot_mse(r, '20-60'), 5)}")
    for k in ("lffc_heatex_const", "lffc_heatex_adaptive"):
        g = results[k]["lffc.loop_gain"][2:]
        print(f"{k}: (N) = max |1 - mu |y'|| = {g.max():.3f}; rate range [{results[k]['lffc.mu_t'][2:].min():.3g}, "
              f"{results[k]['lffc.mu_t'][2:].max():.3g}]")

    # heat exchanger: learning over the run
    fig, ax = plt.subplots(figsize=(9, 4.2))
    for loop, lab in zip(HX, ["PI alone", "LFFC, mu = 0.05 (Fig. 4)", "LFFC, adaptive mu (Fig. 5)",
                              "well-identified model"]):
        t, v = windows(results[loop], "ref.r", "plant.y_true", 15.0)
        ax.semilogy(t, v, "o-", ms=3, label=lab)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("MSE y1 + y2 over 15 s windows")
    ax.set_title("A10 heat exchanger: tracking error over the run (20 dB noise, error of the noise-free output)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(FIG / "lffc_heatex_learning.png", dpi=110)
    plt.close(fig)

    # heat exchanger: Figs. 4 and 5 zoomed, first and last 30 s
    fig, axes = plt.subplots(4, 2, figsize=(11, 9), sharey="row")
    for row, (loop, ch) in enumerate([("lffc_heatex_const", 1), ("lffc_heatex_const", 2),
                                      ("lffc_heatex_adaptive", 1), ("lffc_heatex_adaptive", 2)]):
        r = results[loop]
        t = r["time"]
        for col, (a, b) in enumerate([(0.0, 30.0), (t[-1] - 30.0, t[-1])]):
            ax = axes[row, col]
            m = (t >= a) & (t <= b)
            ax.plot(t[m], r[f"plant.y[{ch}]"][m], color="0.75", lw=0.6, label="measured (20 dB)")
            ax.plot(t[m], r[f"plant.y_true[{ch}]"][m], "C0", lw=0.9, label="output")
            ax.plot(t[m], r[f"ref.r[{ch}]"][m], "k--", lw=1.0, label="reference")
            ax.set_ylim(-15, 55 if ch == 1 else 40)
            if col == 0:
                ax.set_ylabel(f"{'Fig. 4 const' if 'const' in loop else 'Fig. 5 adaptive'}\ny{ch}")
            if row == 3:
                ax.set_xlabel("time (s)")
    axes[0, 0].legend(fontsize=7, loc="upper right")
    fig.suptitle("A10 Figs. 4-5 with our FMUs: heat exchanger with the LFFC, first and last 30 s of 300 s")
    fig.tight_layout()
    fig.savefig(FIG / "lffc_heatex_tracking.png", dpi=110)
    plt.close(fig)

    # robot: PID and LFFC with and without the varying load
    fig, ax = plt.subplots(figsize=(9, 4.2))
    for loop, style in zip(ROBOT[:4], ["C0-", "C0--", "C1-", "C1--"]):
        t, v = windows(results[loop], "kin.theta_d", "arm.theta", 3.0)
        ax.semilogy(t, v, style, marker="o", ms=3, label=loop.replace("robot_", ""))
    ax.axvline(20.0, color="gray", lw=0.8)
    ax.text(20.3, ax.get_ylim()[1] * 0.5, "strings attached (load loops)", fontsize=8, color="gray")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("MSE joint 1 + 2 per 3 s hold (rad^2)")
    ax.set_title("A10 2-link robot: PID and LFFC + PID, no load and varying load")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(FIG / "lffc_robot_load.png", dpi=110)
    plt.close(fig)

    # Fig. 13: MSE bar chart under the varying load
    names = ["robot_pid_load", "robot_npid_load", "robot_apd_load", "robot_aic_load", "robot_uimc_load",
             "robot_lffc_load"]
    vals = [sum(robot_mse(results[n])) for n in names]
    print("Fig. 13 (varying load), MSE joint 1 + joint 2 over 60 s:")
    for n, v in zip(names, vals):
        print(f"  {LABELS[n].replace(chr(10), ' '):28s} {v:.5f}")
    fig, ax = plt.subplots(figsize=(8, 4.2))
    bars = ax.bar(range(len(names)), vals, color=["C0", "C2", "C4", "C5", "C3", "C1"])
    ax.set_yscale("log")
    ax.set_xticks(range(len(names)))
    ax.set_xticklabels([LABELS[n] for n in names], fontsize=8)
    for b, v in zip(bars, vals):
        ax.text(b.get_x() + b.get_width() / 2, v * 1.1, f"{v:.4f}", ha="center", fontsize=8)
    ax.set_ylabel("MSE (rad^2), joints 1 + 2, 60 s")
    ax.set_title("A10 Fig. 13 with our FMUs: MSE under varying load (strings from 20 s)")
    fig.tight_layout()
    fig.savefig(FIG / "lffc_fig13.png", dpi=110)
    plt.close(fig)
    print(f"figures written to {FIG}")


if __name__ == "__main__":
    main()
    from aicosim.fmi import exit_process  # pythonfmu FMUs may abort a normal exit

    exit_process()
