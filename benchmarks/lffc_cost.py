"""Per-step cost of the UModelLFFC FMU (Ali et al. 2010), Newton-Raphson included.

Usage::

    python benchmarks/lffc_cost.py [--seconds 60] [--repeat 3]

The FMU is driven through FMI (one ``fmi2SetReal`` of r, y, u_fb, one ``fmi2DoStep``, one
``fmi2GetReal`` of all its outputs per step, the calls our master makes) with the input
sequences recorded from the robot loop ``robot_lffc_load`` and the heat-exchanger loop
``lffc_heatex_const``, so the Newton-Raphson work is that of a real run (warm starts, restarts
when a set-point is out of one-step reach).  The same sequences through the plain Python core
(no FMI) are timed too.  It prints microseconds per step (best of ``--repeat``), the mean
Newton-Raphson iterations per step and the share of steps that converged; and the wall-clock
cost of each loop of the paper per simulated second with our master.
"""
from __future__ import annotations

import argparse
import ctypes
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from standalone import standalone_fmu  # noqa: E402

CASES = {  # loop the inputs are recorded from, LFFC parameters as in that loop's SSD
    "robot_lffc_load": dict(p=2, M=3, n_rbf=2, width=1.0, centre_low=[0.0, -1.8], centre_high=[0.5, -1.0], mu=0.05,
                            u_min=[-10.0, -10.0], u_max=[10.0, 10.0]),
    "lffc_heatex_const": dict(p=2, M=3, n_rbf=2, width=1.0, centre_low=[0.0, 0.0], centre_high=[35.0, 27.0],
                              mu=0.05, u_min=[0.3, 0.3], u_max=[1.0, 1.0]),
}
LOOPS = ["lffc_heatex_pi", "lffc_heatex_const", "lffc_heatex_adaptive", "lffc_heatex_oracle", "robot_pid_load",
         "robot_lffc_load", "robot_npid_load", "robot_apd_load", "robot_aic_load", "robot_uimc_load"]


def fmu_params(kw: dict) -> dict:
    out = {}
    for k, v in kw.items():
        if isinstance(v, list):
            out.update({f"{k}[{i + 1}]": x for i, x in enumerate(v)})
        else:
            out[k] = v
    return out


def record(ssp: Path, seconds: float):
    from aicosim.stepping import simulate

    r = simulate(ssp, stop_time=seconds)
    R = np.column_stack([r["lffc.r[1]"], r["lffc.r[2]"]])
    Y = np.column_stack([r["lffc.y[1]"], r["lffc.y[2]"]])
    F = np.column_stack([r["lffc.u_fb[1]"], r["lffc.u_fb[2]"]])
    return R[1:], Y[1:], F[1:]


def bench_fmu(fmu: Path, params: dict, R, Y, F, h: float) -> tuple[float, float, float]:
    with standalone_fmu(fmu, params) as (s, var):
        ins = [f"r[{i}]" for i in (1, 2)] + [f"y[{i}]" for i in (1, 2)] + [f"u_fb[{i}]" for i in (1, 2)]
        outs = [n for n, v in var.items() if v.causality == "output"]
        in_vr = (ctypes.c_uint * len(ins))(*[var[n].valueReference for n in ins])
        out_vr = (ctypes.c_uint * len(outs))(*[var[n].valueReference for n in outs])
        vals = (ctypes.c_double * len(ins))()
        got = (ctypes.c_double * len(outs))()
        it_idx, conv_idx = outs.index("nr_iterations"), outs.index("nr_converged")
        iters = conv = 0.0
        t = 0.0
        t0 = time.perf_counter()
        for k in range(len(R)):
            vals[:] = [R[k, 0], R[k, 1], Y[k, 0], Y[k, 1], F[k, 0], F[k, 1]]
            s.fmi2SetReal(s.component, in_vr, len(ins), vals)
            s.fmi2DoStep(s.component, t, h, 1)
            s.fmi2GetReal(s.component, out_vr, len(outs), got)
            iters += got[it_idx]
            conv += got[conv_idx]
            t += h
        dt = time.perf_counter() - t0
    n = len(R)
    return dt / n * 1e6, iters / n, conv / n


def bench_core(kw: dict, R, Y, F) -> float:
    from aicosim.controllers.lffc_umodel import UModelLFFC

    c = UModelLFFC(**kw)
    t0 = time.perf_counter()
    for k in range(len(R)):
        c.step(R[k], Y[k], F[k])
    return (time.perf_counter() - t0) / len(R) * 1e6


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=60.0, help="simulated seconds of recorded input")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    from aicosim.building import build
    from aicosim.stepping import simulate

    report = build(ROOT)
    fmu = report.fmus["UModelLFFC"]
    print("UModelLFFC per step (0.01 s sample), inputs recorded from the loop:")
    for loop, kw in CASES.items():
        R, Y, F = record(report.ssps[loop], args.seconds)
        best = min(bench_fmu(fmu, fmu_params(kw), R, Y, F, 0.01) for _ in range(args.repeat))
        core = min(bench_core(kw, R, Y, F) for _ in range(args.repeat))
        print(f"  {loop:20s} FMU {best[0]:7.1f} us/step   core alone {core:7.1f} us/step   "
              f"Newton-Raphson {best[1]:.2f} iterations/step, converged {100 * best[2]:.1f} % of steps")
    print("loops, wall-clock per simulated second (our master, Gauss-Seidel, 0.01 s steps):")
    for loop in LOOPS:
        secs = 20.0
        best = np.inf
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            simulate(report.ssps[loop], stop_time=secs)
            best = min(best, time.perf_counter() - t0)
        print(f"  {loop:22s} {best / secs * 1e3:7.1f} ms per simulated s  ({best / secs / 100 * 1e6:6.0f} us per step)")


if __name__ == "__main__":
    main()
    from aicosim.fmi import exit_process  # pythonfmu FMUs may abort a normal exit

    exit_process()
