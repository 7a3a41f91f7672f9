"""Pacing accuracy of ``aicosim run --real-time`` on the MA3000 loop, and its per-step cost.

Usage::

    python benchmarks/realtime_pacing.py [--seconds 5] [--factors 1 2 4 8] [--loop ma3000_lnt]

The master's pacing (``Execution.advance(real_time=FACTOR)``) is aicosim's own; this script only
measures it on the loop of Aftab & Shafiq 2015 Sec. 6 (``ssp/ma3000_lnt``: 18 FMUs, 1 ms base step,
7 of them stepping every 1 ms, 11 every 10 ms).  It prints

1. the unpaced cost (best of ``--repeat``): microseconds of wall time per 1 ms base step (the
   real-time budget is 1000 us / FACTOR), and the cost of each component (one raw fmi2SetReal +
   fmi2DoStep + fmi2GetReal, as the master calls them);
   and the cost per base step when paced at a factor so large that the master never sleeps
   (the pacing loop's own overhead);
2. for each factor, one paced run in a single ``advance`` call: steps, overruns (steps that finished
   after their deadline), the largest lateness, and the wall time against the ideal
   (simulated time / factor);
3. for each factor, a paced run stepped one macro step per call, with the lateness of every step
   measured after the call returns (``now - (t0 + k h / FACTOR)``; after the master's sleep this is
   the pacing jitter, positive by the sleep overshoot): median, 95th and 99th percentiles, maximum,
   and the share of steps more than 1 ms late.

Figures are from one run on a shared machine: timing noise is one-sided (the machine only ever
makes things slower), so read the medians.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def unpaced(ssp, seconds, repeat):
    """Best of ``repeat`` for the whole loop and for each component (noise is one-sided)."""
    from aicosim.loading import load_system
    from aicosim.stepping import Execution

    per_step = []
    for _ in range(repeat):
        with load_system(ssp) as system, Execution(system, stop_time=seconds) as ex:
            ex.initialize()
            ex.advance(100)
            t0 = time.perf_counter()
            ex.advance()
            per_step.append((time.perf_counter() - t0) / (ex.n_steps - 100) * 1e6)
            costs = {}
            for name, p in ex._plans.items():
                inst, h = p.inst, p.m * ex.h
                best = []
                for r in range(repeat):
                    n = 200
                    t1 = time.perf_counter()
                    for k in range(n):
                        if p.n_in:
                            inst.raw_set_real(inst.component, p.in_vr, p.n_in, p.in_ptr)
                        inst.raw_do_step(inst.component, seconds + (r * n + k) * h, h, 1)
                        if p.n_out:
                            inst.raw_get_real(inst.component, p.out_vr, p.n_out, p.out_ptr)
                    best.append((time.perf_counter() - t1) / n * 1e6)
                costs[name] = (min(best), p.m)
    return min(per_step), costs


def paced_once(ssp, seconds, factor):
    from aicosim.loading import load_system
    from aicosim.stepping import Execution

    with load_system(ssp) as system, Execution(system, stop_time=seconds) as ex:
        ex.initialize()
        ex.advance(real_time=factor)
        return ex.real_time


def paced_per_step(ssp, seconds, factor):
    from aicosim.loading import load_system
    from aicosim.stepping import Execution

    with load_system(ssp) as system, Execution(system, stop_time=seconds) as ex:
        ex.initialize()
        h = ex.h
        late = np.empty(ex.n_steps)
        t0 = time.perf_counter()
        for k in range(ex.n_steps):
            ex.advance(1, real_time=factor)
            late[k] = time.perf_counter() - (t0 + (k + 1) * h / factor)
        return late, ex.real_time


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=5.0, help="simulated seconds per run")
    ap.add_argument("--factors", type=float, nargs="+", default=[1.0, 2.0, 4.0, 8.0])
    ap.add_argument("--loop", default="ma3000_lnt")
    ap.add_argument("--repeat", type=int, default=3, help="cost figures are the best of this many")
    args = ap.parse_args()
    from aicosim.building import build

    ssp = build(ROOT).ssps[args.loop]
    per_step, costs = unpaced(ssp, args.seconds, args.repeat)
    print(f"{args.loop}: unpaced {per_step:.0f} us of wall time per 1 ms base step "
          f"(fast enough for real time up to x{1000.0 / per_step:.1f})")
    share = sum(c / m for c, m in costs.values())
    print(f"  per component, raw set + doStep + get (us per call; every m-th base step), "
          f"sum per base step {share:.0f} us:")
    for name, (c, m) in sorted(costs.items(), key=lambda kv: -kv[1][0] / kv[1][1]):
        print(f"    {name:14s} {c:7.1f} us  m = {m:2d}  -> {c / m:6.1f} us per base step")
    rt = paced_once(ssp, args.seconds, 1e6)
    print(f"  paced at x1e6 (never sleeps): {rt.wall / rt.steps * 1e6:.0f} us per base step, i.e. the pacing "
          f"itself costs {rt.wall / rt.steps * 1e6 - per_step:.0f} us per step over the unpaced run")
    print(f"\npaced runs of {args.seconds:g} s, one advance() call each:")
    print("  factor  steps  overruns  max late (ms)  wall (s)  ideal (s)  wall - ideal (ms)")
    for f in args.factors:
        rt = paced_once(ssp, args.seconds, f)
        ideal = args.seconds / f
        print(f"  x{f:<5g} {rt.steps:6d}  {rt.overruns:8d}  {rt.max_late * 1e3:13.3f}  {rt.wall:8.3f}  "
              f"{ideal:9.3f}  {(rt.wall - ideal) * 1e3:17.2f}")
    print(f"\npaced runs of {args.seconds:g} s, one macro step per advance() call, lateness after each step:")
    print("  factor  median (ms)  p95 (ms)  p99 (ms)  max (ms)  > 1 ms late  overruns (master)")
    for f in args.factors:
        late, rt = paced_per_step(ssp, args.seconds, f)
        q = np.percentile(late, [50, 95, 99]) * 1e3
        print(f"  x{f:<5g} {q[0]:11.3f}  {q[1]:8.3f}  {q[2]:8.3f}  {late.max() * 1e3:8.3f}  "
              f"{np.mean(late > 1e-3) * 100:10.1f} %  {rt.overruns:8d} of {rt.steps}")


if __name__ == "__main__":
    main()
    from aicosim.fmi import exit_process  # pythonfmu FMUs may abort a normal exit

    exit_process()
