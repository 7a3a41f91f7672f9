"""Units as SSP 1.0 defines them: definitions, conversions, and what the loader does with them.

SSP 1.0 (``SystemStructureCommon.xsd``, ``TUnit``): a unit is a name and a
``ssc:BaseUnit`` with integer exponents of kg, m, s, A, K, mol, cd and rad
and a ``factor`` and ``offset``: a value ``v`` in the unit is
``factor * v + offset`` in the SI base units of its exponents (FMI 2.0
section 2.2.2 defines ``fmiModelDescription/UnitDefinitions`` the same way).
Two units are *commensurable* when their exponents are equal; a value then
converts as ``v2 = (f1 * v1 + o1 - o2) / f2``.

Where units come from (SSP 1.0):

* a connector's unit: the ``unit`` attribute of its ``ssc:Real`` type
  element, naming a unit of the SSD's ``ssd:Units``; without it, the unit of
  the FMU variable;
* a parameter value's unit: the ``unit`` attribute of its ``ssv:Real``,
  naming a unit of the enclosing file's units (the ``ssv:Units`` of the
  parameter set, or, for a set written inline in the SSD, the SSD's);
* an FMU variable's unit: its ``unit`` attribute and the FMU's
  ``UnitDefinitions``.

A unit name used in an SSD or SSV that its file does not define is looked up
in the FMUs' definitions of the loop (the same name everywhere means the same
unit); a name defined nowhere is refused.

What the loader does (``aicosim/loading.py`` calls :func:`connection_map`
and :func:`convert_value`):

* **Connections.**  The value an input receives is the source value
  converted from the source's unit to the end connector's unit, then the
  connection's ``ssc:LinearTransformation`` (``factor * x + offset``, applied
  in the end connector's unit, as SSP 1.0 says: "the value of source is
  already converted to the target unit"), then converted to the unit of the
  destination FMU variable when the end connector declares another one.  A
  start connector declaring a unit other than its variable's is converted the
  same way.  ``suppressUnitConversion="true"`` turns all conversions of that
  connection off (the transformation alone applies).  All of it composes into
  one ``factor * x + offset`` per connection, applied by the master (and by
  the exported FMU).
* **Parameter values.**  A Real value with a unit is converted to the unit of
  the variable it sets.
* **Refusals.**  Units that are not commensurable (a connector in rad on an
  input in 1/s, a value in m for a parameter in s), a unit name defined
  nowhere, or a unit without a base-unit definition that differs from the
  other end by name: a :class:`~aicosim.errors.UserError` (exit 2) naming
  both ends and both units.
* **Generic signals.**  An end without a unit, or in the dimensionless unit
  ``1``, is a generic signal: it connects to any unit unconverted (aicosim's
  generic blocks - references, gains, feedback - are declared in ``1``).
  Between two dimensionless units (``1`` and ``%``, say) the factors still
  apply.
"""
from __future__ import annotations

from dataclasses import dataclass

from aicosim.errors import UserError

SSC = "http://ssp-standard.org/SSP1/SystemStructureCommon"
EXPONENTS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


@dataclass(frozen=True)
class Unit:
    """A unit definition: SI exponents, factor and offset, and where it was defined."""

    name: str
    exponents: tuple[int, ...] | None       # None: defined without a base unit (FMI allows it)
    factor: float = 1.0
    offset: float = 0.0
    origin: str = ""

    @property
    def dimensionless(self) -> bool:
        return self.exponents is not None and not any(self.exponents)

    def text(self) -> str:
        if self.exponents is None:
            return f"{self.name} (no base unit)"
        dims = ".".join(f"{n}{'' if e == 1 else e}" for n, e in zip(EXPONENTS, self.exponents) if e) or "1"
        extra = "".join([f" x{self.factor:.12g}" if self.factor != 1.0 else "",
                         f" {self.offset:+.12g}" if self.offset != 0.0 else ""])
        return f"{self.name} [{dims}{extra}]"


Map = tuple[float, float]          # x -> a * x + b
IDENTITY: Map = (1.0, 0.0)


def compose(first: Map, then: Map) -> Map:
    """The map ``then(first(x))``; exact when either is the identity."""
    if first == IDENTITY:
        return then
    if then == IDENTITY:
        return first
    a1, b1 = first
    a2, b2 = then
    return a2 * a1, a2 * b1 + b2


# ------------------------------------------------------------- definitions
def parse_units(el, where: str) -> dict[str, Unit]:
    """Unit definitions of an ``ssd:Units``/``ssv:Units`` element (None: none)."""
    units: dict[str, Unit] = {}
    if el is None:
        return units
    for u in el.iterfind(f"{{{SSC}}}Unit"):
        name = u.get("name")
        if name in units:
            raise UserError(f"{where} line {u.sourceline}: unit {name!r} is defined twice")
        b = u.find(f"{{{SSC}}}BaseUnit")
        exps = tuple(int(b.get(n, 0)) for n in EXPONENTS)
        units[name] = Unit(name, exps, float(b.get("factor", 1.0)), float(b.get("offset", 0.0)),
                           f"{where} line {u.sourceline}")
        if units[name].factor == 0.0:
            raise UserError(f"{where} line {u.sourceline}: unit {name!r} has factor 0")
    return units


def fmu_units(md, where: str) -> dict[str, Unit]:
    """Unit definitions of an FMU's modelDescription (fmpy ModelDescription)."""
    units = {}
    for u in md.unitDefinitions or []:
        b = u.baseUnit
        if b is None:
            units[u.name] = Unit(u.name, None, origin=where)
        else:
            units[u.name] = Unit(u.name, tuple(int(getattr(b, n) or 0) for n in EXPONENTS),
                                 float(b.factor if b.factor is not None else 1.0),
                                 float(b.offset if b.offset is not None else 0.0), where)
    return units


def lookup(name: str | None, *tables: dict[str, Unit]) -> Unit | None:
    """The first definition of ``name`` in ``tables``; None if ``name`` is None or defined nowhere."""
    if name is None:
        return None
    for t in tables:
        if name in t:
            return t[name]
    return None


# ------------------------------------------------------------- conversions
def conversion(src: Unit | None, dst: Unit | None) -> Map | None:
    """The map from values in ``src`` to values in ``dst``; None if they are not commensurable.

    Identity when either is missing or a generic dimensionless ``1`` meets a
    dimensional unit (see the module docstring), or when both are the same unit.
    """
    if src is None or dst is None:
        return IDENTITY
    if src.name == dst.name and (src.exponents is None or dst.exponents is None or
                                 (src.exponents, src.factor, src.offset) == (dst.exponents, dst.factor, dst.offset)):
        return IDENTITY
    if src.exponents is None or dst.exponents is None:
        return None
    if src.dimensionless != dst.dimensionless and (_generic(src) or _generic(dst)):
        return IDENTITY
    if src.exponents != dst.exponents:
        return None
    if (src.factor, src.offset) == (dst.factor, dst.offset):
        return IDENTITY
    return src.factor / dst.factor, (src.offset - dst.offset) / dst.factor


def _generic(u: Unit) -> bool:
    return u.dimensionless and u.factor == 1.0 and u.offset == 0.0


def connection_map(src_var: Unit | None, src_conn: Unit | None, dst_conn: Unit | None, dst_var: Unit | None,
                   transformation: Map, suppress: bool, where: str, src_name: str, dst_name: str) -> Map:
    """The composed map of one connection (see the module docstring); UserError if not commensurable.

    ``src_var``/``dst_var``: the units of the FMU variables; ``src_conn``/
    ``dst_conn``: the units the connectors declare (None: the variable's).
    """
    if suppress:
        return transformation
    start = src_conn or src_var
    end = dst_conn or dst_var
    steps = [(src_var, start, f"{src_name} (its variable)", f"{src_name} (its connector)"),
             (start, end, src_name, dst_name),
             (end, dst_var, f"{dst_name} (its connector)", f"{dst_name} (its variable)")]
    maps = []
    for a, b, na, nb in steps:
        m = conversion(a, b)
        if m is None:
            raise UserError(f"{where}: units not commensurable: {na} is in {a.text()}, {nb} is in {b.text()}; "
                            "convert explicitly (ssc:LinearTransformation with suppressUnitConversion=\"true\") "
                            "or fix the unit")
        maps.append(m)
    return compose(compose(compose(maps[0], maps[1]), transformation), maps[2])


def convert_value(value: float, src: Unit | None, dst: Unit | None, where: str, name: str) -> float:
    """``value`` given in ``src`` as a value in ``dst`` (a parameter value for its variable)."""
    m = conversion(src, dst)
    if m is None:
        raise UserError(f"{where}: the value of {name} is given in {src.text()}, but {name} is in "
                        f"{dst.text()}: units not commensurable")
    if m == IDENTITY:
        return value
    return m[0] * value + m[1]


def require(name: str | None, tables: tuple[dict[str, Unit], ...], where: str) -> Unit | None:
    """The definition of a unit an SSD/SSV names; UserError if it is defined nowhere."""
    if name is None:
        return None
    u = lookup(name, *tables)
    if u is None:
        raise UserError(f"{where}: unit {name!r} is not defined (no ssc:Unit of that name in the file's "
                        "Units, nor in the FMUs' UnitDefinitions)")
    return u


def units_element(root, ns: str):
    """The ``Units`` child of an SSD root or SSV parameter set (namespace ``ns``), or None."""
    for child in root:
        if isinstance(child.tag, str) and child.tag == f"{{{ns}}}Units":
            return child
    return None


__all__ = ["Unit", "parse_units", "fmu_units", "conversion", "connection_map", "convert_value", "require",
           "units_element", "compose", "IDENTITY"]
