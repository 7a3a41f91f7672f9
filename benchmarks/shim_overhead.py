"""Cost of the FMU shim (binaries/linux64/<model>.so) against pythonfmu's own binary, per call.

Each FMU is unpacked twice: as built (the shim in front of ``<model>_pythonfmu.so``) and
with pythonfmu's library put back as ``<model>.so``.  Measured, interleaved (A B B A ...)
so that the load of the other helpers on the machine hits both alike:

* cold import: a fresh Python process per sample, time from loading the binary to the end of
  the first ``fmi2Instantiate`` (which imports numpy and the model; alternating A/B processes);
* instantiate: ``fmi2Instantiate`` + ``fmi2FreeInstance`` in a warm process (pythonfmu
  re-executes the entry module each time);
* ``fmi2DoStep`` and ``fmi2GetReal`` per call (raw ctypes functions, pre-built arguments).

Prints the medians and the ratio shim / pythonfmu.  Run:

    python3 benchmarks/shim_overhead.py [--fmus OutputFeedback TransferFunction] [--rounds 15]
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


def warm(d: Path, model: str, n_calls: int) -> dict:
    from fmpy import read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(d / "modelDescription.xml"))
    f = FMU2Slave(guid=md.guid, unzipDirectory=str(d), modelIdentifier=model, instanceName="x")
    t0 = time.perf_counter()
    f.instantiate()
    f.fmi2FreeInstance(f.component)
    t_inst = time.perf_counter() - t0
    f.instantiate()
    f.setupExperiment(startTime=0.0)
    f.enterInitializationMode()
    f.exitInitializationMode()
    h = float(md.defaultExperiment.stepSize)
    outs = [v.valueReference for v in md.modelVariables if v.causality == "output" and v.type == "Real"]
    vr = (ctypes.c_uint * len(outs))(*outs)
    vals = (ctypes.c_double * len(outs))()
    fn = f._functions
    do_step, get_real, comp = fn["fmi2DoStep"], fn["fmi2GetReal"], f.component
    t = 0.0
    t0 = time.perf_counter()
    for k in range(n_calls):
        do_step(comp, k * h, h, 1)
    t_step = (time.perf_counter() - t0) / n_calls
    t0 = time.perf_counter()
    for _ in range(n_calls):
        get_real(comp, vr, len(outs), vals)
    t_get = (time.perf_counter() - t0) / n_calls
    del t
    f.terminate()
    f.fmi2FreeInstance(f.component)
    return {"instantiate": t_inst, "doStep": t_step, "getReal": t_get}


def main() -> int:
    from aicosim.building import build

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--fmus", nargs="+", default=["OutputFeedback", "TransferFunction"])
    ap.add_argument("--rounds", type=int, default=15)
    ap.add_argument("--calls", type=int, default=2000)
    ap.add_argument("--cold", type=int, default=6, help="cold-import samples per binary")
    args = ap.parse_args()
    report = build(ROOT, only=args.fmus)
    summary = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.fmus:
            fmu = report.fmus[name]
            a, b = unpack(fmu, Path(tmp), True), unpack(fmu, Path(tmp), False)
            res = {"shim": {}, "pythonfmu": {}}
            for r in range(args.rounds):
                order = [("shim", a), ("pythonfmu", b)] if r % 2 == 0 else [("pythonfmu", b), ("shim", a)]
                for label, d in order:
                    for k, v in warm(d, name, args.calls).items():
                        res[label].setdefault(k, []).append(v)
            for r in range(args.cold):
                order = [("shim", a), ("pythonfmu", b)] if r % 2 == 0 else [("pythonfmu", b), ("shim", a)]
                for label, d in order:
                    res[label].setdefault("cold import", []).append(cold(d, name))
            print(f"\n{name}: median over {args.rounds} interleaved rounds ({args.calls} calls each), "
                  f"cold import over {args.cold} processes each")
            print(f"  {'':<12} {'shim':>12} {'pythonfmu':>12} {'ratio':>8}")
            summary[name] = {}
            for k in ("cold import", "instantiate", "doStep", "getReal"):
                ms, mp = statistics.median(res["shim"][k]), statistics.median(res["pythonfmu"][k])
                unit, scale = ("ms", 1e3) if k in ("cold import", "instantiate") else ("us", 1e6)
                print(f"  {k:<12} {ms * scale:>9.2f} {unit} {mp * scale:>9.2f} {unit} {ms / mp:>8.3f}")
                summary[name][k] = {"shim": ms, "pythonfmu": mp, "ratio": ms / mp}
    print("\n" + json.dumps(summary))
    sys.stdout.flush()
    os._exit(0)


if __name__ == "__main__":
    main()
