"""Every loop in ``ssp/`` against the FMI floor of as many FMUs, and each FMU's own compute per step.

Usage::

    python benchmarks/loop_cost.py [--steps 2000] [--repeat 5] [--loops lnt_ex2_map,imc_nmp_sim]

For every loop (its default parameters, Gauss-Seidel) it prints, in microseconds per macro step:

* ``loop``: our master stepping the loop (``Execution.advance``);
* ``floor``: the FMI floor of the same calls: ``fmi2SetReal``, ``fmi2DoStep``, ``fmi2GetReal`` on as
  many trivial pythonfmu FMUs (the test gain/integrator chain of ``benchmarks/master_overhead.py``)
  in a bare loop, scaled by the calls per macro step when some components step at a slower rate;
* ``ratio`` = loop / floor (the target of issue 18 is <= 1.5 for the 1 kHz paper loops).

Then, for every component of every loop, the time of its own three FMI calls per step of its own
(measured in the loop, with a timer around each call) and its **own compute**: that time minus
the same timed calls on a trivial FMU, i.e. what the model (facade and core) costs beyond the
calls every pythonfmu FMU pays.

The machine may be shared: every figure is the median of ``--repeat`` repeats, and the repeats
are interleaved (loop, floor, timed loop, timed floor; then the next repeat), so that a slow
phase of the machine touches loop and floor alike.  Compare figures of one run only.
"""
from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from fractions import Fraction
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))

from master_overhead import floor_calls, make_loop  # noqa: E402

from aicosim.algorithms import make_algorithm  # noqa: E402


def time_floor(calls, steps: int) -> float:
    t = time.perf_counter()
    for _ in range(steps):
        for f, a in calls:
            f(*a)
    return (time.perf_counter() - t) / steps * 1e6


def time_advance(ex, steps: int) -> float:
    t = time.perf_counter()
    ex.advance(steps)
    return (time.perf_counter() - t) / steps * 1e6


class Timed:
    """Put a timer around every raw FMI call of every instance of ``ex`` (undone by :meth:`undo`)."""

    NAMES = ("raw_set_real", "raw_do_step", "raw_get_real")

    def __init__(self, ex):
        self.ex = ex
        self.spent = {n: 0.0 for n in ex.instances}
        self.steps = {n: 0 for n in ex.instances}
        self.saved = {}
        clock = time.perf_counter
        for name, inst in ex.instances.items():
            self.saved[name] = {a: getattr(inst, a) for a in self.NAMES}
            spent, steps = self.spent, self.steps

            def wrap(f, name=name, is_step=False):
                def timed(*args):
                    t = clock()
                    st = f(*args)
                    spent[name] += clock() - t
                    if is_step:
                        steps[name] += 1
                    return st
                return timed

            inst.raw_set_real = wrap(inst.raw_set_real)
            inst.raw_get_real = wrap(inst.raw_get_real)
            inst.raw_do_step = wrap(inst.raw_do_step, is_step=True)
        self._recompile()

    def _recompile(self) -> None:
        # the algorithm binds each instance's raw functions when it compiles its step function
        a = self.ex.algorithm
        self.ex.algorithm = make_algorithm(a.name, self.ex.system, self.ex._plans, self.ex.bus,
                                           slow_outputs=a.slow_outputs)

    def per_step(self) -> dict[str, float]:
        return {n: self.spent[n] / self.steps[n] * 1e6 for n in self.spent if self.steps[n]}

    def undo(self) -> None:
        for name, attrs in self.saved.items():
            for a, f in attrs.items():
                setattr(self.ex.instances[name], a, f)
        self._recompile()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=2000, help="macro steps per measurement")
    ap.add_argument("--repeat", type=int, default=5, help="interleaved repeats (medians are printed)")
    ap.add_argument("--loops", default="", help="comma-separated loop names (default: every loop in ssp/)")
    args = ap.parse_args()
    from aicosim.building import build
    from aicosim.loading import load_system
    from aicosim.stepping import Execution

    b = build(ROOT)
    names = [n for n in sorted(b.ssps) if not args.loops or n in args.loops.split(",")]
    med = statistics.median
    rows, comps = [], []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        sizes = set()
        with_systems = {}
        for name in names:
            with load_system(b.ssps[name]) as s:
                sizes.add(max(2, len(s.components)))
        for n in sorted(sizes):
            make_loop(tmp / "loops", n)
        chains = build(ROOT, tmp / "out", extra_packages={"testfmus": ROOT / "tests" / "testfmus"},
                       ssp_roots=[tmp / "loops"]).ssps
        warm, reps, steps = 200, args.repeat, args.steps
        for name in names:
            with load_system(b.ssps[name]) as system:
                n = max(2, len(system.components))
                h = system.step_size
                span = (warm + 2 * reps * steps + 10) * h
                with Execution(system, stop_time=(system.start_time or 0.0) + span) as ex, \
                        load_system(chains[f"chain{n}"]) as csys, \
                        Execution(csys, stop_time=1000.0) as cx:
                    ex.initialize()
                    cx.initialize()
                    ex.advance(warm)
                    cx.advance(warm)
                    # calls per macro step relative to every component stepping at every step
                    share = float(sum(Fraction(1, m) for m in ex.multiples.values()) / len(ex.multiples))
                    fcalls = floor_calls(cx)
                    loop_t, floor_t, own = [], [], {c: [] for c in ex.instances}
                    call_t = {c: [] for c in ex.instances}
                    for _ in range(reps):
                        loop_t.append(time_advance(ex, steps))
                        floor_t.append(time_floor(fcalls, steps) * share * len(ex.multiples) / n)
                        tl, tc = Timed(ex), Timed(cx)
                        try:
                            ex.advance(steps)
                            cx.advance(steps)
                        finally:
                            tl.undo()
                            tc.undo()
                        trivial = med(tc.per_step().values())
                        for c, us in tl.per_step().items():
                            call_t[c].append(us)
                            own[c].append(us - trivial)
                    rate = 1.0 / h
                    rows.append((name, rate, len(ex.instances), med(loop_t), med(floor_t)))
                    for c in system.components:
                        if call_t[c.name]:
                            comps.append((name, c.name, c.source.rsplit("/", 1)[-1].removesuffix(".fmu"),
                                          ex.multiples[c.name], med(call_t[c.name]), med(own[c.name])))
            print(f"  measured {name}", file=sys.stderr, flush=True)
    print(f"loops, Gauss-Seidel, us per macro step (median of {reps} interleaved repeats of {steps} steps;"
          " shared machine: compare within this run)")
    print(f"  {'loop':24s} {'rate':>8s} {'FMUs':>4s} {'loop':>9s} {'floor':>8s} {'ratio':>6s}")
    for name, rate, n, lt, ft in rows:
        r = f"{rate / 1000:g} kHz" if rate >= 1000 else f"{rate:g} Hz"
        print(f"  {name:24s} {r:>8s} {n:4d} {lt:9.1f} {ft:8.1f} {lt / ft:6.2f}")
    print("components: us per own step in the loop (its FMI calls, timed) and own compute beyond a trivial FMU")
    print(f"  {'loop':24s} {'component':12s} {'FMU':32s} {'every':>5s} {'calls':>8s} {'own':>8s}")
    for loop, c, fmu, m, ct, oc in comps:
        print(f"  {loop:24s} {c:12s} {fmu:32s} {m:5d} {ct:8.1f} {oc:8.1f}")


if __name__ == "__main__":
    main()
    from aicosim.fmi import exit_process  # pythonfmu FMUs may abort a normal exit

    exit_process()
