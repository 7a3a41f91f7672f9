"""Aftab & Shafiq 2015, Sec. 6: the MA3000 experiment in full (Fig. 19) and the side studies.

Usage::

    python examples/ma3000_figures.py [--stop 500] [--no-studies]

Runs the loop ``ma3000_lnt`` (Fig. 18) for ``--stop`` seconds (500 s: one period of the elbow and
waist references of eq. 23) and writes

* ``docs/figures/ma3000_fig19.png`` -- per joint (elbow, shoulder, waist, the paper's order):
  reference and position (deg); control effort u and the D/A command Delta (V); closed-loop error
  r - theta with the NNE error scaled by the paper's gamma and by -1/sqrt(beta_C) (deg);
* ``docs/figures/ma3000_ec_ee.png`` -- e_C against e_E per joint with the lines e_C = gamma e_E
  (eq. 13) and e_C = -e_E/sqrt(beta_C) (what the controller gives);

and, unless ``--no-studies``:

* ``docs/figures/ma3000_coupling.png`` -- coupled against decoupled arm (default parameters over the
  full run; and a stress case: gear ratios 750/375/190 and a 2 kg payload, 100 s);
* ``docs/figures/ma3000_readings.png`` -- controllers fed in degrees, and the feedback form
  Delta = K (u - theta_V), both 30 s: the two readings the loop does not use, and why.

It prints the numbers quoted in ``docs/reproduction.md`` (section "LNT MA3000").
"""
from __future__ import annotations

import argparse
import math
import shutil
import sys
import tempfile
import time
import zipfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
FIG = ROOT / "docs" / "figures"

# joint: (beta_C, beta_E, DAQ channel, deg/V, pot zero (deg), amplitude (deg), period (s))
JOINTS = {"elbow": (0.75, 0.35, 3, 30.0, 0.0, 60.0, 500.0),
          "shoulder": (0.3, 0.1, 2, 20.0, 180.0, 30.0, 50.0),
          "waist": (0.225, 0.1, 1, 40.0, 0.0, 80.0, 500.0)}
PAPER_GAMMA = {"elbow": 0.683, "shoulder": 0.577, "waist": 0.444}


def run(ssp, label, **kw):
    from aicosim.stepping import simulate

    t0 = time.perf_counter()
    r = simulate(ssp, **kw)
    wall = time.perf_counter() - t0
    print(f"  [{label}: {r['time'][-1]:g} s simulated in {wall:.1f} s wall, "
          f"{wall / (len(r) - 1) * 1e6:.0f} us per 1 ms step]")
    return r


def err(r, j):
    return r[f"ref_{j}.y"] - r[f"arm.angle_{j}"]


def steady(r, frm):
    return r["time"] >= frm


def degrees_reading(ssp, folder: Path) -> Path:
    """The loop with the controllers fed in degrees (A/D x deg/V + zero; eq. 23 unconverted)."""
    with zipfile.ZipFile(ssp) as z:
        z.extractall(folder)
    ssd = folder / "SystemStructure.ssd"
    s = ssd.read_text()
    for j, (_bc, _be, ch, cal, zero, *_r) in JOINTS.items():
        i = s.index(f'<ssd:Connection startElement="ref_{j}"')
        e = s.index("</ssd:Connection>", i) + len("</ssd:Connection>")
        s = s[:i] + (f'<ssd:Connection startElement="ref_{j}" startConnector="y" endElement="lnt_{j}" '
                     'endConnector="r"/>') + s[e:]
        old = (f'<ssd:Connection startElement="daq_ai" startConnector="ai_out[{ch}]" endElement="lnt_{j}" '
               'endConnector="y"/>')
        s = s.replace(old, old[:-2] + f'><ssc:LinearTransformation factor="{cal!r}" offset="{zero!r}"/>'
                                      '</ssd:Connection>')
    ssd.write_text(s)
    return folder


def report_main(r, frm):
    t = r["time"]
    ss = steady(r, frm)
    print(f"tracking (window {frm:g}..{t[-1]:g} s; first 15 s separately):")
    out = {}
    for j, (bc, be, ch, cal, zero, amp, period) in JOINTS.items():
        e = err(r, j)
        rdot = amp * 2 * math.pi / period * np.cos(2 * math.pi * t[ss] / period)
        tau = float(rdot @ e[ss] / (rdot @ rdot))
        rows = np.arange(0, len(t), 10)
        m = t[rows] >= frm
        eC, eE = r[f"lnt_{j}.e_C"][rows], r[f"lnt_{j}.e_E"][rows]
        slope = np.polyfit(eE[m], eC[m], 1)[0]
        out[j] = dict(max=float(np.max(np.abs(e[ss]))), rms=float(np.sqrt(np.mean(e[ss] ** 2))),
                      first=float(np.max(np.abs(e[t < 15.0]))), tau=tau,
                      u=float(np.max(np.abs(r[f"lnt_{j}.u"]))), delta=float(np.max(np.abs(r[f"fb_{j}.u_new"]))),
                      slope=float(slope))
        o = out[j]
        print(f"  {j:8s} max|e| {o['max']:.3f} deg, rms {o['rms']:.3f} deg, first 15 s max {o['first']:.2f} deg; "
              f"velocity lag tau {o['tau']:.3f} s; max|u| {o['u']:.2f} V, max|Delta| {o['delta']:.3f} V")
        print(f"  {'':8s} e_C/e_E slope {slope:.4f}; -1/sqrt(beta_C) = {-1 / math.sqrt(bc):.4f}; "
              f"gamma = sqrt(beta_E/beta_C) = {math.sqrt(be / bc):.3f} (paper prints {PAPER_GAMMA[j]}; "
              f"beta_E/beta_C = {be / bc:.3f})")
    return out


def fig19(r, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from aicosim.observing import atomic_savefig

    t = r["time"]
    fig, ax = plt.subplots(3, 3, figsize=(15, 9), sharex=True)
    letters = "abcdefghi"
    for c, (j, (bc, be, ch, cal, zero, *_x)) in enumerate(JOINTS.items()):
        a = ax[0, c]
        a.plot(t, r[f"ref_{j}.y"], "k--", lw=1.0, label="reference (eq. 23)")
        a.plot(t, r[f"arm.angle_{j}"], lw=0.9, label="position")
        a.set_title(f"({letters[3 * c]}) {j}: position tracking", fontsize=10)
        a.set_ylabel("deg")
        a.legend(fontsize=7, loc="lower left")
        a = ax[1, c]
        a.plot(t, r[f"lnt_{j}.u"], lw=0.9, color="tab:green", label="u (LNT output)")
        a.plot(t, r[f"fb_{j}.u_new"], lw=0.9, color="tab:orange", label="Delta = u - 10 theta_V (to D/A)")
        a.set_title(f"({letters[3 * c + 1]}) {j}: control effort", fontsize=10)
        a.set_ylabel("V")
        a.legend(fontsize=7, loc="lower left")
        a = ax[2, c]
        e = err(r, j)
        a.plot(t, e, lw=0.9, color="tab:red", label="r - theta (closed-loop error)", zorder=3)
        eE_deg = r[f"lnt_{j}.e_E"] * cal
        a.plot(t, -eE_deg / math.sqrt(bc), lw=0.8, ls="--", color="k", label="-e_E/sqrt(beta_C) (holds)")
        a.plot(t, math.sqrt(be / bc) * eE_deg, lw=0.8, color="tab:purple", label="gamma e_E (eq. 13)")
        a.set_title(f"({letters[3 * c + 2]}) {j}: closed-loop error", fontsize=10)
        a.set_ylabel("deg")
        a.set_xlabel("time (s)")
        a.legend(fontsize=7, loc="lower left")
    fig.suptitle("MA3000, decentralised LNT (Aftab & Shafiq 2015, Fig. 19 layout): our co-simulation", fontsize=11)
    fig.tight_layout()
    atomic_savefig(fig, path)
    plt.close(fig)


def fig_ec_ee(r, path, frm):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from aicosim.observing import atomic_savefig

    t = r["time"]
    rows = np.arange(0, len(t), 10)
    m = t[rows] >= frm
    fig, ax = plt.subplots(1, 3, figsize=(14, 4.2))
    for a, (j, (bc, be, *_x)) in zip(ax, JOINTS.items()):
        eC, eE = r[f"lnt_{j}.e_C"][rows][m], r[f"lnt_{j}.e_E"][rows][m]
        a.plot(eE, eC, ".", ms=1.5, label=f"ours (t >= {frm:g} s)")
        x = np.array([eE.min(), eE.max()])
        a.plot(x, -x / math.sqrt(bc), "k--", lw=0.8, label=f"e_C = -e_E/sqrt(beta_C), slope {-1 / math.sqrt(bc):.3f}")
        a.plot(x, math.sqrt(be / bc) * x, color="tab:purple", lw=0.8,
               label=f"e_C = gamma e_E, gamma = {math.sqrt(be / bc):.3f} (paper {PAPER_GAMMA[j]})")
        a.set_xlabel("e_E (V)")
        a.set_ylabel("e_C (V)")
        a.set_title(j, fontsize=10)
        a.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    atomic_savefig(fig, path)
    plt.close(fig)


def studies(ssp, stop, frm, main):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from aicosim.observing import atomic_savefig

    print("coupling on against off:")
    dec = run(ssp, "decoupled", stop_time=stop, variant="decoupled")
    t = main["time"]
    ss = steady(main, frm)
    fig, ax = plt.subplots(2, 3, figsize=(15, 6.5))
    for c, j in enumerate(JOINTS):
        ec, ed = err(main, j), err(dec, j)
        dd = main[f"fb_{j}.u_new"] - dec[f"fb_{j}.u_new"]
        print(f"  {j:8s} default: max|e| coupled {np.max(np.abs(ec[ss])):.4f} / decoupled {np.max(np.abs(ed[ss])):.4f} "
              f"deg; max angle difference {np.max(np.abs(main[f'arm.angle_{j}'] - dec[f'arm.angle_{j}'])):.4f} deg; "
              f"max Delta difference {np.max(np.abs(dd)):.4f} V")
        ax[0, c].plot(t, ec, lw=0.8, label="coupled")
        ax[0, c].plot(t, ed, lw=0.8, ls="--", label="decoupled")
        ax[0, c].set_title(f"{j}: r - theta (deg), default arm", fontsize=10)
        ax[0, c].legend(fontsize=7, loc="upper right")
    stress = ["arm.N[2]=375", "arm.N[3]=190", "arm.m_p=2.0"]
    sstop = min(stop, 100.0)
    sc = run(ssp, "stress coupled", stop_time=sstop, overrides=stress)
    sd = run(ssp, "stress decoupled", stop_time=sstop, overrides=stress + ["arm.coupling=0"])
    ts = sc["time"]
    sss = ts >= min(frm, 0.5 * sstop)
    for c, j in enumerate(JOINTS):
        ec, ed = err(sc, j), err(sd, j)
        print(f"  {j:8s} stress (N = 750/375/190, 2 kg payload, {sstop:g} s): max|e| coupled "
              f"{np.max(np.abs(ec[sss])):.4f} / decoupled {np.max(np.abs(ed[sss])):.4f} deg "
              f"(after {ts[sss][0]:g} s); first 15 s {np.max(np.abs(ec[ts < 15])):.3f} / "
              f"{np.max(np.abs(ed[ts < 15])):.3f} deg")
        ax[1, c].plot(ts, ec, lw=0.8, label="coupled")
        ax[1, c].plot(ts, ed, lw=0.8, ls="--", label="decoupled")
        ax[1, c].set_title(f"{j}: r - theta (deg), N = 750/375/190, 2 kg payload", fontsize=10)
        ax[1, c].set_xlabel("time (s)")
        ax[1, c].legend(fontsize=7, loc="upper right")
    fig.tight_layout()
    atomic_savefig(fig, FIG / "ma3000_coupling.png")
    plt.close(fig)

    print("readings the loop does not use (30 s each):")
    tmp = Path(tempfile.mkdtemp(prefix="ma3000_deg_"))
    try:
        deg = run(degrees_reading(ssp, tmp / "deg"), "controllers in degrees", stop_time=30.0)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    form1 = run(ssp, "Delta = K (u - theta_V)", stop_time=30.0,
                overrides=[f"fb_{j}.form=1" for j in JOINTS])
    fig, ax = plt.subplots(1, 2, figsize=(13, 4))
    for name, r, a in (("controllers fed in degrees", deg, ax[0]), ("form 1: Delta = K (u - theta_V)", form1, ax[1])):
        tt = r["time"]
        for j in JOINTS:
            e = err(r, j)
            a.plot(tt, e, lw=0.8, label=j)
            print(f"  {name:34s} {j:8s} max|e| 0-5 s {np.max(np.abs(e[tt < 5])):.2f}, 25-30 s "
                  f"{np.max(np.abs(e[tt >= 25])):.2f} deg")
        a.set_title(name, fontsize=10)
        a.set_xlabel("time (s)")
        a.set_ylabel("r - theta (deg)")
        a.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    atomic_savefig(fig, FIG / "ma3000_readings.png")
    plt.close(fig)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--stop", type=float, default=500.0, help="simulated time of the main run (s)")
    ap.add_argument("--no-studies", action="store_true", help="only the main run and its figures")
    args = ap.parse_args()
    from aicosim.building import build

    ssp = build(ROOT).ssps["ma3000_lnt"]
    FIG.mkdir(parents=True, exist_ok=True)
    frm = 0.5 * args.stop
    print(f"MA3000 decentralised LNT, {args.stop:g} s:")
    r = run(ssp, "coupled", stop_time=args.stop)
    report_main(r, frm)
    fig19(r, FIG / "ma3000_fig19.png")
    fig_ec_ee(r, FIG / "ma3000_ec_ee.png", frm)
    if not args.no_studies:
        studies(ssp, args.stop, frm, r)
    print(f"figures in {FIG}")


if __name__ == "__main__":
    main()
    from aicosim.fmi import exit_process  # pythonfmu FMUs may abort a normal exit

    exit_process()
