"""Every loop and variant in three importers: wall time and the largest difference from our master.

Usage::

    python benchmarks/exchange_timing.py [--steps N] [--loops a,b,...] [--no-variants]

For each built loop (``ssp/``) and each of its variants, over the compared run
of the exchange tests (the whole default run or its first 20,000 base steps,
whichever is shorter; ``--steps`` shortens it further), the three comparisons
of ``tests/test_exchange.py`` through the same harness (``tests/cosim_harness.py``
says what "matching" means per importer): libcosim (libcosimpy) against our
Jacobi run, ecos (ecospy, in process) against our Jacobi run with ecos's clock
and decimation, and the loop exported as one container FMU (``aicosim
export``; linear transformations and unit conversions through the
LinearTransform FMU) run by fmpy against our Jacobi run with the container's clock.
Every loop is compared by every importer, the transformed ones included.

Prints, per loop and variant: the base steps compared, the wall time of our
Jacobi run alone and of each comparison (our matching run plus the importer's),
and the largest relative difference per importer (relative to
``max(1, |column|)``, the measure the tests bound by 1e-9); then the largest
difference per importer over all loops and the total wall time.

``--loop-fmu a,b`` instead measures the loop FMU (the default ``aicosim export``, our
master inside one FMU, ``aicosim/loopfmu.py``) against ``aicosim run`` on those loops:
the wall time per macro step of our Gauss-Seidel run (``Execution``, as ``aicosim run``
without the CSV) and of the loop FMU stepped by fmpy (``FMU2Slave``, every output read after
every step, the harness's ``fmpy_steps``), over ``--steps`` base steps (default 20,000), and
the largest relative difference of the two (the tests bound it by 1e-12).
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=None, help="at most this many base steps (default: 20,000)")
    ap.add_argument("--loops", help="comma-separated loop names (default: all)")
    ap.add_argument("--no-variants", action="store_true", help="the loops' default parameters only")
    ap.add_argument("--loop-fmu", metavar="LOOPS", help="comma-separated loops: the loop FMU's cost per step "
                                                       "against aicosim run's")
    args = ap.parse_args()
    if args.loop_fmu:
        loop_fmu_cost(args.loop_fmu.split(","), LONG_STEPS_DEFAULT if args.steps is None else args.steps)
        return

    from aicosim.building import build
    from aicosim.loading import load_system
    from aicosim.stepping import Execution
    from cosim_harness import LONG_STEPS, compare_with_ecos, compare_with_export, compare_with_libcosim

    steps = LONG_STEPS if args.steps is None else args.steps
    rep = build(ROOT)
    names = args.loops.split(",") if args.loops else sorted(rep.ssps)
    print(f"{'loop':<40} {'steps':>6} {'ours s':>7} {'libcosim s':>10} {'ecos s':>7} {'fmu s':>7}"
          f" {'d libcosim':>10} {'d ecos':>8} {'d fmu':>8}")
    worst = {"libcosim": 0.0, "ecos": 0.0, "fmu": 0.0}
    where = dict.fromkeys(worst, "")
    t_all = time.perf_counter()
    for name in names:
        ssp = rep.ssps[name]
        with load_system(ssp) as system:
            variants = [] if args.no_variants else sorted(system.variants)
            stop = system.start_time + min(round((system.stop_time - system.start_time) / system.step_size),
                                           steps) * system.step_size
        for variant in [None] + variants:
            label = name + (f" --variant {variant}" if variant else "")
            with tempfile.TemporaryDirectory(prefix="aicosim_exchange_") as tmp:
                tmp = Path(tmp)
                with load_system(ssp, variant=variant) as system:
                    t = time.perf_counter()
                    with Execution(system, algorithm="jacobi", stop_time=stop) as ex:
                        ex.advance()
                        n = ex.n_steps
                    t_ours = time.perf_counter() - t
                d, dt = {}, {}
                for importer, run in (
                        ("libcosim", lambda: compare_with_libcosim(ssp, math.inf, stop, variant, tmp)),
                        ("ecos", lambda: compare_with_ecos(ssp, stop, math.inf, variant, tmp)[0]),
                        ("fmu", lambda: compare_with_export(ssp, tmp, stop, math.inf, variant))):
                    t = time.perf_counter()
                    d[importer] = max(run().values())
                    dt[importer] = time.perf_counter() - t
                    if d[importer] > worst[importer]:
                        worst[importer], where[importer] = d[importer], label
            print(f"{label:<40} {n:>6} {t_ours:7.2f} {dt['libcosim']:10.2f} {dt['ecos']:7.2f} {dt['fmu']:7.2f}"
                  f" {d['libcosim']:10.2g} {d['ecos']:8.2g} {d['fmu']:8.2g}", flush=True)
    print("largest relative difference over all loops: "
          + ", ".join(f"{k} {v:.2g} ({where[k] or '-'})" for k, v in worst.items()))
    print(f"total wall time {time.perf_counter() - t_all:.0f} s")


LONG_STEPS_DEFAULT = 20_000


def loop_fmu_cost(names: list[str], steps: int) -> None:
    """Per macro step: our Gauss-Seidel run and the loop FMU in fmpy (see the module docstring)."""
    import numpy as np

    from aicosim.building import build
    from aicosim.exporting import export_loop
    from aicosim.loading import load_system
    from aicosim.stepping import Execution
    from cosim_harness import fmpy_steps

    rep = build(ROOT)
    print(f"{'loop':<24} {'steps':>6} {'FMUs':>4} {'aicosim run us/step':>19} {'loop FMU us/step':>16} "
          f"{'ratio':>6} {'export s':>8} {'max rel diff':>12}")
    for name in names:
        with tempfile.TemporaryDirectory(prefix="aicosim_loopfmu_") as tmp:
            with load_system(rep.ssps[name]) as system:
                n = min(steps, round((system.stop_time - system.start_time) / system.step_size))
                stop = system.start_time + n * system.step_size
                t = time.perf_counter()
                fmu = export_loop(system, Path(tmp) / f"{name}.fmu")
                t_export = time.perf_counter() - t
                t = time.perf_counter()
                with Execution(system, stop_time=stop) as ex:
                    ex.advance()
                    ours = ex.result()
                t_ours = time.perf_counter() - t
                h, k = system.step_size, len(system.components)
            t = time.perf_counter()
            theirs = fmpy_steps(fmu, stop, h, Path(tmp))
            t_fmu = time.perf_counter() - t
        d = max(float(np.max(np.abs(ours[c] - v))) / max(1.0, float(np.max(np.abs(ours[c]))))
                for c, v in theirs.items())
        print(f"{name:<24} {n:>6} {k:>4} {1e6 * t_ours / n:19.1f} {1e6 * t_fmu / n:16.1f} "
              f"{t_fmu / t_ours:6.2f} {t_export:8.2f} {d:12.2g}", flush=True)


if __name__ == "__main__":
    main()
    from aicosim.fmi import exit_process  # pythonfmu FMUs may abort a normal exit

    exit_process()
