"""Export a whole loop as one co-simulation FMU (``aicosim export LOOP -o LOOP.fmu``).

Two kinds of FMU:

* **the loop FMU** (:func:`export_loop`, the default): a pythonfmu FMU that runs
  our own master over the loop's FMUs (:mod:`aicosim.loopfmu`): Gauss-Seidel
  with latched state outputs and multi-rate as ``aicosim run LOOP`` (or Jacobi
  with ``algorithm="jacobi"``), so that in any importer its outputs equal that
  run's;
* **the container FMU** (:func:`export_container`, ``aicosim export --container``),
  described below: Jacobi only, like libcosim and ecos.

The container FMU is fmpy's container FMU (``fmpy.container_fmu``, a Rust binary that
holds the loop's FMUs under ``resources/`` and steps them Jacobi at a fixed
internal step), configured from the loop's SSD:

* every component and every connection of the loop; the container copies
  connection values unchanged, so a connection with a linear transformation
  or a unit conversion (composed into one ``factor * x + offset`` by the
  loader, :mod:`aicosim.units`) runs through one channel of our
  ``LinearTransform`` FMU (``plants/transform_fmu.py``; instances
  ``transform1``, ``transform2``, ... of 8 channels each, so a loop gets as few
  extra FMU instances as its transformed connections allow), wired so that it
  adds no delay (see the connection order below) and with its factor and
  offset as container parameters ``transformN.factor[i]``/``offset[i]``;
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

import functools
import hashlib
import json
import re
import shutil
import sys
from pathlib import Path

from aicosim.errors import UserError
from aicosim.loading import SystemSpec


def _container_type(var) -> str:
    return {"Real": "Float64", "Integer": "Int32"}.get(var.type, var.type)


def export_container(system: SystemSpec, out: Path, step_size: float | None = None,
                     stop_time: float | None = None, transform_fmu: Path | None = None) -> Path:
    """Write ``system`` as a container FMU at ``out``; returns ``out``.

    ``transform_fmu``: the ``LinearTransform`` FMU to use for transformed
    connections (default: built from this source tree on demand).
    """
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
    transformed = [conn for conn in system.connections if (conn.factor, conn.offset) != (1.0, 0.0)]

    components, by_name, variables = [], {}, {}

    def add_component(name: str, fmu: Path):
        md = read_model_description(str(fmu))
        comp = Component(name=name, filename=Path(fmu), modelDescription=md)
        components.append(comp)
        by_name[name] = comp
        variables[name] = {v.name: v for v in md.modelVariables}

    for c in system.components:
        add_component(c.name, c.fmu)
    # transformed connections: src -> transform.u[i], transform.y[i] -> dst (one channel each)
    channels = []                       # (connection, instance name, channel number)
    if transformed:
        fmu = Path(transform_fmu) if transform_fmu is not None else _transform_fmu()
        CHANNELS = sum(1 for v in read_model_description(str(fmu)).modelVariables
                       if v.causality == "input" and v.name.startswith("u["))
        for k in range(0, len(transformed), CHANNELS):
            name = _free_name(f"transform{k // CHANNELS + 1}", by_name)
            add_component(name, fmu)
            channels += [(conn, name, j + 1) for j, conn in enumerate(transformed[k:k + CHANNELS])]

    def connection(src_comp, src_name, dst_comp, dst_name):
        src = evolve(variables[src_comp][src_name])
        dst = evolve(variables[dst_comp][dst_name])
        src.type = dst.type = _container_type(src)       # workaround 2
        return Connection(by_name[src_comp], [src], by_name[dst_comp], [dst])

    # The container transfers its connections one after the other, in the order given, once when
    # initialisation ends and after every step (``get`` from the source, ``set`` into the
    # destination).  Order them so that a connection into an input comes before every connection
    # from an output with direct feedthrough from that input: the one transfer at initialisation
    # then propagates initial values along feedthrough chains as our master's initialisation
    # rounds do; after a step the order does not matter (outputs hold their values).  A
    # transformed connection is the pair src -> transform.u[i], transform.y[i] -> dst in that
    # order, so the destination gets the transformed value of the same transfer: no added delay,
    # the transform is instantaneous.
    channel_of = {id(conn): (name, j) for conn, name, j in channels}
    connections = []
    for conn in _transfer_order(system):
        if id(conn) in channel_of:
            name, j = channel_of[id(conn)]
            connections += [connection(*conn.src, name, f"u[{j}]"), connection(name, f"y[{j}]", *conn.dst)]
        else:
            connections.append(connection(*conn.src, *conn.dst))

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
    for conn, name, j in channels:
        for par, value in (("factor", conn.factor), ("offset", conn.offset)):
            v = variables[name][f"{par}[{j}]"]
            cv = ModelVariable(type="Real", variability="fixed", causality="parameter", initial="exact",
                               name=f"{name}.{par}[{j}]", start=repr(float(value)), unit="1",
                               description=f"{par} applied on the connection {conn} (SSD line {conn.line}: "
                                           "its linear transformation composed with unit conversions)")
            model_vars.append(cv)
            mappings[cv] = [(by_name[name], v)]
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
    for comp in components:
        for u in comp.modelDescription.unitDefinitions:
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


@functools.cache
def _transform_fmu() -> Path:
    """The LinearTransform FMU of this source tree (built, incrementally, into its fmus/).

    In a process that has loaded FMUs already, the ``plants`` package may be an
    FMU's bundled copy without ``transform_fmu`` (the first FMU loaded decides,
    see ``docs/developing.md``); the build then runs in a fresh process.
    """
    import subprocess
    import sys

    from aicosim.building import build
    from aicosim.errors import BuildError

    try:
        return build(only=["LinearTransform"]).fmus["LinearTransform"]
    except BuildError:
        code = ("from aicosim.building import build; from aicosim.fmi import exit_process; "
                "print(build(only=['LinearTransform']).fmus['LinearTransform']); exit_process()")
        r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
        if r.returncode != 0:
            raise BuildError(f"cannot build the LinearTransform FMU: {r.stderr[-2000:]}") from None
        return Path(r.stdout.strip().splitlines()[-1])


def _transfer_order(system: SystemSpec) -> list:
    """The connections, each after every connection into an input its source output depends on
    (SSD order otherwise; the rest in SSD order where feedthrough forms a cycle)."""
    from aicosim.ordering import feedthrough_outputs

    ft = feedthrough_outputs(system)
    conns = list(system.connections)
    before = {i: {j for j, a in enumerate(conns)
                  if a.dst[0] == b.src[0] and a.dst[1] in (ft[b.src[0]].get(b.src[1]) or ())}
              for i, b in enumerate(conns)}
    done, order = set(), []
    while len(order) < len(conns):
        ready = [i for i in range(len(conns)) if i not in done and before[i] <= done]
        if not ready:                   # an algebraic loop (allowed in Jacobi): keep SSD order
            ready = [i for i in range(len(conns)) if i not in done]
        done.add(ready[0])
        order.append(conns[ready[0]])
    return order


def _free_name(name: str, taken) -> str:
    while name in taken:
        name = "_" + name
    return name


def _text(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    return str(value)


# ------------------------------------------------------------------ the loop FMU
#: the prefix of the master package a loop FMU bundles (``aicomaster_<hash of its code>``)
MASTER_PREFIX = "aicomaster_"
_IMPORT = re.compile(r"^(\s*)(from|import)(\s+)aicosim(?=[\s.])", re.M)


def _identifier(name: str) -> str:
    ident = re.sub(r"\W", "_", name)
    return ident if ident and not ident[0].isdigit() else f"loop_{ident}"


def _master_files() -> tuple[dict[str, Path], list[Path]]:
    """The project packages of the master and the files :mod:`aicosim.loopfmu` imports from them."""
    here = Path(__file__).resolve().parent
    return _master_files_of(_stamp(sorted(here.glob("*.py"))), here)


@functools.lru_cache(maxsize=4)
def _master_files_of(_stamp, here: Path) -> tuple[dict[str, Path], list[Path]]:
    from aicosim.building import import_closure

    packages = {"aicosim": here}
    return packages, import_closure(here / "loopfmu.py", packages)


def _stamp(files: list[Path]) -> tuple:
    return tuple((str(f), f.stat().st_mtime_ns, f.stat().st_size) for f in files)


def _master_sources() -> tuple[str, dict[str, str], list[str]]:
    """The master package a loop FMU bundles: (its name, {relative path: source}, the host's packages).

    The modules of :mod:`aicosim` that :mod:`aicosim.loopfmu` imports (followed through the
    imports, :func:`aicosim.building.import_closure`), with every ``aicosim`` import renamed to
    the package, whose name is ``aicomaster_`` and a hash of the code; and the third-party
    modules they need (:func:`aicosim.requirements.third_party_imports`).  Cached while the
    files are unchanged.
    """
    packages, files = _master_files()
    return _master_sources_of(_stamp(files), tuple(files), tuple(packages.items()))


@functools.lru_cache(maxsize=4)
def _master_sources_of(_stamp, files, packages) -> tuple[str, dict[str, str], list[str]]:
    import ast

    from aicosim import requirements
    from aicosim.building import _module_name
    from aicosim.errors import BuildError

    packages = dict(packages)
    here = packages["aicosim"]
    texts = {str(f.relative_to(here)): f.read_text() for f in files}
    digest = hashlib.sha256(json.dumps(sorted(texts.items())).encode()).hexdigest()[:12]
    pkg = MASTER_PREFIX + digest
    out = {}
    for rel, text in texts.items():
        new = _IMPORT.sub(lambda m: f"{m[1]}{m[2]}{m[3]}{pkg}", text)
        for node in ast.walk(ast.parse(new)):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) and not node.level else [])
            if any(n == "aicosim" or n.startswith("aicosim.") for n in names):
                raise BuildError(f"{rel} line {node.lineno}: an import of aicosim the loop FMU cannot rename")
        out[f"{pkg}/{rel}"] = new
    mods = requirements.third_party_imports(
        "aicosim.loopfmu", "LoopSlave",
        {_module_name(f, packages): (f, f.name == "__init__.py") for f in files}, set(packages))
    return pkg, out, mods


def _loop_needs(system: SystemSpec, mods: list[str]):
    """What the loop FMU needs from the host's Python: the master's imports ``mods`` and every inner FMU's."""
    from aicosim import requirements

    mods = list(mods)
    for c in system.components:
        for dist in requirements.read_packages(c.fmu) or ():
            if dist not in mods:
                mods.append(dist)
    return _needs(tuple(sorted(mods)))


@functools.lru_cache(maxsize=16)
def _needs(mods: tuple):
    from aicosim import requirements

    return requirements.needs_for(list(mods))


def _unit(var) -> str | None:
    return var.unit or (var.declaredType.unit if getattr(var, "declaredType", None) is not None else None)


def loop_manifest(system: SystemSpec, step: float, stop: float, algorithm: str) -> dict:
    """What the loop FMU exposes (``resources/aicosim_loop.json``): the container export's names.

    Every value the SSD binds (and ``--set``, ``--variant``) is a parameter
    ``component.variable`` with that start value; every Real connector output an output
    ``component.variable`` with the inner FMU's unit and description.
    """
    kinds = {"Real": "Real", "Integer": "Integer", "Enumeration": "Integer", "Boolean": "Boolean",
             "String": "String"}
    cast = {"Real": float, "Integer": int, "Boolean": bool, "String": str}
    params, outputs = [], []
    for c in system.components:
        for name, (value, _origin) in c.values.items():
            v = c.variables[name]
            kind = kinds[v.type]
            params.append({"name": f"{c.name}.{name}", "component": c.name, "variable": name, "kind": kind,
                           "start": cast[kind](value), "unit": _unit(v) if kind == "Real" else None,
                           "description": f"{c.name}: {v.description or name}"})
        for name, kind in c.connectors.items():
            v = c.variables[name]
            if kind == "output" and v.type == "Real":
                outputs.append({"name": f"{c.name}.{name}", "component": c.name, "variable": name,
                                "unit": _unit(v), "description": f"{c.name}: {v.description or name}"})
    how = ("Gauss-Seidel with latched state outputs, as aicosim run" if algorithm == "gauss-seidel"
           else "Jacobi, as aicosim run --algorithm jacobi")
    cs = [c.md.coSimulation for c in system.components]
    return {"loop": system.name, "algorithm": algorithm, "clock": "nanoseconds",
            "can_get_set": all(x.canGetAndSetFMUstate for x in cs),
            "can_serialize": all(x.canGetAndSetFMUstate and x.canSerializeFMUstate for x in cs),
            "start": system.start_time, "stop": stop, "step": step,
            "description": f"aicosim loop {system.name} as one FMU (our master inside, {how}, base step "
                           f"{step:g} s): {system.description or ''}".strip(),
            "parameters": params, "outputs": outputs}


def _loop_files(system: SystemSpec) -> dict[str, Path]:
    """The loop as a folder: {path inside it: file}: the SSD, its parameter files, every FMU at its source."""
    folder = Path(system.ssd_file).parent
    files = {"SystemStructure.ssd": Path(system.ssd_file)}
    for f in sorted(folder.rglob("*.ssv")):
        rel = f.relative_to(folder)
        if rel.parts[0] != "variants":          # a variant's values are the FMU's parameters
            files[rel.as_posix()] = f
    for c in system.components:
        files[c.source] = Path(c.fmu)
    return files


def _fmu_builder():
    """pythonfmu's ``FmuBuilder``, building from the installed pythonfmu's files.

    In a process that has run pythonfmu FMUs before importing pythonfmu, ``pythonfmu`` is the
    runtime copy the first FMU bundles (its ``resources/``), which has no ``resources/binaries``:
    its builder would write an FMU without binaries.  The builder takes everything it copies
    from its module's ``HERE``, which is then pointed at the installed package.
    """
    import importlib.metadata

    import pythonfmu.builder as builder

    from aicosim.errors import BuildError

    if not (Path(builder.HERE) / "resources" / "binaries").is_dir():
        try:
            real = Path(importlib.metadata.distribution("pythonfmu").locate_file("pythonfmu"))
        except importlib.metadata.PackageNotFoundError:
            real = None
        if real is None or not (real / "resources" / "binaries").is_dir():
            raise BuildError("pythonfmu is not installed with its binaries; the loop FMU cannot be built")
        builder.HERE = real
    return builder.FmuBuilder


def export_loop(system: SystemSpec, out: Path, step_size: float | None = None, stop_time: float | None = None,
                algorithm: str = "gauss-seidel") -> Path:
    """Write ``system`` as a loop FMU at ``out`` (:mod:`aicosim.loopfmu`); returns ``out``.

    ``step_size`` is the base step of the master inside (default: the loop's); an importer
    may step the FMU by any whole multiple of it.
    """
    from aicosim import native
    from aicosim.building import MANIFEST, Facade, _after_docstring, build_dir, entry_script, project_root
    from aicosim.clock import check_timing
    from aicosim.loopfmu import LOOP_FOLDER, MANIFEST as LOOP_MANIFEST
    from aicosim.safety import private_dir
    from aicosim.stepping import ALGORITHMS

    if algorithm not in ALGORITHMS:
        raise UserError(f"unknown algorithm {algorithm!r} (choose {' or '.join(ALGORITHMS)})")
    step = step_size or system.step_size
    if step is None:
        raise UserError(f"{system.ssd}: no base step size; give --step-size")
    stop = stop_time or system.stop_time
    if stop is None:
        raise UserError(f"{system.ssd}: no stop time in the DefaultExperiment; give --stop-time")
    check_timing(system, system.start_time, stop, step)          # the grid fits, or a UserError
    ident = _identifier(system.name)
    pkg, sources, mods = _master_sources()
    manifest = loop_manifest(system, step, stop, algorithm)
    needs = _loop_needs(system, mods)
    facade = Facade(ident, f"{pkg}.loopfmu", Path(__file__).with_name("loopfmu.py"), None)
    script = entry_script(facade, [pkg], base="LoopSlave", tool="aicosim export")
    script = _after_docstring(script, needs.check_code(ident))
    shim = native.compile_shim(build_dir(project_root()))
    out = Path(out)
    with private_dir("export") as tmp:
        stage = tmp                     # beside the entry script: pythonfmu imports it from there
        for rel, text in sources.items():
            (stage / rel).parent.mkdir(parents=True, exist_ok=True)
            (stage / rel).write_text(text)
        for rel, f in _loop_files(system).items():
            (stage / LOOP_FOLDER / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(f, stage / LOOP_FOLDER / rel)
        (stage / LOOP_MANIFEST).write_text(json.dumps(manifest, indent=1))
        entry = tmp / f"aicoloop_{ident}.py"
        entry.write_text(script)
        try:
            built = _fmu_builder().build_FMU(entry, dest=tmp / "out",
                                         project_files=[stage / pkg, stage / LOOP_FOLDER, stage / LOOP_MANIFEST])
        finally:   # the modules imported from the staging folder: the FMU brings its own copy
            for name in [n for n in sys.modules if n == entry.stem or n.split(".")[0] == pkg]:
                del sys.modules[name]
            if str(tmp) in sys.path:
                sys.path.remove(str(tmp))
        import zipfile

        with zipfile.ZipFile(built, "a") as zf:
            zf.writestr(MANIFEST, json.dumps({"loop": system.name, "master": pkg, "algorithm": algorithm,
                                              "sources": sorted(sources)}, indent=1))
            zf.writestr("documentation/_main.html", needs.main_html(ident, manifest["description"]))
            zf.writestr("documentation/requirements.txt", needs.requirements_txt(ident))
        native.install_shim(built, ident, shim, needs.record())
        with zipfile.ZipFile(built) as zf:
            if f"binaries/linux64/{ident}.so" not in zf.namelist():
                from aicosim.errors import BuildError

                raise BuildError(f"the loop FMU {ident} was built without its binary binaries/linux64/{ident}.so")
        shutil.move(str(built), str(out))
    return out
