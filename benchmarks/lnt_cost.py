"""Per-sample cost of the LNT-family controller FMUs, and of each LNT loop per simulated second.

Usage::

    python benchmarks/lnt_cost.py [--samples 20000] [--seconds 10] [--repeat 3]

Prints

* for each controller FMU (LNTController, GDNNController, LinearAdaptiveFilterController): microseconds
  per sample through FMI -- one ``fmi2SetReal`` (r, y), one ``fmi2DoStep`` and one ``fmi2GetReal``
  (u only, and all diagnostic outputs), the calls our master makes -- and the same sample on the
  plain Python core (no FMI);
* for each loop in ``ssp/`` of this paper: wall-clock seconds per simulated second (and microseconds
  per 1 ms macro step) with our master, Gauss-Seidel.

Each figure is the best of ``--repeat`` runs (timing noise on a shared machine is one-sided).
"""
from __future__ import annotations

import argparse
import ctypes
import math
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from standalone import standalone_fmu  # noqa: E402

CONTROLLERS = {
    "LNTController": (["u", "u_C", "u_E", "e_C", "e_E", "w_max", "s_drift"], {"beta_C": 0.00016, "beta_E": 0.75}),
    "GDNNController": (["u", "e", "w_max"], {"eta": 1e-4}),
    "LinearAdaptiveFilterController": (["u", "u_C", "u_E", "e_C", "e_E"], {}),
}
LOOPS = [("lnt_ex1_arm", "tuned"), ("gdnn_ex1_arm", None), ("lnt_ex2_map", None), ("gdnn_ex2_map", None),
         ("lnt_rem42_linear", None), ("laf_rem42_linear", None)]


def bench_fmu(fmu: Path, outputs: list[str], start: dict, samples: int, all_outputs: bool) -> float:
    with standalone_fmu(fmu, start) as (s, var):
        names = outputs if all_outputs else outputs[:1]
        in_vr = (ctypes.c_uint * 2)(var["r"].valueReference, var["y"].valueReference)
        out_vr = (ctypes.c_uint * len(names))(*[var[n].valueReference for n in names])
        vals = (ctypes.c_double * 2)()
        outs = (ctypes.c_double * len(names))()
        comp = s.component
        setr, step, getr = s.fmi2SetReal, s.fmi2DoStep, s.fmi2GetReal
        h = 1e-3
        t0 = time.perf_counter()
        for k in range(samples):
            t = k * h
            r = 1.5 * math.sin(2 * math.pi * t / 10.0)
            vals[0], vals[1] = r, 0.9 * r
            setr(comp, in_vr, 2, vals)
            step(comp, t, h, 1)
            getr(comp, out_vr, len(names), outs)
        return (time.perf_counter() - t0) / samples * 1e6


def bench_core(name: str, samples: int) -> float:
    from aicosim.controllers.lnt import LNT, LinearAdaptiveFilter
    from aicosim.controllers.lnt_gdnn import GDNN

    if name == "LNTController":
        c = LNT(beta_C=0.00016, beta_E=0.75)
        call = lambda r, y: c.sample(r - y)  # noqa: E731
    elif name == "GDNNController":
        c = GDNN(eta=1e-4)
        call = c.sample
    else:
        c = LinearAdaptiveFilter()
        call = lambda r, y: c.sample(r - y)  # noqa: E731
    t0 = time.perf_counter()
    for k in range(samples):
        r = 1.5 * math.sin(2 * math.pi * k * 1e-3 / 10.0)
        call(r, 0.9 * r)
    return (time.perf_counter() - t0) / samples * 1e6


def bench_loop(ssp: Path, variant, seconds: float) -> float:
    from aicosim.loading import load_system
    from aicosim.stepping import Execution

    with load_system(ssp, variant=variant) as system, Execution(system, stop_time=seconds + 0.5) as ex:
        ex.initialize()
        ex.advance(500)
        t = time.perf_counter()
        ex.advance()
        return (time.perf_counter() - t) / seconds


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=20000)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    from aicosim.building import build

    b = build(ROOT)
    print(f"controller FMUs, microseconds per sample (best of {args.repeat}, {args.samples} samples):")
    print(f"  {'FMU':32s} {'FMI, u only':>12s} {'FMI, all outs':>14s} {'core alone':>11s}")
    for name, (outs, start) in CONTROLLERS.items():
        one = min(bench_fmu(b.fmus[name], outs, start, args.samples, False) for _ in range(args.repeat))
        every = min(bench_fmu(b.fmus[name], outs, start, args.samples, True) for _ in range(args.repeat))
        core = min(bench_core(name, args.samples) for _ in range(args.repeat))
        print(f"  {name:32s} {one:12.1f} {every:14.1f} {core:11.1f}")
    print(f"loops, Gauss-Seidel, T = 1 ms (best of {args.repeat}, {args.seconds:g} simulated s):")
    print(f"  {'loop':28s} {'wall s per simulated s':>23s} {'us per macro step':>18s}")
    for loop, variant in LOOPS:
        w = min(bench_loop(b.ssps[loop], variant, args.seconds) for _ in range(args.repeat))
        label = loop + (f" ({variant})" if variant else "")
        print(f"  {label:28s} {w:23.3f} {w * 1e3:18.1f}")


if __name__ == "__main__":
    main()
    from aicosim.fmi import exit_process  # pythonfmu FMUs may abort a normal exit

    exit_process()
