"""Figures of Shafiq 2005 (adaptive IMC) from our FMU loops, and the numbers behind them.

Usage::

    python examples/imc_figures.py            # writes docs/figures/imc_*.png, prints the numbers

Figures (the paper's numbers in brackets):

* ``imc_nmp.png``       - Sec. 5 [Figs. 3-7]: r(k-L) and y, control, estimates, inverse taps,
                          roots of D(z) in the z-plane
* ``imc_heating.png``   - Sec. 6 [Figs. 9-12]: heating process, drift off and on
* ``imc_dcmotor.png``   - Sec. 6 [Figs. 14-15]: DC motor speed and control
* ``imc_pump.png``      - Sec. 6 [Figs. 16-17]: pump flow and control
* ``imc_disturbance.png`` - App. A: estimates under white noise and a narrow-band disturbance,
                          with and without the disturbance filter
* ``imc_sweep.png``     - the delay L (NMP plant) and the order p (heating) against tracking
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

FIG = ROOT / "docs" / "figures"
TRUE = np.array([0.5, 0.1, 1.0, 1.2])


def rms(x):
    return float(np.sqrt(np.mean(np.square(x))))


def estimates(r):
    return np.column_stack([r[f"imc.{k}"] for k in ("a[1]", "a[2]", "b[1]", "b[2]")])


def taps(r, p):
    return np.column_stack([r[f"imc.q[{i}]"] for i in range(1, p + 2)])


def d_roots(r, k, A=(1.0, 0.5, 0.1), B=(1.0, 1.2), p=10):
    from aicosim.controllers.imc import closed_loop_polynomial

    al = estimates(r)[k]
    D = closed_loop_polynomial(np.array(A), np.array(B), 1, np.r_[1.0, al[:2]], al[2:], 1, taps(r, p)[k])
    return np.roots(D)


def nmp_figure(plt, ssps):
    from aicosim.stepping import simulate
    from test_imc_core import ls_tracking_floor

    r = simulate(ssps["imc_nmp_sim"])
    t = r["time"]
    e = r["imc.r_delayed"] - r["plant.y"]
    fl = ls_tracking_floor(r["ref.y"], 10, 5)
    print(f"NMP (Sec. 5): rms e over k >= 2000 = {rms(e[2000:]):.4f}, floor of an order-10 inverse with L = 5 "
          f"= {fl:.4f}; estimates at the end {np.round(estimates(r)[-1], 5)}; max |u| = "
          f"{np.max(np.abs(r['imc.u'])):.3f}; max rho after k = 40: {np.max(r['imc.rho'][40:]):.3f}")
    fig, ax = plt.subplots(3, 2, figsize=(11, 10))
    w = t <= 300
    ax[0, 0].plot(t[w], r["imc.r_delayed"][w], "k--", lw=1, label="r(k-L)")
    ax[0, 0].plot(t[w], r["plant.y"][w], lw=1, label="y(k)")
    ax[0, 0].set_title("Fig. 3: desired output and plant output (first 300 samples)")
    ax[0, 0].legend(fontsize=7)
    w2 = t >= 3800
    ax[0, 1].plot(t[w2], r["imc.r_delayed"][w2], "k--", lw=1, label="r(k-L)")
    ax[0, 1].plot(t[w2], r["plant.y"][w2], lw=1, label="y(k)")
    ax[0, 1].set_title(f"Fig. 3 (end): rms error {rms(e[2000:]):.3f}, floor {fl:.3f}")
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
        z = d_roots(r, k)
        ax[2, 1].plot(z.real, z.imag, ".", ms=2, color=plt.cm.viridis(k / len(t)))
    z = d_roots(r, 0)
    ax[2, 1].plot(z.real, z.imag, "rx", ms=4, label="k = 0")
    ax[2, 1].set_aspect("equal")
    ax[2, 1].legend(fontsize=7)
    ax[2, 1].set_title("Fig. 7: zeros of D(z), k = 40 .. 4000 (dark to light)")
    for a in ax[:2].flat:
        a.set_xlabel("k")
    fig.tight_layout()
    fig.savefig(FIG / "imc_nmp.png", dpi=110)
    plt.close(fig)


def lab_figure(plt, ssps, loop, out, title, unit, name, variant=None, extra=None):
    from aicosim.stepping import simulate

    runs = [(variant, simulate(ssps[loop], variant=variant))]
    if extra:
        runs.append((extra, simulate(ssps[loop], variant=extra)))
    fig, ax = plt.subplots(4, len(runs), figsize=(6 * len(runs), 10), squeeze=False)
    for j, (v, r) in enumerate(runs):
        t = r["time"]
        e = r["ref.y"] - r[out]
        label = v or "nominal"
        print(f"{title} [{label}]: rms(r - y) = {rms(e):.4f} V, rms(r(k-L) - y) = "
              f"{rms(r['imc.r_delayed'] - r[out]):.4f} V; u in [{r['imc.u'].min():.2f}, {r['imc.u'].max():.2f}] V")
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
        p = int(max(i for i in range(1, 32) if f"imc.q[{i}]" in r.dtype.names)) - 1
        W = taps(r, p)
        for i in range(p + 1):
            ax[3, j].plot(t, W[:, i], lw=0.8)
        ax[3, j].set_ylabel(f"inverse taps q_0..q_{p}")
        ax[3, j].set_xlabel("time (s)")
    fig.tight_layout()
    fig.savefig(FIG / name, dpi=110)
    plt.close(fig)


def disturbance_figure(plt, ssps):
    from aicosim.stepping import simulate

    variants = ("noise", "noise_filtered", "ripple", "ripple_filtered")
    fig, ax = plt.subplots(1, 4, figsize=(15, 3.6), sharey=True)
    for a, v in zip(ax, variants):
        r = simulate(ssps["imc_nmp_sim"], variant=v)
        t = r["time"]
        al = estimates(r)
        bias = np.max(np.abs(al[2000:].mean(axis=0) - TRUE))
        e = r["imc.r_delayed"] - r["plant.y_true"]
        print(f"NMP [{v}]: mean estimates (k >= 2000) {np.round(al[2000:].mean(axis=0), 3)}, bias {bias:.3f}, "
              f"rms tracking {rms(e[2000:]):.4f}, max rho {np.max(r['imc.rho'][40:]):.3f}, "
              f"min eq.-7 margin {np.min(r['imc.margin7'][40:]):.3f}")
        for i, lab in enumerate(("a1", "a2", "b0", "b1")):
            a.plot(t, al[:, i], lw=0.8, label=lab)
            a.axhline(TRUE[i], color="gray", lw=0.5, ls=":")
        a.set_title(f"{v}: bias {bias:.3f}")
        a.set_xlabel("k")
    ax[0].legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(FIG / "imc_disturbance.png", dpi=110)
    plt.close(fig)


def sweep_figure(plt, ssps):
    from aicosim.stepping import simulate
    from test_imc_core import ls_tracking_floor

    Ls = (1, 2, 3, 4, 5, 6, 8, 10, 11, 12)
    ours, floors = [], []
    for L in Ls:
        r = simulate(ssps["imc_nmp_sim"], overrides=[f"imc.L={L}", "imc.diag_every=0"],
                     record=["imc.r_delayed", "plant.y", "ref.y"])
        ours.append(rms((r["imc.r_delayed"] - r["plant.y"])[2000:]))
        floors.append(ls_tracking_floor(r["ref.y"], 10, L))
    print("NMP L sweep (p = 10): " + ", ".join(f"L={L}: {o:.3f} (floor {f:.3f})" for L, o, f in zip(Ls, ours, floors)))
    ps = (2, 3, 4, 6, 9, 12, 16, 20)
    track, var = [], []
    for p in ps:
        r = simulate(ssps["imc_heating"], variant="drift", overrides=[f"imc.p={p}", "imc.diag_every=0"],
                     record=["imc.r_delayed", "heater.y", "imc.q[*]"])
        s = r["time"] > 100.0
        W = taps(r, p)[s]
        wm = W.mean(axis=0)
        track.append(rms((r["imc.r_delayed"] - r["heater.y"])[s]))
        var.append(np.linalg.norm(W - wm, axis=1).max() / np.linalg.norm(wm))
    print("heating p sweep (drift on, L = 5): " + ", ".join(
        f"p={p}: rms {a:.3f}, tap variation {b:.3f}" for p, a, b in zip(ps, track, var)))
    fig, ax = plt.subplots(1, 2, figsize=(11, 3.8))
    ax[0].semilogy(Ls, ours, "o-", label="adaptive IMC (rms r(k-L) - y)")
    ax[0].semilogy(Ls, floors, "s--", label="floor: best order-10 FIR inverse")
    ax[0].set_xlabel("L")
    ax[0].set_title("NMP plant, p = 10")
    ax[0].legend(fontsize=8)
    ax[1].plot(ps, track, "o-", label="rms tracking error (V)")
    ax[1].plot(ps, var, "s--", label="relative change of the taps")
    ax[1].set_xlabel("p")
    ax[1].set_title("heating process with drift, L = 5")
    ax[1].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(FIG / "imc_sweep.png", dpi=110)
    plt.close(fig)


def main():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from aicosim.building import build

    FIG.mkdir(parents=True, exist_ok=True)
    ssps = build(ROOT).ssps
    nmp_figure(plt, ssps)
    lab_figure(plt, ssps, "imc_heating", "heater.y", "Figs. 9-12: heating process", "temperature (V)",
               "imc_heating.png", extra="drift")
    lab_figure(plt, ssps, "imc_dcmotor", "motor.v_tacho", "Figs. 14-15: DC motor speed", "tachometer (V)",
               "imc_dcmotor.png")
    lab_figure(plt, ssps, "imc_pump", "pump.y", "Figs. 16-17: pump flow", "F/V output (V)", "imc_pump.png")
    disturbance_figure(plt, ssps)
    sweep_figure(plt, ssps)
    print(f"figures in {FIG}")


if __name__ == "__main__":
    main()
    from aicosim.fmi import exit_process  # pythonfmu FMUs may abort a normal exit

    exit_process()
