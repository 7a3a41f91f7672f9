"""Cost of the FMU shim (binaries/linux64/<model>.so) against pythonfmu's own binary, per call.

Each FMU is unpacked twice: as built (the shim in front of ``<model>_pythonfmu.so``) and
with pythonfmu's library put back as ``<model>.so``.  Measured, interleaved (A B B A ...)
so that the load of the other helpers on the machine hits both alike:

* cold import: a fresh Python process per sample, time from loading the binary to the end of
  the first ``fmi2Instantiate`` (which imports numpy and the model), pairs of processes;
* instantiate: ``fmi2Instantiate`` (pythonfmu re-executes the entry module each time), both
  binaries loaded in one process, pairs of calls;
* ``fmi2DoStep`` and ``fmi2GetReal`` per call (raw ctypes functions, pre-built arguments),
  pairs of blocks of calls on two live instances.

Each pair runs the two binaries back to back (in a random order), so the load of
the machine hits both alike; the ratio printed is the median of the paired ratios
shim / pythonfmu.  Run:

    python3 benchmarks/shim_overhead.py [--fmus OutputFeedback TransferFunction] [--rounds 200]
"""
from __future__ import annotations

import argparse
import ctypes
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))


def unpack(fmu: Path, where: Path, native: bool) -> Path:
    d = where / (fmu.stem + ("_shim" if native else "_pythonfmu"))
    with zipfile.ZipFile(fmu) as z:
        z.extractall(d)
    lib = d / "binaries" / "linux64"
    if not native:
        shutil.copy(lib / f"{fmu.stem}_pythonfmu.so", lib / f"{fmu.stem}.so")
    return d


COLD = r'''
import sys, time
t0 = time.perf_counter()
from fmpy import read_model_description
from fmpy.fmi2 import FMU2Slave
d, model = sys.argv[1], sys.argv[2]
md = read_model_description(d + "/modelDescription.xml")
t1 = time.perf_counter()
f = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=model, instanceName="x")
f.instantiate()
t2 = time.perf_counter()
print(t2 - t1, flush=True)
import os; os._exit(0)
'''


def cold(d: Path, model: str) -> float:
    r = subprocess.run([sys.executable, "-c", COLD, str(d), model], capture_output=True, text=True, timeout=300)
    return float(r.stdout.strip().splitlines()[-1])


class Live:
    """One initialised instance of an unpacked FMU, with raw ctypes functions."""

    def __init__(self, d: Path, model: str):
        from fmpy import read_model_description
        from fmpy.fmi2 import FMU2Slave

        md = read_model_description(str(d / "modelDescription.xml"))
        self.f = f = FMU2Slave(guid=md.guid, unzipDirectory=str(d), modelIdentifier=model, instanceName="x")
        f.instantiate()
        f.setupExperiment(startTime=0.0)
        f.enterInitializationMode()
        f.exitInitializationMode()
        self.h = float(md.defaultExperiment.stepSize)
        outs = [v.valueReference for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
        self.vr = (ctypes.c_uint * len(outs))(*outs)
        self.n = len(outs)
        self.vals = (ctypes.c_double * len(outs))()
        fn = f._functions
        self.do_step, self.get_real, self.comp = fn["fmi2DoStep"], fn["fmi2GetReal"], f.component
        self.k = 0

    def steps(self, n: int) -> float:
        do_step, comp, h, k = self.do_step, self.comp, self.h, self.k
        t0 = time.perf_counter()
        for i in range(k, k + n):
            do_step(comp, i * h, h, 1)
        dt = (time.perf_counter() - t0) / n
        self.k += n
        return dt

    def gets(self, n: int) -> float:
        get_real, comp, vr, m, vals = self.get_real, self.comp, self.vr, self.n, self.vals
        t0 = time.perf_counter()
        for _ in range(n):
            get_real(comp, vr, m, vals)
        return (time.perf_counter() - t0) / n

    def instantiate(self) -> float:
        f = self.f
        t0 = time.perf_counter()
        c = f.fmi2Instantiate(b"y", 1, f.guid.encode(), Path(f.unzipDirectory, "resources").as_uri().encode(),
                              ctypes.byref(f.callbacks), 0, 0)
        dt = time.perf_counter() - t0
        f.fmi2FreeInstance(c)
        return dt


def paired(a, b, fn, rounds: int) -> tuple[list[float], list[float]]:
    """fn(a) and fn(b) back to back, in a random order per pair (seeded): neighbours in time share
    the machine's load, and periodic effects (Python's garbage collector runs every so many
    allocations) do not fall on one side, as they could with a strict A B B A pattern."""
    import random

    rng = random.Random(14)
    ra, rb = [], []
    for _ in range(rounds):
        first, second = (a, b) if rng.random() < 0.5 else (b, a)
        x, y = fn(first), fn(second)
        (ra if first is a else rb).append(x)
        (rb if first is a else ra).append(y)
    return ra, rb


def main() -> int:
    from aicosim.building import build

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fmus", nargs="+", default=["OutputFeedback", "TransferFunction"])
    ap.add_argument("--rounds", type=int, default=200, help="instantiate pairs (x10: doStep/getReal pairs)")
    ap.add_argument("--calls", type=int, default=200, help="calls per doStep/getReal sample")
    ap.add_argument("--cold", type=int, default=12, help="cold-import pairs of processes")
    args = ap.parse_args()
    report = build(ROOT, only=args.fmus)
    summary = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.fmus:
            fmu = report.fmus[name]
            a, b = unpack(fmu, Path(tmp), True), unpack(fmu, Path(tmp), False)
            la, lb = Live(a, name), Live(b, name)
            res = {"shim": {}, "pythonfmu": {}}
            for k, fn, n in (("instantiate", lambda x: x.instantiate(), args.rounds),
                             ("doStep", lambda x: x.steps(args.calls), args.rounds * 10),
                             ("getReal", lambda x: x.gets(args.calls), args.rounds * 10)):
                res["shim"][k], res["pythonfmu"][k] = paired(la, lb, fn, n)
            res["shim"]["cold import"], res["pythonfmu"]["cold import"] = paired(
                a, b, lambda d: cold(d, name), args.cold)
            print(f"\n{name}: medians; instantiate {args.rounds} pairs, doStep/getReal {args.rounds * 10} pairs "
                  f"of {args.calls} calls, cold import {args.cold} pairs of processes; ratio = median of the "
                  "paired ratios shim/pythonfmu")
            print(f"  {'':<12} {'shim':>12} {'pythonfmu':>12} {'ratio':>8}")
            summary[name] = {}
            for k in ("cold import", "instantiate", "doStep", "getReal"):
                ms, mp = statistics.median(res["shim"][k]), statistics.median(res["pythonfmu"][k])
                ratio = statistics.median(x / y for x, y in zip(res["shim"][k], res["pythonfmu"][k]))
                unit, scale = ("ms", 1e3) if k in ("cold import", "instantiate") else ("us", 1e6)
                print(f"  {k:<12} {ms * scale:>9.2f} {unit} {mp * scale:>9.2f} {unit} {ratio:>8.3f}")
                summary[name][k] = {"shim": ms, "pythonfmu": mp, "ratio": ratio}
    print("\n" + json.dumps(summary))
    sys.stdout.flush()
    os._exit(0)


if __name__ == "__main__":
    main()
