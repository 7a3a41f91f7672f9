"""Peak memory of ``aicosim run`` against the length of the run (issue 12: memory stays flat).

Usage::

    python benchmarks/memory.py [--steps 100000 1000000] [--pythonpath DIR]

A small loop of test FMUs (a ramp through a chain of five gains: 11 recorded columns plus
time) is run by the command line in a fresh subprocess per measurement, writing its CSV; the
figure is the subprocess's peak resident set size (``ru_maxrss`` from ``os.wait4``), with its
wall time and the size of the CSV.  The last line is the ratio of the peak at the largest and
at the smallest number of steps; the target is at most 1.2 (rows are streamed to the file, so
memory must not grow with the run).  ``--pythonpath`` runs another checkout of aicosim (for a
before/after comparison on the same FMUs and loop).
"""
from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

STEP = 1e-3


def make_loop(folder: Path) -> Path:
    from aicosim.building import build
    from aicosim.ssdwrite import Comp, write_loop

    report = build(ROOT, ROOT / "tests" / "_build", extra_packages={"testfmus": ROOT / "tests" / "testfmus"},
                   ssp_roots=[], only=["TestRamp", "TestGain"])
    comps = [Comp("ramp", "TestRamp", [], ["y"], {"slope": 0.5})]
    conns, prev = [], "ramp.y"
    for i in range(1, 6):
        comps.append(Comp(f"g{i}", "TestGain", ["u"], ["y"], {"k": 1.0 + 0.1 * i}))
        conns.append((prev, f"g{i}.u"))
        prev = f"g{i}.y"
    loop = write_loop(folder / "chain", "chain", comps, conns, stop=1.0, step=STEP)
    (loop / "resources").mkdir(exist_ok=True)
    for name in ("TestRamp", "TestGain"):
        shutil.copy(report.fmus[name], loop / "resources" / f"{name}.fmu")
    return loop


def measure(loop: Path, steps: int, out: Path, pythonpath: str) -> tuple[float, float, int]:
    """(peak RSS in MiB, wall s, CSV bytes) of one run in a fresh process."""
    env = dict(os.environ, PYTHONPATH=pythonpath, OPENBLAS_NUM_THREADS="1")
    cmd = [sys.executable, "-m", "aicosim.cli", "run", str(loop), "--stop-time", repr(steps * STEP),
           "-o", str(out), "-q"]
    t = time.perf_counter()
    proc = subprocess.Popen(cmd, env=env, stderr=subprocess.PIPE, cwd=out.parent)
    _, status, usage = os.wait4(proc.pid, 0)
    wall = time.perf_counter() - t
    err = proc.stderr.read().decode()
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        raise SystemExit(f"run of {steps} steps failed ({proc.returncode}):\n{err}")
    return usage.ru_maxrss / 1024.0, wall, out.stat().st_size


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, nargs="+", default=[100_000, 1_000_000])
    ap.add_argument("--pythonpath", default=str(ROOT), help="the aicosim checkout to run (default: this one)")
    a = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="aicosim_bench_mem_") as tmp:
        loop = make_loop(Path(tmp))
        print(f"aicosim at {a.pythonpath}; loop: ramp -> 5 gains, 11 columns + time, step {STEP:g} s")
        print(f"{'steps':>10} {'peak RSS (MiB)':>15} {'wall (s)':>9} {'CSV (MB)':>9}")
        peaks = []
        for n in a.steps:
            out = Path(tmp) / f"run_{n}.csv"
            peak, wall, size = measure(loop, n, out, a.pythonpath)
            out.unlink()
            peaks.append(peak)
            print(f"{n:>10} {peak:>15.1f} {wall:>9.2f} {size / 1e6:>9.1f}", flush=True)
        ratio = peaks[-1] / peaks[0]
        print(f"peak at {a.steps[-1]} / peak at {a.steps[0]} steps: {ratio:.3f} (target <= 1.2)")


if __name__ == "__main__":
    main()
