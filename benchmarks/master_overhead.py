"""Master overhead per macro step, against the FMI floor, plain Python and libcosim.

Usage::

    python benchmarks/master_overhead.py [--steps 20000] [--repeat 3]

For loops of 2, 4 and 8 trivial FMUs (a discrete integrator and a chain of
gains feeding back into it, the test FMUs in ``tests/testfmus``) it prints
microseconds per macro step for

* our master, Gauss-Seidel and Jacobi (``Execution.advance``);
* the *FMI floor*: the same raw ctypes calls our master makes per step
  (``fmi2SetReal`` for components with inputs, ``fmi2DoStep``, ``fmi2GetReal``)
  on the same instances, in a bare loop, timed alone;
* a direct in-process loop calling the same Python slave classes
  (``set_real``/``do_step``/``get_real``) without FMI;
* libcosim (libcosimpy) on the same SSP (Jacobi, its own thread pool).

Ratios are computed from figures measured in the same run.  Each figure is
the best of ``--repeat`` runs (timing noise on a shared machine is one-sided).
``--cpu`` times with the process's CPU time instead of the wall clock: on a
machine shared with other work it is not inflated by the time the process
waits for a core (libcosim's figure then counts its worker threads too).
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / "tests"))


def make_loop(folder: Path, n: int) -> Path:
    from aicosim.ssdwrite import Comp, write_loop

    comps = [Comp("integrator", "TestIntegrator", ["u"], ["x"], {"x0": 1.0})]
    conns = []
    prev = "integrator.x"
    for i in range(1, n):
        k = -0.5 if i == 1 else 1.0
        comps.append(Comp(f"g{i}", "TestGain", ["u"], ["y"], {"k": k}))
        conns.append((prev, f"g{i}.u"))
        prev = f"g{i}.y"
    conns.append((prev, "integrator.u"))
    return write_loop(folder / f"chain{n}", f"chain{n}", comps, conns, stop=1000.0, step=0.001)


CLOCK = time.perf_counter


def bench_master(ssp: Path, algorithm: str, steps: int) -> float:
    from aicosim.loading import load_system
    from aicosim.stepping import Execution

    with load_system(ssp) as system, Execution(system, algorithm=algorithm) as ex:
        ex.initialize()
        ex.advance(200)
        t = CLOCK()
        ex.advance(steps)
        return (CLOCK() - t) / steps * 1e6


def floor_calls(ex):
    """The raw calls our master makes per macro step for every component of ``ex``, in order."""
    calls = []
    for name in ex.order:
        p = ex._plans[name]
        comp = p.inst.component
        if p.n_in:
            calls.append((p.inst.raw_set_real, (comp, p.in_vr, p.n_in, p.in_ptr)))
        calls.append((p.inst.raw_do_step, (comp, 1.0, ex.h, 1)))
        if p.n_out:
            calls.append((p.inst.raw_get_real, (comp, p.out_vr, p.n_out, p.out_ptr)))
    return calls


def bench_floor(ssp: Path, steps: int) -> float:
    from aicosim.loading import load_system
    from aicosim.stepping import Execution

    with load_system(ssp) as system, Execution(system) as ex:
        ex.initialize()
        calls = floor_calls(ex)
        t = CLOCK()
        for _ in range(steps):
            for f, a in calls:
                f(*a)
        return (CLOCK() - t) / steps * 1e6


def bench_python(n: int, steps: int) -> float:
    from testfmus.blocks_fmu import TestGain, TestIntegrator

    integ = TestIntegrator(instance_name="integrator")
    gains = [TestGain(instance_name=f"g{i}") for i in range(1, n)]
    gains[0].k = -0.5
    slaves = gains + [integ]
    for s in slaves:
        s.exit_initialization_mode()
    # value references: gain u=1, y=2; integrator u=1, x=2
    t0 = CLOCK()
    x = integ.get_real([2])
    for _ in range(steps):
        v = x
        for g in gains:
            g.set_real([1], v)
            g.do_step(1.0, 0.001)
            v = g.get_real([2])
        integ.set_real([1], v)
        integ.do_step(1.0, 0.001)
        x = integ.get_real([2])
    return (CLOCK() - t0) / steps * 1e6


def bench_libcosim(ssp: Path, steps: int) -> float:
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level

    log_output_level(CosimLogLevel.WARNING)
    ex = CosimExecution.from_ssp_file(str(ssp), step_size=1_000_000)
    ex.step(100)
    t = CLOCK()
    ex.step(steps)
    return (CLOCK() - t) / steps * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20000, help="macro steps per measurement")
    ap.add_argument("--repeat", type=int, default=3, help="runs of each figure (the best is printed)")
    ap.add_argument("--sizes", default="2,4,8", help="comma-separated numbers of FMUs in the chains")
    ap.add_argument("--cpu", action="store_true", help="time with process CPU time (a shared machine)")
    ap.add_argument("--doc", default="", help="also write the table into this Markdown file's generated block "
                    "(docs/performance.md)")
    args = ap.parse_args()
    global CLOCK
    CLOCK = time.process_time if args.cpu else time.perf_counter
    from aicosim.building import build

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        loops = tmp / "loops"
        sizes = [int(s) for s in args.sizes.split(",")]
        for n in sizes:
            make_loop(loops, n)
        rep = build(ROOT, tmp / "out", extra_packages={"testfmus": ROOT / "tests" / "testfmus"},
                    ssp_roots=[loops])
        rows = []
        for n in sizes:
            ssp = rep.ssps[f"chain{n}"]
            best = lambda f: min(f() for _ in range(args.repeat))  # noqa: E731
            gs = best(lambda: bench_master(ssp, "gauss-seidel", args.steps))
            jac = best(lambda: bench_master(ssp, "jacobi", args.steps))
            floor = best(lambda: bench_floor(ssp, args.steps))
            py = best(lambda: bench_python(n, args.steps))
            lc = best(lambda: bench_libcosim(ssp, max(2000, args.steps // 5)))
            rows.append((n, gs, jac, floor, py, lc))
    out = [f"master overhead, us per macro step ({args.steps} steps, best of {args.repeat}, "
           f"{'CPU' if args.cpu else 'wall'} time)",
           f"{'FMUs':>4} {'GS':>8} {'Jacobi':>8} {'floor':>8} {'python':>8} {'libcosim':>9}"
           f" {'GS/floor':>9} {'J/floor':>8} {'lc/GS':>7} {'lc/J':>7}"]
    for n, gs, jac, floor, py, lc in rows:
        out.append(f"{n:>4} {gs:8.2f} {jac:8.2f} {floor:8.2f} {py:8.2f} {lc:9.2f}"
                   f" {gs / floor:9.2f} {jac / floor:8.2f} {lc / gs:7.1f} {lc / jac:7.1f}")
    print("\n".join(out))
    if args.doc:
        from docblock import replace_block

        cmd = "python benchmarks/master_overhead.py " + " ".join(sys.argv[1:])
        replace_block(Path(args.doc), "master_overhead", "\n".join(out), cmd)

if __name__ == "__main__":
    main()
    from aicosim.fmi import exit_process  # pythonfmu FMUs may abort a normal exit

    exit_process()
