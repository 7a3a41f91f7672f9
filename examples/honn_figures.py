"""Figures and numbers of Shafiq & Butt 2011 (HONN U-model IMC) from our loops.

Usage::

    python examples/honn_figures.py [--seeds 8] [--quick]

Writes to ``docs/figures/``:

* ``honn_hammerstein.png`` - Figs. 4-6: identification error, tracking, control;
* ``honn_dcmotor.png`` - Figs. 7-9: plant-model mismatch, speed tracking, a magnified view, voltage;
* ``honn_eq31.png`` - eq. (31): step reference and step output disturbance (Hammerstein, DC motor);
* ``honn_timing.png`` - the one-sample slip: Gauss-Seidel, Jacobi, Jacobi with ``delay = 2``;
* ``honn_scalar_comparison.png`` - Figs. 10-11: eq. (38) with backstepping and with the HONN-IMC;

and prints the numbers quoted in ``docs/reproduction.md``: MSEs per window, the
seed spread of the eq. (38) comparison (``--seeds``, about 20 s of simulation
per seed), and the Hammerstein loop with a wide input range.  ``--quick`` skips
the seed studies.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
FIG = ROOT / "docs" / "figures"


def win(r, t0, t1):
    t = r["time"]
    return (t >= t0 - 1e-9) & (t <= t1 + 1e-9)


def mse(r, ref, out, t0=0.0, t1=np.inf):
    m = win(r, t0, t1)
    return float(np.mean((r[ref][m] - r[out][m]) ** 2))


def sim(ssps, loop, **kw):
    from aicosim.errors import SimulationError
    from aicosim.stepping import simulate

    try:
        return simulate(ssps[loop], **kw)
    except SimulationError as e:
        print(f"  {loop} {kw}: {e}")
        return None


def fig_tracking(plt, r, ref, out, ctrl, eps, title, ylab, ulab, path, zoom=None):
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
        m = win(r, *zoom)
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
    fig.savefig(path, dpi=110)
    plt.close(fig)
    print(f"wrote {path.relative_to(ROOT)}")


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=8, help="seeds for the eq. (38) spread")
    ap.add_argument("--quick", action="store_true", help="skip the seed studies")
    args = ap.parse_args(argv)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from aicosim.building import build

    ssps = build(ROOT).ssps
    FIG.mkdir(parents=True, exist_ok=True)

    # ------------------------------------------------------------------ Hammerstein, Figs. 4-6
    hh = sim(ssps, "honn_hammerstein")
    fig_tracking(plt, hh, "ref.y", "plant.y", "honn.u", "honn.eps",
                 "SB11 Figs. 4-6: Hammerstein plant (eqs. 32-33), HONN U-model IMC, Ts = 10 ms",
                 "y", "u", FIG / "honn_hammerstein.png")
    lag = float(np.mean(np.diff(hh["ref.y"])[win(hh, 30, 60)[1:]] ** 2))
    print(f"Hammerstein: MSE whole {mse(hh, 'ref.y', 'plant.y'):.3g}, 30-60 s "
          f"{mse(hh, 'ref.y', 'plant.y', 30, 60):.3g} (one-sample lag alone {lag:.3g}); "
          f"eps rms 30-60 s {np.sqrt(np.mean(hh['honn.eps'][win(hh, 30, 60)] ** 2)):.3g}")

    # ------------------------------------------------------------------ DC motor, Figs. 7-9
    dc = sim(ssps, "honn_dcmotor")
    fig_tracking(plt, dc, "ref.y", "motor.y", "honn.u", "honn.eps",
                 "SB11 Figs. 7-9: DC motor speed (eq. 34, rebuilt K1..K5), HONN U-model IMC, Ts = 10 ms",
                 "speed (rad/s)", "v_a (V)", FIG / "honn_dcmotor.png", zoom=(40.0, 40.5))
    lag = float(np.mean(np.diff(dc["ref.y"])[win(dc, 30, 60)[1:]] ** 2))
    print(f"DC motor: MSE whole {mse(dc, 'ref.y', 'motor.y'):.3g}, 30-60 s "
          f"{mse(dc, 'ref.y', 'motor.y', 30, 60):.3g} (one-sample lag alone {lag:.3g}); "
          f"eps rms 30-60 s {np.sqrt(np.mean(dc['honn.eps'][win(dc, 30, 60)] ** 2)):.3g} rad/s")

    # ------------------------------------------------------------------ eq. (31)
    fig, ax = plt.subplots(2, 2, figsize=(11, 5.5))
    for j, (loop, out, lab) in enumerate((("honn_hammerstein", "plant.y", "Hammerstein y"),
                                          ("honn_dcmotor", "motor.y", "DC motor speed (rad/s)"))):
        r = sim(ssps, loop, variant="step_disturbance")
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
        m = win(r, 35, 39.99)
        print(f"eq. (31) {loop}: y/r - 1 before the disturbance {np.max(np.abs(r[out][m] / r['ref.y'][m] - 1)):.2g}; "
              f"|r - y| 55-60 s {np.max(np.abs((r['ref.y'] - r[out])[win(r, 55, 60)])):.2g}")
    fig.suptitle("SB11 eq. (31): DC gain one, step disturbance rejected", fontsize=11)
    fig.tight_layout()
    fig.savefig(FIG / "honn_eq31.png", dpi=110)
    plt.close(fig)
    print(f"wrote {(FIG / 'honn_eq31.png').relative_to(ROOT)}")

    # ------------------------------------------------------------------ timing: the one-sample slip
    runs = [("Gauss-Seidel, delay = 1 (the loop)", dict(stop_time=30)),
            ("Jacobi, delay = 1 (one-sample slip)", dict(stop_time=30, algorithm="jacobi")),
            ("Jacobi, delay = 2 (slip declared)", dict(stop_time=30, algorithm="jacobi", overrides=["honn.delay=2"])),
            ("Gauss-Seidel, delay = 2 (wrong)", dict(stop_time=30, overrides=["honn.delay=2"]))]
    fig, ax = plt.subplots(len(runs), 1, figsize=(8, 8), sharex=True)
    for a, (lab, kw) in zip(ax, runs):
        r = sim(ssps, "honn_hammerstein", **kw)
        a.plot(r["time"], r["ref.y"], "k--", lw=1.0)
        a.plot(r["time"], r["plant.y"], lw=0.8)
        a.set_ylim(0, 4)
        a.set_title(f"{lab}: MSE 20-30 s = {mse(r, 'ref.y', 'plant.y', 20, 30):.3g}", fontsize=9)
        print(f"timing, {lab}: MSE 20-30 s {mse(r, 'ref.y', 'plant.y', 20, 30):.3g}")
    ax[-1].set_xlabel("time (s)")
    fig.suptitle("Hammerstein loop: the U-model needs the true u -> y delay", fontsize=11)
    fig.tight_layout()
    fig.savefig(FIG / "honn_timing.png", dpi=110)
    plt.close(fig)
    print(f"wrote {(FIG / 'honn_timing.png').relative_to(ROOT)}")

    # ------------------------------------------------------------------ Sec. 5, Figs. 10-11
    bs = sim(ssps, "backstepping_scalar")
    hn = sim(ssps, "honn_scalar")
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
    fig.savefig(FIG / "honn_scalar_comparison.png", dpi=110)
    plt.close(fig)
    print(f"wrote {(FIG / 'honn_scalar_comparison.png').relative_to(ROOT)}")
    windows = [(0, 100), (10, 65), (50, 100), (80, 100)]
    for name, r in (("backstepping", bs), ("HONN-IMC seed 1", hn)):
        print(f"eq. (38) {name}: " + ", ".join(f"MSE {a}-{b} s {mse(r, 'ref.y', 'plant.y', a, b):.3g}"
                                               for a, b in windows))
    print(f"eq. (38) HONN-IMC: input at a limit {100 * np.mean(hn['honn.limited']):.0f} % of the samples")

    if args.quick:
        return
    print("\neq. (38) HONN-IMC over seeds (input range +-0.5 and +-1):")
    for lim in (0.5, 1.0):
        for seed in range(1, args.seeds + 1):
            r = sim(ssps, "honn_scalar", overrides=[f"honn.seed={seed}", f"honn.u_min={-lim}", f"honn.u_max={lim}"])
            if r is None:
                continue
            print(f"  +-{lim:g} seed {seed}: " + ", ".join(f"{a}-{b} s {mse(r, 'ref.y', 'plant.y', a, b):.3g}"
                                                         for a, b in windows)
                  + f", at a limit {100 * np.mean(r['honn.limited']):.0f} %")
    print("\nHammerstein with a wide input range [-10, 10] (the inverse may jump past the maximum of x(u)):")
    for seed in (1, 2, 3):
        r = sim(ssps, "honn_hammerstein", overrides=[f"honn.seed={seed}", "honn.u_min=-10", "honn.u_max=10"])
        if r is not None:
            print(f"  seed {seed}: MSE whole {mse(r, 'ref.y', 'plant.y'):.3g}, 30-60 s {mse(r, 'ref.y', 'plant.y', 30, 60):.3g}")


if __name__ == "__main__":
    main()
    from aicosim.fmi import exit_process  # pythonfmu FMUs may abort a normal exit

    exit_process()
