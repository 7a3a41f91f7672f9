"""Export a whole loop as one co-simulation FMU (``aicosim export LOOP -o LOOP.fmu``).

The FMU is fmpy's container FMU (``fmpy.container_fmu``, a Rust binary that
holds the loop's FMUs under ``resources/`` and steps them Jacobi at a fixed
internal step), configured from the loop's SSD:

* every component and every connection of the loop (linear transformations
  are not supported by the container: such a loop is refused);
* every parameter value the SSD binds (and ``--set`` overrides) becomes a
  container parameter ``component.parameter`` with that start value, so the
  exported FMU runs the loop exactly as ``aicosim run`` does, and a user can
  change it in any importer;
* every connector output becomes a container output ``component.variable``
  (the loop's references, outputs, controls and diagnostics).

Three things the container needs that ``fmpy.container_fmu`` does not do by
itself (found by trying): the first model variable is
``time`` (causality independent), else every value reference is off by one;
connection variables of FMI 2 components are typed ``Float64`` (fmpy writes
``Real``, which the container rejects); and ``ModelStructure`` lists the
outputs and initial unknowns explicitly, so that the result validates.

The container steps all components at one fixed step, Jacobi: its run equals
our master's ``--algorithm jacobi`` run.  A multi-rate loop is exported by
setting each slow component's ``decimation`` parameter (every aicosim FMU has
one) to its step multiple: it then advances only every m-th container step and
holds its outputs, which is our master's Jacobi with ``slow_outputs="start"``
(a slow component's outputs are visible right after it steps).  A slow
third-party FMU without that parameter is refused.
"""
from __future__ import annotations

import shutil
from pathlib import Path

from aicosim.errors import UserError
from aicosim.loading import SystemSpec


def _container_type(var) -> str:
    return {"Real": "Float64", "Integer": "Int32"}.get(var.type, var.type)


def export_container(system: SystemSpec, out: Path, step_size: float | None = None,
                     stop_time: float | None = None) -> Path:
    """Write ``system`` as a container FMU at ``out``; returns ``out``."""
    from attrs import evolve
    from fmpy import read_model_description
    from fmpy.container_fmu.cli import create_container_fmu
    from fmpy.container_fmu.config import Component, Configuration, Connection
    from fmpy.model_description import CoSimulation, DefaultExperiment, ModelDescription, ModelVariable, Unknown

    step = step_size or system.step_size
    if step is None:
        raise UserError(f"{system.ssd}: no base step size; give --step-size")
    decimation = {}
    for c in system.components:
        if c.step_hint is None or abs(c.step_hint - step) <= 1e-12 * step:
            continue
        m = round(c.step_hint / step)
        if m < 1 or abs(c.step_hint / step - m) > 1e-9 * m:
            raise UserError(f"{system.ssd}: component {c.name!r}: step {c.step_hint:g} s is not a multiple of "
                            f"the container's step {step:g} s")
        var = c.variables.get("decimation")
        if var is None or var.causality != "parameter" or var.type != "Integer":
            raise UserError(f"{system.ssd}: component {c.name!r} ({c.model_name}) steps every {m} base steps, but "
                            "its FMU has no Integer parameter 'decimation'; the container FMU steps every "
                            "component at one rate, so this multi-rate loop cannot be exported")
        decimation[c.name] = m
    for conn in system.connections:
        if (conn.factor, conn.offset) != (1.0, 0.0):
            raise UserError(f"{system.ssd} line {conn.line}: connection {conn} has a linear transformation, "
                            "which the container FMU does not support")

    components, by_name, variables = [], {}, {}
    for c in system.components:
        md = read_model_description(str(c.fmu))
        comp = Component(name=c.name, filename=Path(c.fmu), modelDescription=md)
        components.append(comp)
        by_name[c.name] = comp
        variables[c.name] = {v.name: v for v in md.modelVariables}

    connections = []
    for conn in system.connections:
        src = evolve(variables[conn.src[0]][conn.src[1]])
        dst = evolve(variables[conn.dst[0]][conn.dst[1]])
        src.type = dst.type = _container_type(src)       # workaround 2
        connections.append(Connection(by_name[conn.src[0]], [src], by_name[conn.dst[0]], [dst]))

    time_var = ModelVariable(type="Real", variability="continuous", causality="independent", name="time",
                             description="simulation time")      # workaround 1: first variable
    model_vars = [time_var]
    mappings = {}
    for c in system.components:
        values = dict(c.values)
        if c.name in decimation:
            values["decimation"] = (decimation[c.name], "step-size hint")
        for name, (value, _origin) in values.items():
            v = variables[c.name][name]
            cv = ModelVariable(type=v.type, variability=v.variability if v.causality == "parameter" else "continuous",
                               causality="parameter" if v.causality == "parameter" else "input",
                               initial="exact" if v.causality == "parameter" else None,
                               name=f"{c.name}.{name}", start=_text(value), unit=v.unit,
                               description=f"{c.name}: {v.description or name}")
            model_vars.append(cv)
            mappings[cv] = [(by_name[c.name], v)]
    outputs = []
    for c in system.components:
        for name, kind in c.connectors.items():
            v = variables[c.name][name]
            if kind != "output" or v.type != "Real":
                continue
            cv = ModelVariable(type="Real", variability="continuous", causality="output", initial="calculated",
                               name=f"{c.name}.{name}", unit=v.unit,
                               description=f"{c.name}: {v.description or name}")
            model_vars.append(cv)
            mappings[cv] = [(by_name[c.name], v)]
            outputs.append(cv)
    units = []
    seen = set()
    for c in system.components:
        for u in read_model_description(str(c.fmu)).unitDefinitions:
            if u.name not in seen:
                seen.add(u.name)
                units.append(u)
    md = ModelDescription(
        fmiVersion="2.0", modelName=system.name, instantiationToken="",
        description=f"aicosim loop {system.name} as one FMU (fmpy container, Jacobi at {step:g} s): "
                    f"{system.description or ''}".strip(),
        generationTool="aicosim export (fmpy container_fmu)",
        unitDefinitions=units,
        defaultExperiment=DefaultExperiment(startTime=str(system.start_time),
                                            stopTime=str(stop_time or system.stop_time or 1.0),
                                            stepSize=str(step)),
        coSimulation=CoSimulation(modelIdentifier="container_fmu", fixedInternalStepSize=step,
                                  canHandleVariableCommunicationStepSize=True),
        modelVariables=model_vars)
    md.outputs = [Unknown(variable=v) for v in outputs]                  # workaround 3
    md.initialUnknowns = [Unknown(variable=v) for v in outputs]
    config = Configuration(parallelDoStep=False, modelDescription=md, components=components,
                           connections=connections, variableMappings=mappings)
    out = Path(out)
    from aicosim.safety import private_dir

    with private_dir("export") as tmp:
        target = Path(tmp) / "container.fmu"
        (Path(tmp) / "unzip").mkdir()
        create_container_fmu(config, Path(tmp) / "unzip", target)
        shutil.move(str(target), str(out))
    return out


def _text(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)
