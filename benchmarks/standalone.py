"""One FMU on its own, through fmpy, for the per-FMU cost benchmarks.

``with standalone_fmu(path, {"beta_C": 2.8}) as (fmu, var):`` instantiates the
FMU, sets the given parameters by their declared type, initialises it, and
yields the fmpy ``FMU2Slave`` and its variables by name; afterwards it is
terminated and freed and its extraction removed.
"""
from __future__ import annotations

import shutil
from contextlib import contextmanager
from pathlib import Path


@contextmanager
def standalone_fmu(path: Path, params: dict | None = None, name: str = "bench"):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(path))
    var = {v.name: v for v in md.modelVariables}
    tmp = extract(str(path))
    try:
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=tmp, modelIdentifier=md.coSimulation.modelIdentifier,
                        instanceName=name)
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        for key, value in (params or {}).items():
            v = var[key]
            if v.type == "Boolean":
                fmu.setBoolean([v.valueReference], [bool(value)])
            elif v.type in ("Integer", "Enumeration"):
                fmu.setInteger([v.valueReference], [int(value)])
            else:
                fmu.setReal([v.valueReference], [float(value)])
        fmu.exitInitializationMode()
        try:
            yield fmu, var
        finally:
            fmu.terminate()
            fmu.freeInstance()
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
