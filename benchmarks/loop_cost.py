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
    ap.add_argument("--doc", default="", help="also write the tables into this Markdown file's generated block "
                    "(docs/performance.md)")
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
                                          ex.multiples[c.name], h, med(call_t[c.name]), med(own[c.name])))
            print(f"  measured {name}", file=sys.stderr, flush=True)
    text = report(rows, comps, reps, steps)
    print(text)
    if args.doc:
        from docblock import replace_block

        replace_block(Path(args.doc), "loop_cost", text, "python benchmarks/loop_cost.py --doc " + args.doc)
        print(f"wrote the tables into {args.doc}", file=sys.stderr)


#: issue 18's targets for each model's own compute (us): per sample for the controllers, per 1 ms
#: of simulated time for the RK4 plants
TARGETS = {"LNTController": 5, "GDNNController": 5, "LinearAdaptiveFilterController": 5, "PIDController": 5,
           "AdaptiveBacksteppingController": 5, "HONNUModelController": 20, "AdaptiveIMCController": 20,
           "UModelLFFC": 20}
RK4_PLANTS = {"SingleLinkArm": 5, "ScalarNonlinearPlant": 5, "CrouzetDCMotor": 5, "PumpFlow": 5,
              "TwoLinkArm": 5, "MA3000Arm": 5}
#: the loop/floor target of the 1 kHz loops
RATIO_TARGET = 1.5


def report(rows, comps, reps: int, steps: int) -> str:
    """The three tables (loops, models, components) as text, the models' figures against their targets."""
    out = [f"loops, Gauss-Seidel, us per macro step (median of {reps} interleaved repeats of {steps} steps;"
           " shared machine: compare within this run)",
           f"  {'loop':24s} {'rate':>8s} {'FMUs':>4s} {'loop':>9s} {'floor':>8s} {'ratio':>6s}  target"]
    for name, rate, n, lt, ft in rows:
        r = f"{rate / 1000:g} kHz" if rate >= 1000 else f"{rate:g} Hz"
        goal = ("met" if lt / ft <= RATIO_TARGET else "missed") if rate >= 1000 else "-"
        out.append(f"  {name:24s} {r:>8s} {n:4d} {lt:9.1f} {ft:8.1f} {lt / ft:6.2f}  {goal}")
    out.append("models: own compute per own step (median over the loops and components that use the model, "
               "its range) and per ms of simulated time")
    out.append(f"  {'FMU':32s} {'uses':>4s} {'step':>8s} {'own':>7s} {'min':>7s} {'max':>7s} {'per ms':>7s}"
               f" {'target':>7s}")
    by_model: dict[str, list] = {}
    for loop, c, fmu, m, h, ct, oc in comps:
        by_model.setdefault(fmu, []).append((oc, h * m))
    for fmu, xs in sorted(by_model.items()):
        own = [x[0] for x in xs]
        hm = statistics.median(x[1] for x in xs)
        per_ms = statistics.median(o / (hh * 1e3) for o, hh in xs)
        if fmu in TARGETS:
            target, value = TARGETS[fmu], statistics.median(own)
        elif fmu in RK4_PLANTS:
            target, value = RK4_PLANTS[fmu], per_ms
        else:
            target = value = None
        goal = "" if target is None else f"{target:4d} {'met' if value <= target else 'missed'}"
        out.append(f"  {fmu:32s} {len(xs):4d} {hm * 1e3:6.3g}ms {statistics.median(own):7.1f} {min(own):7.1f}"
                   f" {max(own):7.1f} {per_ms:7.2f} {goal}")
    out.append("components: us per own step in the loop (its FMI calls, timed) and own compute beyond a trivial FMU")
    out.append(f"  {'loop':24s} {'component':12s} {'FMU':32s} {'every':>5s} {'calls':>8s} {'own':>8s}")
    for loop, c, fmu, m, h, ct, oc in comps:
        out.append(f"  {loop:24s} {c:12s} {fmu:32s} {m:5d} {ct:8.1f} {oc:8.1f}")
    return "\n".join(out)

if __name__ == "__main__":
    main()
    from aicosim.fmi import exit_process  # pythonfmu FMUs may abort a normal exit

    exit_process()
