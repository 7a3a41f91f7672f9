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
(measured in the loop, with a timer around each call) and its **own compute** two ways:

* ``own*``: that time minus the same timed calls on a trivial FMU that set and read as many values
  as the component (pythonfmu builds a Python list of the value references and values of every
  call, so a controller whose 15 outputs are read pays for 15 values); this is what the model
  (facade and core) costs beyond *its* FMI calls, the figure the issue's targets are checked against;
* ``own``: that time minus a trivial FMU's calls with one value each way.

Per model (the second table), own* is the median over the components that use it, and the RK4
plants' figure is also given per millisecond of simulated time.

The machine may be shared: every figure is the median of ``--repeat`` repeats, and the repeats
are interleaved (loop, floor, timed loop, timed floor; then the next repeat), so that a slow
phase of the machine touches loop and floor alike.  Compare figures of one run only.
"""
from __future__ import annotations

import argparse
import ctypes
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


def _timed(f, spent: dict, key, steps: dict | None = None):
    """``f`` with a timer around each call, its time added to ``spent[key]`` (and calls counted in ``steps``)."""
    clock = time.perf_counter

    def timed(*args):
        t = clock()
        st = f(*args)
        spent[key] += clock() - t
        if steps is not None:
            steps[key] += 1
        return st
    return timed


class Timed:
    """Put a timer around every raw FMI call of every instance of ``ex`` (undone by :meth:`undo`)."""

    NAMES = ("raw_set_real", "raw_do_step", "raw_get_real")

    def __init__(self, ex):
        self.ex = ex
        self.spent = {n: 0.0 for n in ex.instances}
        self.steps = {n: 0 for n in ex.instances}
        self.saved = {}
        for name, inst in ex.instances.items():
            self.saved[name] = {a: getattr(inst, a) for a in self.NAMES}
            inst.raw_set_real = _timed(inst.raw_set_real, self.spent, name)
            inst.raw_get_real = _timed(inst.raw_get_real, self.spent, name)
            inst.raw_do_step = _timed(inst.raw_do_step, self.spent, name, self.steps)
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


def same_calls(cx, n_in: int, n_out: int, h: float, steps: int) -> float:
    """us per step of the three timed calls on a trivial FMU (the chain's first gain) with ``n_in``
    values set and ``n_out`` read (its one input and output, repeated): the FMI calls of a component
    with that many connected values, without its model."""
    p = cx._plans["g1"]
    comp, inst = p.inst.component, p.inst
    vin = (ctypes.c_uint * max(1, n_in))(*[p.in_vr[0]] * max(1, n_in))
    vout = (ctypes.c_uint * max(1, n_out))(*[p.out_vr[0]] * max(1, n_out))
    xin, xout = (ctypes.c_double * max(1, n_in))(), (ctypes.c_double * max(1, n_out))()
    spent = {0: 0.0}
    setr = _timed(inst.raw_set_real, spent, 0)
    step = _timed(inst.raw_do_step, spent, 0)
    getr = _timed(inst.raw_get_real, spent, 0)
    t = 1.0
    for _ in range(steps):
        if n_in:
            setr(comp, vin, n_in, xin)
        step(comp, t, h, 1)
        if n_out:
            getr(comp, vout, n_out, xout)
    return spent[0] / steps * 1e6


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
    wanted = [n for n in args.loops.split(",") if n]
    unknown = [n for n in wanted if n not in b.ssps]
    if unknown:
        ap.error(f"unknown loop(s) {', '.join(unknown)} (loops: {', '.join(sorted(b.ssps))})")
    names = [n for n in sorted(b.ssps) if not wanted or n in wanted]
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
                    own_same = {c: [] for c in ex.instances}
                    sizes = {c: (ex._plans[c].n_in, ex._plans[c].n_out) for c in ex.instances}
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
                        same = {sz: same_calls(cx, *sz, h, steps) for sz in set(sizes.values())}
                        for c, us in tl.per_step().items():
                            call_t[c].append(us)
                            own[c].append(us - trivial)
                            own_same[c].append(us - same[sizes[c]])
                    rate = 1.0 / h
                    rows.append((name, rate, len(ex.instances), med(loop_t), med(floor_t)))
                    for c in system.components:
                        if call_t[c.name]:
                            comps.append((name, c.name, c.source.rsplit("/", 1)[-1].removesuffix(".fmu"),
                                          ex.multiples[c.name], h, sizes[c.name], med(call_t[c.name]),
                                          med(own[c.name]), med(own_same[c.name])))
            print(f"  measured {name}", file=sys.stderr, flush=True)
    text = report(rows, comps, reps, steps)
    print(text)
    if args.doc:
        from docblock import replace_block

        replace_block(Path(args.doc), "loop_cost", text, "python benchmarks/loop_cost.py " + " ".join(sys.argv[1:]))
        print(f"wrote the tables into {args.doc}", file=sys.stderr)


#: issue 18's targets for each model's own compute beyond its FMI calls (own*, us): per sample for the
#: controllers, per 1 ms of simulated time for the RK4 plants
TARGETS = {"LNTController": 5, "GDNNController": 5, "LinearAdaptiveFilterController": 5, "PIDController": 5,
           "AdaptiveBacksteppingController": 5, "HONNUModelController": 20, "AdaptiveIMCController": 20,
           "UModelLFFC": 20}
RK4_PLANTS = {"SingleLinkArm": 5, "ScalarNonlinearPlant": 5, "CrouzetDCMotor": 5, "PumpFlow": 5,
              "TwoLinkArm": 5, "MA3000Arm": 5}
#: the loop/floor target of the 1 kHz loops
RATIO_TARGET = 1.5


def report(rows, comps, reps: int, steps: int) -> str:
    """The three tables (loops, models, components) as text, the models' figures against their targets."""
    out = [f"loops, Gauss-Seidel, us per macro step (median of {reps} interleaved repeat(s) of {steps} steps;"
           " shared machine: compare within this run)",
           f"  {'loop':24s} {'rate':>8s} {'FMUs':>4s} {'loop':>9s} {'floor':>8s} {'ratio':>6s}  target"]
    for name, rate, n, lt, ft in rows:
        r = f"{rate / 1000:g} kHz" if rate >= 1000 else f"{rate:g} Hz"
        goal = ("met" if lt / ft <= RATIO_TARGET else "missed") if rate >= 1000 else "-"
        out.append(f"  {name:24s} {r:>8s} {n:4d} {lt:9.1f} {ft:8.1f} {lt / ft:6.2f}  {goal}")
    out.append("models: own compute per own step beyond the FMI calls of as many values (own*; median over the "
               "loops and components that use the model, its range), the same per ms of simulated time, and "
               "beyond a trivial FMU's one value each way (own)")
    out.append(f"  {'FMU':32s} {'uses':>4s} {'step':>8s} {'in/out':>6s} {'own*':>7s} {'min':>7s} {'max':>7s}"
               f" {'per ms':>7s} {'own':>7s}  target (us per step of own*, or per ms for an RK4 plant)")
    by_model: dict[str, list] = {}
    for loop, c, fmu, m, h, size, ct, oc, os_ in comps:
        by_model.setdefault(fmu, []).append((os_, h * m, oc, size))
    for fmu, xs in sorted(by_model.items()):
        own = [x[0] for x in xs]
        lo_h, hi_h = min(x[1] for x in xs) * 1e3, max(x[1] for x in xs) * 1e3
        step = f"{lo_h:g}ms" if lo_h == hi_h else f"{lo_h:g}-{hi_h:g}ms"
        per_ms = statistics.median(o / (hh * 1e3) for o, hh, _, _ in xs)
        if fmu in TARGETS:
            target, value, per = TARGETS[fmu], statistics.median(own), "step"
        elif fmu in RK4_PLANTS:
            target, value, per = RK4_PLANTS[fmu], per_ms, "ms"
        else:
            target = value = per = None
        goal = "" if target is None else f"{target:2d}/{per:4s} {'met' if value <= target else 'missed'}"
        sizes = sorted({x[3] for x in xs})
        size = f"{sizes[0][0]}/{sizes[0][1]}" + ("+" if len(sizes) > 1 else "")
        out.append(f"  {fmu:32s} {len(xs):4d} {step:>8s} {size:>6s} {statistics.median(own):7.1f}"
                   f" {min(own):7.1f} {max(own):7.1f} {per_ms:7.2f} {statistics.median(x[2] for x in xs):7.1f}  {goal}")
    out.append("components: us per own step in the loop (its FMI calls, timed), own compute beyond the calls of as "
               "many values (own*) and beyond a trivial FMU (own)")
    out.append(f"  {'loop':24s} {'component':12s} {'FMU':32s} {'every':>5s} {'in/out':>6s} {'calls':>8s} {'own*':>8s}"
               f" {'own':>8s}")
    for loop, c, fmu, m, h, size, ct, oc, os_ in comps:
        out.append(f"  {loop:24s} {c:12s} {fmu:32s} {m:5d} {f'{size[0]}/{size[1]}':>6s} {ct:8.1f} {os_:8.1f}"
                   f" {oc:8.1f}")
    return "\n".join(out)

if __name__ == "__main__":
    main()
    from aicosim.fmi import exit_process  # pythonfmu FMUs may abort a normal exit

    exit_process()
