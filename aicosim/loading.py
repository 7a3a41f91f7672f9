"""Loading: an SSP 1.0 loop (``.ssp`` archive or folder) into a checked :class:`SystemSpec`.

The SSD is validated against the SSP 1.0 XML schemas that fmpy ships
(``fmpy/ssp/schema``) and then read with lxml.  We read it ourselves rather
than through ``fmpy.ssp.ssd.read_ssd`` because the master needs what that
reader leaves out: the ``DefaultExperiment`` with the OSP base step, the OSP
``StepSizeHint`` of each component, the ``ssc:LinearTransformation`` of a
connection (fmpy looks for it in the wrong namespace), a folder as input, and
source line numbers for error messages.  ``.ssv`` files are validated against
the SSV schema the same way.

After parsing, every reference is checked against the FMUs' model
descriptions (these checks are also what ``aicosim validate`` reports):
connections between existing variables of matching type, output to input,
at most one connection per input, connector kinds matching causalities,
parameter bindings to settable variables with values of the right type,
unconnected inputs with a start value, step-size hints that are multiples of
the base step.  Each problem is a :class:`~aicosim.errors.UserError` naming
the file, line, component and variable.

Untrusted input (:mod:`aicosim.safety`): an ``.ssp`` is extracted within
limits and is self-contained (every source and binding is a member of it);
in a folder every reference stays inside the folder, and only there is a
missing ``resources/X.fmu`` taken from the built FMUs (``fmu_dirs``).

Supported subset (the one external importers accept, found by running libcosim and ecos):
one flat ``ssd:System`` of FMU components with FMU-to-FMU connections, Real
connections, component-level parameter bindings (inline or ``.ssv``).
Variants of a loop are ``.ssv`` files under ``variants/`` whose parameter
names are ``component.variable``; they are applied on request (``--variant``).
"""
from __future__ import annotations

import math
import os
import re
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

from lxml import etree

from aicosim import units as _units
from aicosim.errors import UserError
from aicosim.safety import Budget, extract, parse_xml, private_dir, read_member, resolve_inside

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
}
#: the causalities a connector can have; its kind must equal the variable's causality
_CONNECTOR_KINDS = ("input", "output", "parameter", "calculatedParameter")


def _schema(name: str) -> etree.XMLSchema:
    import fmpy.ssp.ssd

    path = Path(fmpy.ssp.ssd.__file__).parent / "schema" / name
    return etree.XMLSchema(file=str(path))


_SCHEMAS: dict[str, etree.XMLSchema] = {}


def _validate(tree, schema_name: str, where: str) -> None:
    schema = _SCHEMAS.get(schema_name)
    if schema is None:
        schema = _SCHEMAS[schema_name] = _schema(schema_name)
    if not schema.validate(tree):
        lines = [f"  line {e.line}: {e.message}" for e in schema.error_log]
        raise UserError(f"{where}: does not validate against the SSP 1.0 schema "
                        f"({schema_name}):\n" + "\n".join(lines))


def _parse(path: Path, where: str):
    """Parse an XML file of bounded size, without DTDs or entities (see :mod:`aicosim.safety`)."""
    return parse_xml(path, where)


def validate_ssd_schema(ssd: Path, where: str | None = None):
    """Parse and schema-validate an SSD file; return the lxml tree."""
    where = where or str(ssd)
    tree = _parse(ssd, where)
    _validate(tree, "SystemStructureDescription.xsd", where)
    return tree


# ------------------------------------------------------------------ model
@dataclass
class ComponentSpec:
    name: str
    source: str
    fmu: Path
    md: object                      # fmpy ModelDescription
    line: int
    variables: dict = field(default_factory=dict)      # name -> fmpy ModelVariable
    connectors: dict = field(default_factory=dict)     # name -> kind
    values: dict = field(default_factory=dict)         # name -> (python value, origin)
    step_hint: float | None = None
    step_multiple: int = 1
    connector_units: dict = field(default_factory=dict)   # connector name -> declared unit (Unit)
    units: dict = field(default_factory=dict)             # the FMU's unit definitions (aicosim.units)

    @property
    def model_name(self) -> str:
        return self.md.coSimulation.modelIdentifier

    def output_dependencies(self) -> dict[str, list[str] | None]:
        """Output name -> names of the inputs it depends on (None: all, per FMI)."""
        deps = {}
        for u in self.md.outputs:
            deps[u.variable.name] = (None if u.dependencies is None
                                     else [v.name for v in u.dependencies])
        return deps


@dataclass
class ConnectionSpec:
    src: tuple[str, str]
    dst: tuple[str, str]
    factor: float = 1.0            # the value applied: unit conversions composed with the transformation
    offset: float = 0.0
    line: int = 0
    transformation: tuple = (1.0, 0.0)   # the ssc:LinearTransformation as written

    def __str__(self) -> str:
        return f"{self.src[0]}.{self.src[1]} -> {self.dst[0]}.{self.dst[1]}"


@dataclass
class SystemSpec:
    name: str
    path: Path
    ssd: str                       # display name of the SSD file
    components: list[ComponentSpec]
    connections: list[ConnectionSpec]
    start_time: float = 0.0
    stop_time: float | None = None
    step_size: float | None = None
    variants: dict[str, Path] = field(default_factory=dict)
    description: str | None = None
    ssd_file: Path | None = None   # the SSD on disk (inside the extracted archive for an .ssp)
    inputs: list[Path] = field(default_factory=list)   # the user's files this load read (outputs must differ)
    input_dirs: list[Path] = field(default_factory=list)   # the loop folder (none of its files is an output)
    budget: Budget | None = None   # what the run may still unpack (the FMUs), see aicosim.safety.Limits
    units: dict = field(default_factory=dict)   # the SSD's ssd:Units (aicosim.units.Unit by name)
    _tmp: object = None            # the private folder holding the extracted archive

    def component(self, name: str) -> ComponentSpec:
        for c in self.components:
            if c.name == name:
                return c
        raise UserError(f"{self.ssd}: no component named {name!r} "
                        f"(components: {', '.join(c.name for c in self.components)})")

    def close(self) -> None:
        if self._tmp is not None:
            self._tmp.remove()
            self._tmp = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):
        self.close()


# -------------------------------------------------------------- values
#: FMI 2.0 fmi2Integer (and Enumeration values) are 32-bit signed integers
INT32_MIN, INT32_MAX = -2**31, 2**31 - 1


def _kind(t: str) -> str:
    return {"Real": "a finite number", "Integer": "an integer", "Enumeration": "an integer or item name",
            "Boolean": "true or false"}.get(t, "a string")


def _declared(var, attr: str):
    """The variable's declared ``min``/``max`` (its own, else its declared type's), or None."""
    raw = getattr(var, attr, None)
    if raw is None and getattr(var, "declaredType", None) is not None:
        raw = getattr(var.declaredType, attr, None)
    if raw is None:
        return None
    try:
        return float(raw)
    except (TypeError, ValueError):
        return None


def _parse_int(s: str) -> int:
    try:
        return int(s)
    except ValueError:
        f = float(s)                 # "1e3", "2.0": accepted when they are whole numbers
        if not math.isfinite(f) or f != int(f):
            raise ValueError(s) from None
        return int(f)


def parse_value(text: str, var, where: str):
    """Convert a textual value to the Python type of an FMU variable, checked against the FMI type.

    Real: a finite float; Integer: a whole number within 32 bits; Enumeration: an item name or
    the value of a declared item; Boolean: true/false/1/0; String: UTF-8 text without NUL.  A
    value outside the variable's declared ``min``/``max`` is refused too.  Every problem is a
    :class:`UserError` starting with ``where`` and naming the variable.
    """
    t = var.type
    s = str(text).strip()
    bad = UserError(f"{where}: value {text!r} for {var.name} is not {_kind(t)}")
    if t == "Real":
        try:
            v = float(s)
        except ValueError:
            raise bad from None
        if not math.isfinite(v):
            raise bad
    elif t in ("Integer", "Enumeration"):
        items = list(getattr(getattr(var, "declaredType", None), "items", None) or []) if t == "Enumeration" else []
        named = {it.name: int(it.value) for it in items}
        try:
            v = named[s] if s in named else _parse_int(s)
        except (ValueError, OverflowError):
            raise bad from None
        if not INT32_MIN <= v <= INT32_MAX:
            raise UserError(f"{where}: value {text!r} for {var.name} does not fit an FMI {t} "
                            f"(32-bit, {INT32_MIN} .. {INT32_MAX})")
        if items and v not in named.values():
            raise UserError(f"{where}: value {text!r} for {var.name} is not an item of its enumeration "
                            f"({', '.join(f'{k} = {n}' for k, n in named.items())})")
    elif t == "Boolean":
        low = s.lower()
        if low not in ("true", "1", "false", "0"):
            raise bad
        return low in ("true", "1")
    else:
        v = str(text)
        try:
            v.encode("utf-8")
        except UnicodeEncodeError:
            raise UserError(f"{where}: value {text!r} for {var.name} is not valid UTF-8 text") from None
        if "\0" in v:
            raise UserError(f"{where}: value {text!r} for {var.name} contains a NUL character")
        return s
    lo, hi = _declared(var, "min"), _declared(var, "max")
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        raise UserError(f"{where}: value {text!r} for {var.name} is outside its declared range "
                        f"[{'-inf' if lo is None else f'{lo:g}'}, {'inf' if hi is None else f'{hi:g}'}]")
    return v


def number_attribute(el, attr: str, where: str, *, required: bool = False, default=None,
                     positive: bool = False):
    """A finite number from an XML attribute; UserError naming the file, line, element and attribute."""
    raw = el.get(attr)
    tag = f"{el.prefix}:{etree.QName(el).localname}" if el.prefix else etree.QName(el).localname
    at = f"{where} line {el.sourceline}: {tag}"
    if raw is None:
        if required:
            raise UserError(f"{at} has no {attr} attribute")
        return default
    try:
        v = float(raw)
    except ValueError:
        raise UserError(f"{at} {attr}={raw!r} is not a number") from None
    if not math.isfinite(v):
        raise UserError(f"{at} {attr}={raw!r} is not a finite number")
    if positive and v <= 0:
        raise UserError(f"{at} {attr}={raw!r} must be > 0")
    return v


def _settable(var) -> bool:
    return var.causality in ("parameter", "input") and var.variability != "constant"


def _parameter_set(ps, where: str) -> list[tuple[str, str, str, int]]:
    """(name, type, value, line) of an ssv:ParameterSet element.

    A value's ``unit`` attribute and the set's ``ssv:Units`` are read by
    :func:`value_units`.
    """
    out = []
    for p in ps.iterfind("ssv:Parameters/ssv:Parameter", NS):
        for child in p:
            if not isinstance(child.tag, str):
                continue
            typ = etree.QName(child).localname
            if typ in ("Real", "Integer", "Boolean", "String", "Enumeration"):
                out.append((p.get("name"), typ, child.get("value"), p.sourceline))
                break
        else:
            raise UserError(f"{where} line {p.sourceline}: parameter {p.get('name')!r} has no "
                            "supported value element (Real, Integer, Boolean, String, Enumeration)")
    return out


def read_ssv(path: Path, where: str) -> list[tuple[str, str, str, int]]:
    return _parameter_set(read_ssv_tree(path, where), where)


def read_ssv_tree(path: Path, where: str):
    """The validated root ssv:ParameterSet element of an .ssv file."""
    tree = _parse(path, where)
    _validate(tree, "SystemStructureParameterValues.xsd", where)
    return tree.getroot()


def value_units(ps, where: str) -> tuple[dict, dict]:
    """Units of a parameter set: ({parameter name: unit name}, the set's own ssv:Units definitions)."""
    named = {}
    for p in ps.iterfind("ssv:Parameters/ssv:Parameter", NS):
        real = p.find("ssv:Real", NS)
        if real is not None and real.get("unit") is not None:
            named[p.get("name")] = real.get("unit")
    return named, _units.parse_units(ps.find("ssv:Units", NS), where)


def apply_value_unit(comp: ComponentSpec, name: str, unit: str | None, tables: tuple, origin: str) -> None:
    """Convert the value just set for ``comp.name`` from ``unit`` to its variable's unit (SSP 1.0)."""
    if unit is None or name not in comp.values:
        return
    value, where = comp.values[name]
    var = comp.variables[name]
    if var.type != "Real":
        return
    given = _units.require(unit, tables + (comp.units,), origin)
    target = _units.lookup(var.unit, comp.units)
    comp.values[name] = (_units.convert_value(value, given, target, origin, f"{comp.name}.{name}"), where)


def apply_value(comp: ComponentSpec, name: str, text: str, origin: str, declared: str | None = None) -> None:
    """Set ``comp.name`` from text; ``declared`` is the type an ``.ssv``/SSD entry gives (must match)."""
    var = comp.variables.get(name)
    if var is None:
        raise UserError(f"{origin}: component {comp.name!r} ({comp.model_name}) has no variable "
                        f"{name!r}{_did_you_mean(name, comp.variables)}")
    if not _settable(var):
        raise UserError(f"{origin}: {comp.name}.{name} has causality {var.causality!r} and "
                        f"variability {var.variability!r}; only parameters and inputs can be set")
    if declared is not None and declared != var.type:
        raise UserError(f"{origin}: {comp.name}.{name} is given as ssv:{declared} but the variable is "
                        f"{var.type} (use ssv:{var.type})")
    comp.values[name] = (parse_value(text, var, origin), origin)


def _did_you_mean(name: str, choices) -> str:
    import difflib

    close = difflib.get_close_matches(name, list(choices), n=3)
    return f" (did you mean {', '.join(close)}?)" if close else ""


# ------------------------------------------------------------- loading
def find_loop(path: str | os.PathLike, loop_roots: list[Path] | None = None) -> Path:
    """Resolve a loop argument: an .ssp file, a folder with SystemStructure.ssd, or a loop name."""
    p = Path(path)
    if p.is_file() or (p.is_dir() and (p / "SystemStructure.ssd").is_file()):
        return p
    for r in loop_roots or []:
        if (r / str(path) / "SystemStructure.ssd").is_file():
            return r / str(path)
    if p.is_dir():
        raise UserError(f"{p}: folder has no SystemStructure.ssd")
    import difflib

    names = sorted({d.name for r in loop_roots or [] if r.is_dir() for d in r.iterdir()
                    if (d / "SystemStructure.ssd").is_file()})
    close = difflib.get_close_matches(str(path), names, n=3, cutoff=0.6)
    hint = f"; did you mean {', '.join(close)}?" if close else ""
    raise UserError(f"{path}: no such .ssp file, loop folder or loop name{hint} "
                    "('aicosim list' shows the loops)")


def load_system(path: str | os.PathLike, *, fmu_dirs: list[Path] | None = None,
                variant: str | None = None, overrides: list[str] | None = None,
                data: bytes | None = None) -> SystemSpec:
    """Load and check a loop.

    ``path`` is an ``.ssp`` archive or a folder holding ``SystemStructure.ssd``
    (``data``: the archive's bytes, ``path`` then only names it in messages).
    An archive is self-contained: every component source and parameter
    binding must be a member of it.  In a folder, every reference must stay
    inside the folder, and a component source ``resources/X.fmu`` that is not
    present is looked up as ``X.fmu`` in ``fmu_dirs`` (the built FMUs), so a
    source loop folder runs without packing (``fmu_dirs`` is ignored for an
    archive).  ``variant`` names a ``variants/<name>.ssv`` of the loop;
    ``overrides`` are ``component.variable=value`` strings (applied last).
    Extraction is bounded by :class:`aicosim.safety.Limits`.
    """
    path = Path(path)
    tmp = None
    budget = Budget()
    if data is not None or path.is_file():
        if data is None and not zipfile.is_zipfile(path):
            raise UserError(f"{path}: not an SSP archive (not a zip file)")
        tmp = private_dir("ssp")
        try:
            folder = extract(path if data is None else data, tmp.path / "ssp", str(path), budget)
            if not (folder / "SystemStructure.ssd").is_file():
                raise UserError(f"{path}: archive has no SystemStructure.ssd at its root")
        except BaseException:
            tmp.remove()
            raise
        ssd_name = f"{path}!SystemStructure.ssd"
        container, fmu_dirs = "archive", []
    elif path.is_dir():
        folder = path
        ssd_name = str(path / "SystemStructure.ssd")
        if not (folder / "SystemStructure.ssd").is_file():
            raise UserError(f"{path}: folder has no SystemStructure.ssd")
        container = "loop folder"
    else:
        raise UserError(f"{path}: no such file or folder")
    system = None
    try:
        inputs: list[Path] = []
        system = _load_folder(folder, path, ssd_name, fmu_dirs or [], container=container, budget=budget,
                              inputs=inputs)
        system._tmp = tmp
        system.budget = budget
        tmp = None
        if container == "archive":
            system.inputs = [path] if data is None else []
        else:
            system.inputs = [folder / "SystemStructure.ssd"] + inputs + list(system.variants.values())
            system.input_dirs = [folder]
        if variant is not None:
            apply_variant(system, variant)
        for o in overrides or []:
            apply_override(system, o)
        check_inputs(system)
        return system
    except BaseException:
        if system is not None:
            system.close()          # now, not when the garbage collector gets to it
        raise
    finally:
        if tmp is not None:
            tmp.remove()


def _load_folder(folder: Path, path: Path, ssd_name: str, fmu_dirs: list[Path], *, container: str = "loop folder",
                 budget: Budget | None = None, inputs: list[Path] | None = None) -> SystemSpec:
    tree = validate_ssd_schema(folder / "SystemStructure.ssd", ssd_name)
    root = tree.getroot()
    systems = root.findall("ssd:System", NS)
    system_el = systems[0]
    if system_el.find("ssd:Elements/ssd:System", NS) is not None:
        raise UserError(f"{ssd_name} line {system_el.sourceline}: nested systems are not supported "
                        "(aicosim and the external importers it is checked against accept one flat system)")
    if system_el.find("ssd:Connectors", NS) is not None:
        raise UserError(f"{ssd_name} line {system_el.sourceline}: system-level connectors are not "
                        "supported; connect FMU to FMU")

    ssd_units = _units.parse_units(root.find("ssd:Units", NS), ssd_name)
    start, stop, step = 0.0, None, None
    de = root.find("ssd:DefaultExperiment", NS)
    if de is not None:
        start = number_attribute(de, "startTime", ssd_name, default=0.0)
        stop = number_attribute(de, "stopTime", ssd_name)
        for fsa in de.iterfind("ssd:Annotations/ssc:Annotation/osp:Algorithm/osp:FixedStepAlgorithm", NS):
            step = number_attribute(fsa, "baseStepSize", ssd_name, required=True, positive=True)

    components: list[ComponentSpec] = []
    seen: set[str] = set()
    for el in system_el.iterfind("ssd:Elements/*", NS):
        tag = etree.QName(el).localname
        if tag != "Component":
            raise UserError(f"{ssd_name} line {el.sourceline}: element ssd:{tag} is not supported "
                            "(only FMU components)")
        name, source = el.get("name"), el.get("source")
        where = f"{ssd_name} line {el.sourceline}: component {name!r}"
        if name in seen:
            raise UserError(f"{where}: duplicate component name")
        seen.add(name)
        if el.get("type", "application/x-fmu-sharedlibrary") != "application/x-fmu-sharedlibrary":
            raise UserError(f"{where}: type {el.get('type')!r} is not supported (FMUs only)")
        fmu = _resolve_source(folder, source, fmu_dirs, where, container)
        if inputs is not None:
            inputs.append(fmu)
        md = _read_md(fmu, f"{where}: FMU {source}", budget)
        if md.coSimulation is None:
            raise UserError(f"{where}: FMU {source} does not support co-simulation")
        if md.fmiVersion != "2.0":
            raise UserError(f"{where}: FMU {source} is FMI {md.fmiVersion}; aicosim runs FMI 2.0 FMUs")
        comp = ComponentSpec(name=name, source=source, fmu=fmu, md=md, line=el.sourceline,
                             variables={v.name: v for v in md.modelVariables},
                             units=_units.fmu_units(md, f"FMU {source}"))
        for c in el.iterfind("ssd:Connectors/ssd:Connector", NS):
            _check_connector(comp, c, ssd_name, ssd_units)
        for b in el.iterfind("ssd:ParameterBindings/ssd:ParameterBinding", NS):
            ssv = _apply_binding(comp, b, folder, ssd_name, container, ssd_units)
            if ssv is not None and inputs is not None:
                inputs.append(ssv)
        for hint in el.iterfind("ssd:Annotations/ssc:Annotation/osp:StepSizeHint", NS):
            comp.step_hint = number_attribute(hint, "value", f"{where}: step size hint in {ssd_name}",
                                              required=True, positive=True)
        components.append(comp)

    by_name = {c.name: c for c in components}
    connections = []
    fed: dict[tuple[str, str], ConnectionSpec] = {}
    for el in system_el.iterfind("ssd:Connections/ssd:Connection", NS):
        conn = _check_connection(el, by_name, ssd_name, ssd_units)
        if conn.dst in fed:
            raise UserError(f"{ssd_name} line {el.sourceline}: input {conn.dst[0]}.{conn.dst[1]} is "
                            f"already connected (line {fed[conn.dst].line}); an input takes one connection")
        fed[conn.dst] = conn
        connections.append(conn)

    variants = {}
    vdir = folder / "variants"
    if vdir.is_dir():
        variants = {p.stem: resolve_inside(folder, f"variants/{p.name}", f"{path}: variant {p.stem!r}",
                                           "file", container) for p in sorted(vdir.glob("*.ssv"))}
    system = SystemSpec(name=root.get("name") or path.stem, path=path, ssd=ssd_name,
                        components=components, connections=connections, start_time=start,
                        stop_time=stop, step_size=step, variants=variants,
                        description=system_el.get("description") or root.get("description"),
                        ssd_file=folder / "SystemStructure.ssd", units=ssd_units)
    return system


_IDENTIFIER = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")


def _read_md(fmu: Path, where: str, budget: Budget | None = None):
    """Read and validate a modelDescription.

    The FMU's archive is checked first (member names, links, sizes and ratios
    within ``budget``; the XML read at most ``AICOSIM_MAX_XML`` bytes, without a
    DOCTYPE), and the model identifier, which names the FMU's library, must be
    a plain identifier (the library is then a member of the FMU).

    The one FMI violation tolerated is an input without a start value (common
    in third-party FMUs): such an FMU is loaded, and :func:`check_inputs`
    refuses it only if that input is left unconnected and unset.
    """
    budget = budget or Budget()
    xml = read_member(fmu, "modelDescription.xml", where, budget.limits, budget.left)
    parse_xml(None, f"{where}: modelDescription.xml", budget.limits, data=xml)
    md = _read_md_fmpy(fmu, where)
    for kind in (md.coSimulation, md.modelExchange):
        if kind is not None and not _IDENTIFIER.fullmatch(kind.modelIdentifier or ""):
            raise UserError(f"{where}: modelIdentifier {kind.modelIdentifier!r} is not a plain identifier "
                            "(it names the FMU's library, which must be inside the FMU)")
    return md


def read_fmu_description(fmu: str | os.PathLike, where: str | None = None):
    """The checked model description of an FMU file (see :func:`_read_md`); UserError if unsafe or invalid."""
    fmu = Path(fmu)
    if not fmu.is_file():
        raise UserError(f"{fmu}: no such FMU")
    return _read_md(fmu, where or str(fmu))


def _read_md_fmpy(fmu: Path, where: str):
    from fmpy import read_model_description
    from fmpy.model_description import ValidationError

    try:
        return read_model_description(str(fmu), validate=True)
    except ValidationError as e:
        problems = list(e.problems)
        if problems and all(p.endswith("has no start value.") for p in problems):
            md = read_model_description(str(fmu), validate=False)
            missing = {v.name for v in md.modelVariables if v.start is None and v.causality == "input"}
            if all(any(f'"{n}"' in p for n in missing) for p in problems):
                return md
        raise UserError(f"{where}: invalid modelDescription.xml:\n" + "\n".join("  " + p for p in problems)) from None
    except Exception as e:  # noqa: BLE001 - fmpy raises plain exceptions
        raise UserError(f"{where}: cannot read its modelDescription.xml: {e}") from e


def _resolve_source(folder: Path, source: str, fmu_dirs: list[Path], where: str, container: str) -> Path:
    """The FMU file of a component source: inside the archive or folder, else (folders only) in ``fmu_dirs``."""
    local = resolve_inside(folder, source, where, "source", container)
    if local.is_file():
        return local
    if container == "archive":
        raise UserError(f'{where}: attribute source="{source}": the archive has no member {source} '
                        "(an .ssp archive must contain every FMU it uses)")
    for d in fmu_dirs:
        cand = Path(d) / Path(source).name
        if cand.is_file():
            return cand
    looked = [str(local)] + [str(Path(d) / Path(source).name) for d in fmu_dirs]
    raise UserError(f"{where}: FMU {source} not found (looked at {', '.join(looked)})")


def _check_connector(comp: ComponentSpec, c, ssd_name: str, ssd_units: dict | None = None) -> None:
    name, kind = c.get("name"), c.get("kind")
    where = f"{ssd_name} line {c.sourceline}: connector {comp.name}.{name}"
    var = comp.variables.get(name)
    if var is None:
        raise UserError(f"{where}: FMU {comp.model_name} has no variable {name!r}"
                        f"{_did_you_mean(name, comp.variables)}")
    if var.causality not in _CONNECTOR_KINDS or kind != var.causality:
        raise UserError(f"{where}: kind {kind!r} does not match the variable's causality "
                        f"{var.causality!r}")
    for child in c:
        if isinstance(child.tag, str) and etree.QName(child).namespace == NS["ssc"]:
            typ = etree.QName(child).localname
            if typ != var.type:
                raise UserError(f"{where}: connector type {typ} does not match the variable's type {var.type}")
            if child.get("unit") is not None:           # SSP 1.0: a unit of the SSD's ssd:Units
                declared = _units.require(child.get("unit"), (ssd_units or {}, comp.units), where)
                if _units.conversion(_units.lookup(var.unit, comp.units), declared) is None:
                    raise UserError(f"{where}: declared in {declared.text()}, but the FMU variable "
                                    f"{comp.name}.{name} is in {_units.lookup(var.unit, comp.units).text()}: "
                                    "units not commensurable")
                comp.connector_units[name] = declared
    comp.connectors[name] = kind


def _apply_binding(comp: ComponentSpec, b, folder: Path, ssd_name: str, container: str = "loop folder",
                   ssd_units: dict | None = None) -> Path | None:
    """Apply a component's parameter binding; return the ``.ssv`` it read, if any."""
    if b.get("prefix"):
        raise UserError(f"{ssd_name} line {b.sourceline}: parameter binding prefixes are not supported; "
                        "use unprefixed names in a component-level binding")
    if b.find("ssd:ParameterMapping", NS) is not None:
        raise UserError(f"{ssd_name} line {b.sourceline}: parameter mappings are not supported")
    source = b.get("source")
    ssv = None
    if source is not None:
        ssv = resolve_inside(folder, source, f"{ssd_name} line {b.sourceline}: parameter binding of "
                             f"component {comp.name!r}", "source", container)
        if not ssv.is_file():
            raise UserError(f'{ssd_name} line {b.sourceline}: parameter binding of component {comp.name!r}: '
                            f'attribute source="{source}": no such file in the {container}')
        where = f"{ssd_name} line {b.sourceline}: {source}"
        ps_el = read_ssv_tree(ssv, where)
        sets = [(ps_el, (), source)]                 # an .ssv names the units of its own ssv:Units
        origin_file = f"{source}"
    else:
        sets = [(ps, (ssd_units or {},), ssd_name)   # inline: its own ssv:Units, then the SSD's
                for ps in b.iterfind("ssd:ParameterValues/ssv:ParameterSet", NS)]
        origin_file = ssd_name
    for ps, outer, file_name in sets:
        named, own = value_units(ps, file_name)
        for name, typ, value, line in _parameter_set(ps, file_name):
            origin = f"{origin_file} line {line} ({comp.name})"
            apply_value(comp, name, value, origin, typ)
            apply_value_unit(comp, name, named.get(name), (own,) + outer, origin)
    return ssv


def _check_connection(el, by_name: dict[str, ComponentSpec], ssd_name: str,
                      ssd_units: dict | None = None) -> ConnectionSpec:
    se, sc, ee, ec = (el.get(a) for a in ("startElement", "startConnector", "endElement", "endConnector"))
    where = f"{ssd_name} line {el.sourceline}: connection {se}.{sc} -> {ee}.{ec}"
    if se is None or ee is None:
        raise UserError(f"{where}: connections to the system boundary are not supported")
    ends = []
    for comp_name, conn_name, role in ((se, sc, "start"), (ee, ec, "end")):
        comp = by_name.get(comp_name)
        if comp is None:
            raise UserError(f"{where}: no component named {comp_name!r}"
                            f"{_did_you_mean(comp_name, by_name)}")
        var = comp.variables.get(conn_name)
        if var is None:
            raise UserError(f"{where}: component {comp_name!r} ({comp.model_name}) has no variable "
                            f"{conn_name!r}{_did_you_mean(conn_name, comp.variables)}")
        if conn_name not in comp.connectors:
            raise UserError(f"{where}: {comp_name}.{conn_name} is not declared as a connector of "
                            f"component {comp_name!r} (external importers require it)")
        ends.append(var)
    src, dst = ends
    if src.causality != "output":
        raise UserError(f"{where}: the start {se}.{sc} has causality {src.causality!r}; "
                        "a connection must start at an output")
    if dst.causality != "input":
        raise UserError(f"{where}: the end {ee}.{ec} has causality {dst.causality!r}; "
                        "a connection must end at an input")
    if src.type != dst.type:
        raise UserError(f"{where}: type mismatch: {se}.{sc} is {src.type}, {ee}.{ec} is {dst.type}")
    if src.type != "Real":
        raise UserError(f"{where}: {src.type} connections are not supported (aicosim connects Real signals)")
    factor, offset = 1.0, 0.0
    lt = el.find("ssc:LinearTransformation", NS)
    if lt is not None:
        factor = number_attribute(lt, "factor", ssd_name, default=1.0)
        offset = number_attribute(lt, "offset", ssd_name, default=0.0)
    # SSP 1.0: convert from the start's unit to the end connector's, then the transformation
    sconn, econn = by_name[se], by_name[ee]
    f, o = _units.connection_map(
        _units.lookup(src.unit, sconn.units), sconn.connector_units.get(sc),
        econn.connector_units.get(ec), _units.lookup(dst.unit, econn.units), (factor, offset),
        el.get("suppressUnitConversion", "false").strip() in ("true", "1"), where, f"{se}.{sc}", f"{ee}.{ec}")
    return ConnectionSpec((se, sc), (ee, ec), f, o, el.sourceline, (factor, offset))


def apply_variant(system: SystemSpec, variant: str) -> None:
    ssv = system.variants.get(variant)
    if ssv is None:
        have = ", ".join(system.variants) or "none"
        raise UserError(f"{system.path}: no variant {variant!r} (variants: {have})")
    where = f"{system.path}: variants/{ssv.name}"
    ps = read_ssv_tree(ssv, where)
    named, own = value_units(ps, where)
    for name, typ, value, line in _parameter_set(ps, where):
        comp_name, _, var = name.partition(".")
        if not var:
            raise UserError(f"{where} line {line}: parameter name {name!r} must be component.variable")
        comp = system.component(comp_name)
        apply_value(comp, var, value, f"{where} line {line}", typ)
        apply_value_unit(comp, var, named.get(name), (own, system.units), f"{where} line {line}")


def apply_override(system: SystemSpec, text: str) -> None:
    """Apply ``component.variable=value`` (the CLI's ``--set``)."""
    target, eq, value = text.partition("=")
    comp_name, dot, var = target.strip().partition(".")
    if not eq or not dot or not var or not value.strip():
        raise UserError(f"--set {text!r}: expected component.variable=value")
    apply_value(system.component(comp_name), var, value, f"--set {text}")


def check_inputs(system: SystemSpec) -> None:
    """Every unconnected input needs a start value (from the FMU, a binding or --set)."""
    connected = {c.dst for c in system.connections}
    for comp in system.components:
        for v in comp.md.modelVariables:
            if v.causality == "input" and (comp.name, v.name) not in connected:
                if v.start is None and v.name not in comp.values:
                    raise UserError(f"{system.ssd} line {comp.line}: input {comp.name}.{v.name} is not "
                                    "connected and has no start value; connect it or set it "
                                    f"(--set {comp.name}.{v.name}=VALUE)")
