"""Per-step cost of the AdaptiveIMCController FMU (Shafiq 2005), and of its parts.

Usage::

    python benchmarks/imc_cost.py [--steps 5000] [--repeat 3]

Prints microseconds per controller sample for

* the core alone (``aicosim.controllers.imc.AdaptiveIMC.step``: RLS + internal model + NLMS + control);
* the closed-loop diagnosis alone (``D(z)`` roots and the eq. (7) margin);
* the FMU through FMI (fmpy, raw ctypes calls with pre-allocated arrays: ``fmi2SetReal`` of r, y,
  ``fmi2DoStep``, ``fmi2GetReal`` of u), for p = 10 and 30, with the diagnosis never, and every sample
  (then ``rho``, ``rho_model``, ``margin7`` are read too: they are computed only when read);
* the whole NMP loop (``ssp/imc_nmp_sim``, three FMUs) in our master, per macro step.

Times are CPU time of this process (``time.process_time``: everything runs in-process, and other load
on a shared machine does not inflate it); each figure is the best of ``--repeat`` runs.
"""
from __future__ import annotations

import argparse
import ctypes
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from standalone import standalone_fmu  # noqa: E402


def best(fn, repeat):
    return min(fn() for _ in range(repeat))


def bench_core(steps, p):
    from aicosim.controllers.imc import AdaptiveIMC

    rng = np.random.default_rng(0)
    c = AdaptiveIMC(n=2, m=1, d=1, p=p, L=p // 2, alpha0=rng.uniform(-0.1, 0.1, 4), w0=rng.uniform(-0.1, 0.1, p + 1))
    y = 0.0
    t = time.process_time()
    for k in range(steps):
        u, _ = c.step(1.0 if (k // 20) % 2 == 0 else -1.0, y)
        y = 0.5 * y + u                     # any stable response; the cost does not depend on it
    return (time.process_time() - t) / steps * 1e6


def bench_diag(steps, p):
    from aicosim.controllers.imc import closed_loop_polynomial, condition7_margin, max_root_modulus

    A, B = np.array([1.0, 0.5, 0.1]), np.array([1.0, 1.2])
    Ah, Bh, Q = A + 0.01, B - 0.01, np.random.default_rng(1).uniform(-0.3, 0.3, p + 1)
    t = time.process_time()
    for _ in range(steps):
        max_root_modulus(closed_loop_polynomial(A, B, 1, Ah, Bh, 1, Q))
        condition7_margin(A, B, 1, Ah, Bh, Q)
    return (time.process_time() - t) / steps * 1e6


def bench_fmu(fmu_path, steps, params, outputs=("u",)):
    with standalone_fmu(fmu_path, params, "imc") as (fmu, var):
        in_vr = (ctypes.c_uint * 2)(var["r"].valueReference, var["y"].valueReference)
        out_vr = (ctypes.c_uint * len(outputs))(*(var[o].valueReference for o in outputs))
        vin = (ctypes.c_double * 2)()
        vout = (ctypes.c_double * len(outputs))()
        comp = fmu.component
        y = 0.0
        t0 = time.process_time()
        for k in range(steps):
            vin[0] = 1.0 if (k // 20) % 2 == 0 else -1.0
            vin[1] = y
            fmu.fmi2SetReal(comp, in_vr, 2, vin)
            fmu.fmi2DoStep(comp, float(k), 1.0, 1)
            fmu.fmi2GetReal(comp, out_vr, len(outputs), vout)
            y = 0.5 * y + vout[0]
        return (time.process_time() - t0) / steps * 1e6


def bench_loop(ssp, steps):
    from aicosim.loading import load_system
    from aicosim.stepping import Execution

    with load_system(ssp) as system, Execution(system, stop_time=float(steps + 200)) as ex:
        ex.initialize()
        ex.advance(200)
        t = time.process_time()
        ex.advance(steps)
        return (time.process_time() - t) / steps * 1e6


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=5000)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    from aicosim.building import build

    report = build(ROOT)
    fmu = report.fmus["AdaptiveIMCController"]
    n, rep = args.steps, args.repeat
    print(f"AdaptiveIMCController per-sample cost (us), best of {rep} x {n} samples")
    for p in (10, 30):
        core = best(lambda: bench_core(n, p), rep)
        diag = best(lambda: bench_diag(n // 5, p), rep)
        params = {"p": p, "L": p // 2, "plant_known": True, "plant_a[1]": 0.5, "plant_a[2]": 0.1,
                  "plant_b[1]": 1.0, "plant_b[2]": 1.2}
        f_diag = best(lambda: bench_fmu(fmu, n, {**params, "diag_every": 1}, ("u", "rho", "rho_model", "margin7")), rep)
        f_none = best(lambda: bench_fmu(fmu, n, {**params, "diag_every": 0}), rep)
        print(f"  p = {p:2d}: core step {core:7.1f} | D(z) roots + eq. 7 {diag:7.1f} | "
              f"FMU via FMI: diagnosis every sample {f_diag:7.1f}, no diagnosis {f_none:7.1f}")
    loop = best(lambda: bench_loop(report.ssps["imc_nmp_sim"], n), rep)
    print(f"  imc_nmp_sim loop (ref + controller + ARMA plant, Gauss-Seidel), per macro step: {loop:.1f}")


if __name__ == "__main__":
    with tempfile.TemporaryDirectory():
        main()
    from aicosim.fmi import exit_process  # pythonfmu FMUs may abort a normal exit

    exit_process()
