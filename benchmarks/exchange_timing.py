"""Every loop in three importers: wall time per loop and the largest difference from our master.

Usage::

    python benchmarks/exchange_timing.py [--steps 2000] [--loops a,b,...]

For each built loop (``ssp/``), run for at most ``--steps`` base steps: our
master (Jacobi, libcosim's clock and decimation), libcosim (libcosimpy), ecos
through ecospy (in process) and, for single-rate loops, the loop exported as
one container FMU run by fmpy (a loop with linear transformations on its
connections cannot be exported: "nan").  Prints the wall time of each and the largest
relative difference of each importer from our matching Jacobi run (see
``tests/cosim_harness.py`` for what "matching" means per importer).
"""
from __future__ import annotations

import argparse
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
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--loops", help="comma-separated loop names (default: all)")
    args = ap.parse_args()

    import numpy as np
    from fmpy import simulate_fmu

    from aicosim.building import build
    from aicosim.errors import UserError
    from aicosim.exporting import export_container
    from aicosim.loading import load_system
    from aicosim.stepping import Execution
    from cosim_harness import compare, ecos_run, libcosim_run

    rep = build(ROOT)
    names = args.loops.split(",") if args.loops else sorted(rep.ssps)
    print(f"{'loop':<24} {'steps':>6} {'ours s':>7} {'libcosim s':>10} {'ecos s':>7} {'fmu s':>7}"
          f" {'d libcosim':>10} {'d ecos':>8} {'d fmu':>8}")
    worst = {"libcosim": 0.0, "ecos": 0.0, "fmu": 0.0}
    for name in names:
        ssp = rep.ssps[name]
        with load_system(ssp) as system:
            stop = min(system.stop_time, args.steps * system.step_size)
            t = time.perf_counter()
            with Execution(system, algorithm="jacobi", stop_time=stop) as ex:
                ex.advance()
                ours = ex.result()
            t_ours = time.perf_counter() - t
            h, n = ex.h, ex.n_steps
            variables = [tuple(c.split(".", 1)) for c in ours.dtype.names[1:]]
            outputs = [f"{c.name}.{v}" for c in system.components for v, k in c.connectors.items()
                       if k == "output" and c.variables[v].type == "Real"]
            with Execution(system, algorithm="jacobi", stop_time=stop, record=outputs, slow_outputs="start",
                           clock="accumulate") as ex:
                ex.advance()
                ours_ecos = ex.result()
            multirate = any(c.step_hint for c in system.components)
            with Execution(system, algorithm="jacobi", stop_time=stop, clock="float",
                           slow_outputs="start" if multirate else "end") as ex:
                ex.advance()
                ours_fmu = ex.result()
            t = time.perf_counter()
            d_lc = max(compare(ours, libcosim_run(ssp, h, stop, variables), rtol=1.0).values())
            t_lc = time.perf_counter() - t
            t = time.perf_counter()
            d_ec = max(compare(ours_ecos, ecos_run(ssp, h, stop, [tuple(o.split(".", 1)) for o in outputs]),
                               rtol=1.0).values())
            t_ec = time.perf_counter() - t
            t_fmu, d_fmu = float("nan"), float("nan")
            with tempfile.TemporaryDirectory() as tmp:
                try:
                    fmu = export_container(system, Path(tmp) / f"{name}.fmu", stop_time=stop)
                except UserError:
                    fmu = None
                if fmu is not None:
                    t = time.perf_counter()
                    theirs = simulate_fmu(str(fmu), stop_time=stop, output_interval=h)
                    t_fmu = time.perf_counter() - t
                    m = min(len(theirs), len(ours_fmu))
                    d_fmu = max(float(np.max(np.abs(theirs[c][:m] - ours_fmu[c][:m])))
                                / max(1.0, float(np.max(np.abs(ours_fmu[c][:m])))) for c in theirs.dtype.names[1:])
        worst["libcosim"] = max(worst["libcosim"], d_lc)
        worst["ecos"] = max(worst["ecos"], d_ec)
        if d_fmu == d_fmu:
            worst["fmu"] = max(worst["fmu"], d_fmu)
        print(f"{name:<24} {n:>6} {t_ours:7.2f} {t_lc:10.2f} {t_ec:7.2f} {t_fmu:7.2f}"
              f" {d_lc:10.2g} {d_ec:8.2g} {d_fmu:8.2g}", flush=True)
    print("largest relative difference: " + ", ".join(f"{k} {v:.2g}" for k, v in worst.items()))


if __name__ == "__main__":
    main()
    from aicosim.fmi import exit_process  # pythonfmu FMUs may abort a normal exit

    exit_process()
