"""Per-step cost of the HONNUModelController FMU (Shafiq & Butt 2011), Newton-Raphson included.

Usage::

    python benchmarks/honn_cost.py [--repeat 3] [--steps 20000]

For each HONN loop (``honn_hammerstein``, ``honn_dcmotor``, ``honn_scalar``) it

1. runs the loop once with our master (Gauss-Seidel) and records the controller's
   inputs ``r``, ``y`` and its ``nr_iterations``; prints the master's wall time per
   macro step for the whole loop (three FMUs);
2. replays those inputs into a fresh instance of the controller FMU alone (fmpy,
   ``fmi2SetReal`` r, y / ``fmi2DoStep`` / ``fmi2GetReal`` u, iterations): the same
   inputs give the same trajectory (checked), so this is the controller's own cost
   per sample, FMI calls included; and fits ``cost = a + b * iterations`` to the
   median cost at each iteration count (the marginal cost of one Newton-Raphson
   iteration; medians, because a shared machine adds one-sided outliers);
3. times the core's pieces of one sample without FMI, as the IMC calls them (the power row
   of the new input, the model output from the rows, the learning step, the regrouping,
   one ``newton_umodel`` call at the loop's mean iteration count).

Each figure is the best of ``--repeat`` runs (timing noise on a shared machine is
one-sided).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from standalone import standalone_fmu  # noqa: E402

LOOPS = ("honn_hammerstein", "honn_dcmotor", "honn_scalar")


def record(ssp: Path, steps: int):
    from aicosim.loading import load_system
    from aicosim.stepping import Execution

    with load_system(ssp) as system:
        params = dict(system.component("honn").values)
        with Execution(system, stop_time=None) as ex:
            n = min(steps, int(round((ex.stop - ex.start) / ex.h)))
            t = time.perf_counter()
            ex.advance(n)
            loop_us = (time.perf_counter() - t) / n * 1e6
            res = ex.result()
    return res, params, loop_us


def replay(fmu_path: Path, params: dict, r: np.ndarray, y: np.ndarray, h: float):
    with standalone_fmu(fmu_path, {name: value for name, (value, *_rest) in params.items()}, "honn") as (fmu, var):
        vin = [var["r"].valueReference, var["y"].valueReference]
        vout = [var["u"].valueReference, var["nr_iterations"].valueReference]
        n = len(r)
        cost = np.empty(n)
        out = np.empty((n, 2))
        t = 0.0
        clock = time.perf_counter
        for k in range(n):
            t0 = clock()
            fmu.setReal(vin, [r[k], y[k]])
            fmu.doStep(t, h)
            out[k] = fmu.getReal(vout)
            cost[k] = clock() - t0
            t += h
    return cost * 1e6, out


def core_pieces(iterations: float, repeat: int):
    """The pieces of one IMC sample, as ``HONNUModelIMC.step`` calls them (us each)."""
    import timeit

    from aicosim.controllers.honn_umodel import HONN, newton_umodel

    h = HONN(3, 3, seed=1)
    rows = h.power_rows([0.2, 0.1, -0.1])
    v = np.array(h.feature_list(rows))
    z = float(h.w.dot(v))
    n = 2000

    def best(f):
        return min(timeit.repeat(f, number=n, repeat=repeat)) / n * 1e6
    power = best(lambda: h.power_row(0.2))
    out = best(lambda: float(h.w.dot(np.array(h.feature_list(rows)))))
    learn = best(lambda: h.learn_features(v, z, z))          # e = 0: the weights stay as they are
    regroup = best(lambda: h.alpha_list(h.w.tolist(), rows))
    # a root-finding call with about `iterations` damped steps: mu chosen so that (1 - mu)^k ~ tol
    k = max(1, int(round(iterations)))
    alpha = [0.1, 1.0, 0.3, 0.5]
    res = newton_umodel(alpha, 1.0, 0.0, mu=0.8, tol=1e-10, max_iter=k)
    nr = best(lambda: newton_umodel(alpha, 1.0, 0.0, mu=0.8, tol=1e-10, max_iter=k))
    return power, out, learn, regroup, nr, res.iterations


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--steps", type=int, default=20000, help="samples per loop (at most the loop's run)")
    args = ap.parse_args(argv)

    from aicosim.building import build

    built = build(ROOT)
    fmu = built.fmus["HONNUModelController"]
    print(f"HONNUModelController per-step cost (best of {args.repeat}), us = microseconds")
    print(f"{'loop':18s} {'steps':>6s} {'loop/step':>10s} {'ctrl/step':>10s} {'median':>8s} {'NR it':>6s} "
          f"{'max it':>6s} {'a (us)':>8s} {'b (us/it)':>9s}")
    mean_it = []
    for loop in LOOPS:
        best_loop, best = np.inf, None
        for _ in range(args.repeat):
            res, params, loop_us = record(built.ssps[loop], args.steps)
            best_loop = min(best_loop, loop_us)
        h = float(res["time"][1] - res["time"][0])
        # row k+1 records the inputs the controller used in the step from row k, and its outputs
        r, y = res["honn.r"][1:], res["honn.y"][1:]
        it_rec = res["honn.nr_iterations"][1:]
        for _ in range(args.repeat):
            cost, out = replay(fmu, params, r, y, h)
            if best is None or np.mean(cost) < np.mean(best[0]):
                best = (cost, out)
        cost, out = best
        assert np.array_equal(out[:, 1], it_rec), "replay diverged from the loop run"
        # robust fit: the median cost at each iteration count (>= 20 samples), weighted by the count
        ks = [k for k in np.unique(it_rec) if np.sum(it_rec == k) >= 20]
        med = np.array([np.median(cost[it_rec == k]) for k in ks])
        wts = np.sqrt([np.sum(it_rec == k) for k in ks])
        if len(ks) >= 2:
            A = np.column_stack([np.ones(len(ks)), ks]) * wts[:, None]
            (a, b), *_ = np.linalg.lstsq(A, med * wts, rcond=None)
        else:
            a, b = float(med[0]), float("nan")
        mean_it.append(float(np.mean(it_rec)))
        print(f"{loop:18s} {len(r):6d} {best_loop:10.1f} {np.mean(cost):10.1f} {np.median(cost):8.1f} "
              f"{np.mean(it_rec):6.1f} {int(np.max(it_rec)):6d} {a:8.1f} {b:9.2f}")
    power, out, learn, regroup, nr, k = core_pieces(np.mean(mean_it), args.repeat)
    print(f"\ncore pieces of a sample (N = 3, n = 3, 20 weights, no FMI): power row of the new input {power:.1f} us, "
          f"model output (terms, dot) {out:.1f} us, learning {learn:.1f} us, regroup {regroup:.1f} us, "
          f"newton_umodel with {k} iterations {nr:.1f} us ({nr / k:.2f} us/iteration)")


if __name__ == "__main__":
    main()
    from aicosim.fmi import exit_process  # pythonfmu FMUs may abort a normal exit

    exit_process()
