"""Where a loop's time goes, function by function: the profile behind each missed speed target.

Usage::

    python benchmarks/profile_loop.py LOOP [--steps 5000] [--top 15] [--warm 200]

The loop (default parameters, Gauss-Seidel, as ``aicosim run`` steps it) is advanced ``--warm``
macro steps, then ``--steps`` macro steps under :mod:`cProfile`.  Our FMUs run their Python in this
process (pythonfmu calls the slave on the calling thread), so the profile sees every model's Python
functions and the numpy calls they make.  Printed, per macro step of the loop:

* the loop's time per step without the profiler, for scale;
* the ``--top`` functions by their own time (``tottime``), with calls per step, own and cumulative
  time in us per step, and their share of the profiled total;
* the same per source file of the project (``controllers/...``, ``plants/...``, ``aicosim/...``):
  what each model and the master cost in Python.

The FMI calls themselves (ctypes into pythonfmu's C++, which builds the argument lists and calls
the slave) are not Python functions to the profiler: their time is the own time of the master's
compiled step (``<aicosim gauss-seidel step>``), which is therefore the floor plus the master.
The profiler adds a fixed cost to every Python call it sees, so functions made of many small calls
look dearer than they are; compare the shares, and use ``benchmarks/loop_cost.py`` for the
figures the targets are checked against.
"""
from __future__ import annotations

import argparse
import cProfile
import pstats
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def _project_file(file: str) -> str | None:
    """``controllers/x.py``, ``plants/x.py`` or ``aicosim/x.py`` for a project source file, wherever it
    was loaded from (the checkout, an installed package or an FMU's unpacked ``resources/``)."""
    parts = Path(file).parts
    for i in range(len(parts) - 1, -1, -1):
        if parts[i] in ("controllers", "plants"):
            return "/".join(parts[i:])
    for i in range(len(parts) - 1, -1, -1):
        if parts[i] == "aicosim":
            return "/".join(parts[i:])
    return None


def _where(key: tuple) -> str:
    """``file:line(function)`` with a project file named as :func:`_project_file` names it."""
    file, line, func = key
    if file == "~":                                   # a built-in function
        return func
    name = _project_file(file) or Path(file).name
    return f"{name}:{line}({func})"


def profile(loop: str, steps: int, warm: int) -> tuple[float, pstats.Stats]:
    from aicosim.building import build
    from aicosim.loading import load_system
    from aicosim.stepping import Execution

    b = build(ROOT)
    if loop not in b.ssps:
        raise SystemExit(f"profile_loop.py: error: unknown loop {loop!r} (loops: {', '.join(sorted(b.ssps))})")
    with load_system(b.ssps[loop]) as system:
        span = (warm + 2 * steps + 10) * system.step_size
        with Execution(system, stop_time=(system.start_time or 0.0) + span) as ex:
            ex.initialize()
            ex.advance(warm)
            t = time.perf_counter()
            ex.advance(steps)
            plain = (time.perf_counter() - t) / steps * 1e6
            prof = cProfile.Profile()
            prof.enable()
            ex.advance(steps)
            prof.disable()
    return plain, pstats.Stats(prof)


def report(loop: str, steps: int, plain: float, stats: pstats.Stats, top: int) -> str:
    entries = stats.stats          # key -> (primitive calls, calls, tottime, cumtime, callers)
    total = sum(v[2] for v in entries.values())
    per = 1e6 / steps
    out = [f"{loop}: {plain:.1f} us per macro step without the profiler; profiled {steps} steps, "
           f"{total * per:.1f} us per step in the profile",
           f"  {'calls/step':>10s} {'own us':>8s} {'cum us':>8s} {'share':>6s}  function"]
    ranked = sorted(entries.items(), key=lambda kv: kv[1][2], reverse=True)
    for key, (_, ncalls, tt, ct, _) in ranked[:top]:
        out.append(f"  {ncalls / steps:10.2f} {tt * per:8.2f} {ct * per:8.2f} {tt / total:6.1%}  {_where(key)}")
    files: dict[str, list[float]] = {}
    for key, (_, ncalls, tt, _, _) in entries.items():
        f = _project_file(key[0])
        if f is not None:
            acc = files.setdefault(f, [0.0, 0])
            acc[0] += tt
            acc[1] += ncalls
    out.append("  own time per project file (Python only; numpy and builtins they call are counted apart):")
    for f, (tt, ncalls) in sorted(files.items(), key=lambda kv: kv[1][0], reverse=True):
        out.append(f"  {ncalls / steps:10.2f} {tt * per:8.2f} {'':8s} {tt / total:6.1%}  {f}")
    return "\n".join(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("loop", help="a loop name as in ssp/ (see `aicosim list`)")
    ap.add_argument("--steps", type=int, default=5000, help="profiled macro steps")
    ap.add_argument("--warm", type=int, default=200, help="macro steps before the profile")
    ap.add_argument("--top", type=int, default=15, help="functions listed")
    args = ap.parse_args()
    for name, v in (("--steps", args.steps), ("--top", args.top)):
        if v < 1:
            ap.error(f"{name} must be at least 1 (got {v})")
    if args.warm < 0:
        ap.error(f"--warm must be at least 0 (got {args.warm})")
    plain, stats = profile(args.loop, args.steps, args.warm)
    print(report(args.loop, args.steps, plain, stats, args.top))


if __name__ == "__main__":
    main()
    from aicosim.fmi import exit_process  # pythonfmu FMUs may abort a normal exit

    exit_process()
