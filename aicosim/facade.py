"""The one FMU facade base that every aicosim FMU derives from.

A facade is a thin :class:`AicoSlave` subclass that maps FMI variables onto an
algorithm core (a plain Python class in ``controllers/`` or ``plants/``).  The
base takes care of everything pythonfmu leaves out or gets wrong, so that
every FMU passes ``fmpy.validation.validate_fmu`` with no messages:

* **Variables with units and descriptions.**  ``parameter``, ``input``,
  ``output`` (and their ``*_vector`` forms for arrays, named ``w[1]``,
  ``w[2]``, ...) register FMI scalar variables; the modelDescription gets a
  ``UnitDefinitions`` section for every unit used.  A vector is an array
  ``self.w`` or, with ``plain=True``, plain attributes ``w[1]``, ``w[2]``, ...
  read and written as one sequence (``get_vector``/``set_vector``; ``group``
  makes such a vector of scalar variables with names of their own).
* **Truthful model structure.**  Every output states what it depends on:
  ``depends=()`` for an output that is a function of the state only (a plant),
  or the names of the inputs it is computed from in the same step (direct
  feedthrough, e.g. a controller's ``u`` on ``r`` and ``y``).  The base writes
  ``ModelStructure/Outputs`` with ``dependencies``/``dependenciesKind`` and the
  ``InitialUnknowns`` list.  A master orders components and detects algebraic
  loops from this, so it must be true.
* **Variability.**  Parameters are ``fixed``; Real inputs/outputs are
  ``continuous``; Integer/Boolean inputs/outputs are ``discrete`` (pythonfmu
  omits it and fmpy then refuses the FMU).
* **Parameters declared once, in the core.**  ``parameters_of(Core, ...)``
  registers FMU parameters from the core's :class:`~aicosim.core.Param`
  declarations (start value, unit, description, range) and ``make_core(Core)``
  builds the core from their values by keyword; ``parameter`` registers a
  parameter the core does not have (``decimation``, a fixed-size FMU vector).
* **Parameter checks at initialisation.**  Each parameter carries its allowed
  range or choices; ``exit_initialization_mode`` checks them all (plus the
  facade's own cross-checks in :meth:`AicoSlave.validate`) and reports each
  violation as an FMI error log message naming the instance, the parameter,
  its value and the allowed range.  pythonfmu then returns fmi2Fatal for the
  call (it turns any Python exception into fatal); the message is delivered
  before.
* **Initial outputs in initialisation mode.**  FMI 2 lets an importer read the
  ``InitialUnknowns`` in initialisation mode, and importers such as libcosim
  iterate set-input/get-output there to propagate initial values.  While in
  initialisation mode, every ``fmi2GetReal`` re-runs :meth:`AicoSlave.setup`
  on the current parameters and inputs so the outputs are the real initial
  outputs, not placeholders.
* **Exceptions become FMI errors with text.**  :meth:`do_step` catches every
  exception from the facade or core, logs it (a :class:`~aicosim.core.ModelError`
  as its message, anything else with the traceback) with status error, and
  returns ``False`` (pythonfmu reports fmi2Discard; a master must treat that
  as a failed step).
* **Decimation.**  Every FMU has the parameter ``decimation`` (default 1): with
  N > 1 it advances its model only at every N-th ``fmi2DoStep``, over N steps,
  and holds its outputs in between, so a multi-rate loop can run in a master
  that steps every FMU at one rate (``aicosim export`` uses it).
* **Real FMU state, complete by construction.**  ``fmi2GetFMUstate``/
  ``fmi2SetFMUstate`` and state serialisation save a deep copy of *every*
  instance attribute (the registered variables' storage, the core
  ``self.model`` with its numpy arrays and random generators, the time, and
  whatever else a facade assigns) except the fixed bookkeeping that
  pythonfmu and this base create before :meth:`AicoSlave.define` runs (the
  variable table, log queue, units, ranges).  Nothing is opt-in, so no
  attribute can be forgotten; restoring also removes attributes created after
  the save.  A master can roll back and reproduce the later trajectory exactly.
  (State kept in a *class* attribute mutated in place would escape this; the
  facades keep none, and cores hold the state anyway.)

A facade implements :meth:`define` (register variables), :meth:`setup` (build
the core from the parameters and set the initial outputs) and :meth:`step`
(advance one communication interval).  Timing convention (the same for every
aicosim FMU): ``do_step(t, h)`` reads the inputs as values at ``t``.  An
output with direct feedthrough is computed from them and held over
``[t, t+h)``; a state-only output is the value at ``t+h``.
"""
from __future__ import annotations

import copy
import math
import pickle
import traceback
from functools import partial
from operator import attrgetter, itemgetter
from typing import Any, Callable, Iterable, Sequence
from xml.etree.ElementTree import Element, SubElement

import numpy as np
from pythonfmu import Fmi2Slave
from pythonfmu.default_experiment import DefaultExperiment
from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Status, Fmi2Variability
from pythonfmu.variables import Boolean, Integer, Real, String

from aicosim.core import Core, Limits, ModelError

__all__ = ["AicoSlave", "ParameterSpec", "BASE_UNITS"]

#: SI base-unit exponents for the units used in this project (FMI 2.0 section
#: 2.2.2).  A unit not listed here is still declared, without a BaseUnit.
BASE_UNITS: dict[str, dict[str, Any]] = {
    "1": {},
    "s": {"s": 1},
    "1/s": {"s": -1},
    "Hz": {"s": -1},
    "rad": {"rad": 1},
    "rad/s": {"rad": 1, "s": -1},
    "rad/s2": {"rad": 1, "s": -2},
    "deg": {"rad": 1, "factor": math.pi / 180.0},
    "deg/s": {"rad": 1, "s": -1, "factor": math.pi / 180.0},
    "rpm": {"rad": 1, "s": -1, "factor": 2.0 * math.pi / 60.0},
    "m": {"m": 1},
    "m/s": {"m": 1, "s": -1},
    "kg": {"kg": 1},
    "kg.m2": {"kg": 1, "m": 2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "N.m.s/rad": {"kg": 1, "m": 2, "s": -1, "rad": -1},
    "N.m/rad": {"kg": 1, "m": 2, "s": -2, "rad": -1},
    "N.m.s2": {"kg": 1, "m": 2},
    "N.m/A": {"kg": 1, "m": 2, "s": -2, "A": -1},
    "V": {"kg": 1, "m": 2, "s": -3, "A": -1},
    "V/V": {},
    "V.s/rad": {"kg": 1, "m": 2, "s": -2, "A": -1, "rad": -1},
    "A": {"A": 1},
    "Ohm": {"kg": 1, "m": 2, "s": -3, "A": -2},
    "H": {"kg": 1, "m": 2, "s": -2, "A": -2},
    "W": {"kg": 1, "m": 2, "s": -3},
    "K": {"K": 1},
    "degC": {"K": 1, "offset": 273.15},
    "L/min": {"m": 3, "s": -1, "factor": 1e-3 / 60.0},
}


class ParameterSpec(Limits):
    """Allowed values of one parameter, checked when initialisation ends."""

    def __init__(self, name: str, kind: str, low=None, high=None, low_open=False,
                 high_open=False, choices: dict | None = None):
        super().__init__(kind, low, high, low_open, high_open, choices)
        self.name = name


class AicoSlave(Fmi2Slave):
    """Base class of every aicosim FMU facade (see the module docstring).

    Class attributes a facade sets:

    ``description``
        One line: what the FMU is, with the paper and equation it implements.
    ``default_step_size``, ``default_stop_time``
        The DefaultExperiment of the FMU.
    ``abstract``
        True on intermediate base classes that are not FMUs themselves.
    """

    abstract = True
    description = "aicosim FMU"
    author = "aicosim"
    license = "MIT"
    version = "0.1.0"
    default_step_size = 1e-3
    default_stop_time = 1.0

    #: instance attributes that are bookkeeping, never FMU state (besides pythonfmu's own)
    _BOOKKEEPING = frozenset({"_units", "_specs", "_depends", "_inputs", "_exposed", "default_experiment",
                              "get_real", "_refs_donated", "_bookkeeping", "_computed", "_rget", "_rtab",
                              "_elements", "_vget", "_vput", "_vnames"})

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        # pythonfmu's attributes (variable table, log queue, instance name, ...) are not state
        self._bookkeeping = frozenset(self.__dict__) | self._BOOKKEEPING
        self.model: Any = None
        self._units: dict[str, str] = {}
        self._specs: list[ParameterSpec] = []
        self._depends: dict[str, tuple[str, ...]] = {}
        self._inputs: list[str] = []
        self._exposed: dict[type, dict[str, str]] = {}
        self._computed: set[str] = set()        # outputs evaluated when read (``compute=``)
        self._elements: dict[str, tuple[str, int]] = {}   # vector element name -> (array attribute, index)
        self._vnames: dict[str, tuple[str, ...]] = {}       # plain vector -> the names of its elements (group)
        self._vget: dict[str, Callable[[], tuple]] = {}     # ... -> reader of its elements
        self._vput: dict[str, Callable[[Sequence], None]] = {}   # ... -> writer of its elements
        self._time = 0.0
        self.default_experiment = DefaultExperiment(
            start_time=0.0, stop_time=self.default_stop_time, step_size=self.default_step_size)
        self.define()
        self._calls = 0
        self.parameter("decimation", 1, "1",
                       "advance the model only every N-th doStep, over N steps, holding the outputs in between "
                       "(for masters that step every FMU at one rate; 1 when the master steps this FMU at its own "
                       "rate)", low=1, high=1_000_000)
        # Until exitInitializationMode, reading outputs evaluates setup() on
        # the current parameters and inputs (see module docstring).
        self.get_real = self._get_real_initialising

    # ------------------------------------------------------------------ hooks
    def define(self) -> None:
        """Register the FMU's variables (override)."""
        raise NotImplementedError

    def setup(self) -> None:
        """Build ``self.model`` from the (valid) parameters; set initial outputs."""

    def validate(self) -> list[str]:
        """Cross-parameter checks; return a list of problems (override if needed)."""
        return []

    def step(self, t: float, h: float) -> None:
        """Advance one communication interval [t, t+h) (override)."""
        raise NotImplementedError

    # ------------------------------------------------------ variable helpers
    def _add(self, var, unit: str | None):
        self.register_variable(var, nested=False)
        if unit is not None:
            self._units[var.name] = unit

    def parameter(self, name: str, start, unit: str | None = "1", description: str = "", *,
                  low=None, high=None, low_open: bool = False, high_open: bool = False,
                  choices: dict | None = None, kind: str | None = None) -> None:
        """Register a fixed parameter with its allowed range (or ``choices``).

        ``kind`` is inferred from ``start`` (bool -> Boolean, int -> Integer,
        str -> String, else Real) unless given.
        """
        if kind is None:
            kind = ("Boolean" if isinstance(start, bool) else "Integer" if isinstance(start, int)
                    else "String" if isinstance(start, str) else "Real")
        if kind == "Real":
            start = float(start)
        setattr(self, name, start)
        cls = {"Real": Real, "Integer": Integer, "Boolean": Boolean, "String": String}[kind]
        self._add(cls(name, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                      description=description, getter=lambda: getattr(self, name),
                      setter=lambda v: setattr(self, name, v)),
                  unit if kind == "Real" else None)
        self._specs.append(ParameterSpec(name, kind, low, high, low_open, high_open, choices))

    def parameters_of(self, core: type[Core], *names) -> None:
        """Register parameters of ``core`` as FMU parameters, from the core's declarations.

        Each name is a core parameter name (the FMU parameter gets the same
        name) or a pair ``(fmu_name, core_name)``; no names: every parameter of
        the core, in its order.  Start value, unit, description and allowed
        values are the core's :class:`~aicosim.core.Param` (a vector one
        registers ``name[1]..name[n]``, n the length of its default), and
        :meth:`make_core` passes the FMU values back by keyword.
        """
        exposed = self._exposed.setdefault(core, {})
        for item in names or tuple(core.params):
            fmu_name, core_name = (item, item) if isinstance(item, str) else item
            p = core.params[core_name]
            if p.vector:
                self.parameter_vector(fmu_name, p.default, p.unit, p.description, **p.limits())
            else:
                self.parameter(fmu_name, p.default, p.unit, p.description, kind=p.kind, **p.limits())
            exposed[core_name] = fmu_name

    def make_core(self, core: type[Core], **values) -> Core:
        """``core(**kw)``: the FMU values of the parameters registered by :meth:`parameters_of`, by keyword,
        updated with ``values`` (parameters the facade derives or does not expose)."""
        kw = {c: getattr(self, f) for c, f in self._exposed.get(core, {}).items()}
        kw.update(values)
        return core(**kw)

    def input(self, name: str, start: float, unit: str = "1", description: str = "") -> None:
        """Register a Real input (held constant over each communication interval)."""
        setattr(self, name, float(start))
        self._add(Real(name, causality=Fmi2Causality.input, variability=Fmi2Variability.continuous,
                       description=description, getter=lambda: getattr(self, name),
                       setter=lambda v: setattr(self, name, v)), unit)
        self._inputs.append(name)

    def output(self, name: str, unit: str = "1", description: str = "", *,
               depends: Sequence[str], start: float = 0.0, compute: Callable[[], float] | None = None) -> None:
        """Register a Real output; ``depends`` lists the inputs with direct feedthrough.

        ``compute``: a function evaluated only when an importer reads the output
        (a costly diagnostic such as the largest weight of a network); the
        output then has no attribute of its own and restoring FMU state leaves it alone.
        """
        if compute is None:
            setattr(self, name, float(start))
            getter, setter = (lambda: getattr(self, name)), (lambda v: setattr(self, name, v))
        else:
            getter, setter = compute, (lambda v: None)
            self._computed.add(name)
        self._add(Real(name, causality=Fmi2Causality.output, variability=Fmi2Variability.continuous,
                       initial=Fmi2Initial.calculated, description=description,
                       getter=getter, setter=setter), unit)
        self._depends[name] = tuple(depends)

    def parameter_vector(self, name: str, values: Iterable[float], unit: str = "1",
                         description: str = "", **limits) -> None:
        """Register parameters ``name[1]..name[n]`` backed by the array ``self.<name>``."""
        arr = np.array(list(values), dtype=float)
        setattr(self, name, arr)
        for i in range(arr.size):
            vname = f"{name}[{i + 1}]"
            get, put = self._element(name, i)

            self._add(Real(vname, causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed,
                           description=f"{description} (element {i + 1})", getter=get, setter=put), unit)
            self._specs.append(_ArraySpec(vname, name, i, **limits))

    def _element(self, name: str, i: int):
        """The getter and setter of element ``i`` of the array ``self.<name>`` (looked up at each
        call, so a restored state's array is the one read); the element is also noted for the
        per-call fast paths (:meth:`_real_tables`)."""
        self._elements[f"{name}[{i + 1}]"] = (name, i)
        def get():
            return float(getattr(self, name)[i])

        def put(v):
            getattr(self, name)[i] = v

        return get, put

    def input_vector(self, name: str, n: int, unit: str = "1", description: str = "",
                     start: float = 0.0, *, plain: bool = False) -> None:
        """Register Real inputs ``name[1]..name[n]`` backed by the array ``self.<name>``.

        ``plain``: the elements are instead plain attributes ``name[1]``, ... (each the variable
        :meth:`input` registers), read as a tuple by ``get_vector(name)`` (see :meth:`group`).
        The modelDescription is the same either way.
        """
        if plain:
            for i in range(n):
                self.input(f"{name}[{i + 1}]", start, unit, f"{description} (channel {i + 1})")
            self.group(name, [f"{name}[{i + 1}]" for i in range(n)])
            return
        setattr(self, name, np.full(n, float(start)))
        for i in range(n):
            vname = f"{name}[{i + 1}]"
            get, put = self._element(name, i)

            self._add(Real(vname, causality=Fmi2Causality.input, variability=Fmi2Variability.continuous,
                           description=f"{description} (channel {i + 1})", getter=get, setter=put), unit)
            self._inputs.append(vname)

    def output_vector(self, name: str, n: int, unit: str = "1", description: str = "", *,
                      depends: Sequence[str], start: float = 0.0, plain: bool = False,
                      compute: Callable[[int], float] | None = None) -> None:
        """Register Real outputs ``name[1]..name[n]`` backed by the array ``self.<name>``.

        ``depends`` applies to every element (name inputs by their scalar names).  ``plain``: the
        elements are instead plain attributes ``name[1]``, ... (each the variable :meth:`output`
        registers), written from a sequence by ``set_vector(name, values)`` (see :meth:`group`).
        ``compute``: element ``i`` (from 0) is ``compute(i)``, evaluated only when read (see
        :meth:`output`; a view of the core's state that nothing in a loop reads every step).
        The modelDescription is the same in every form.
        """
        if plain and compute is not None:
            raise ValueError(f"{type(self).__name__}: output vector {name!r}: plain or computed, not both")
        if plain or compute is not None:
            for i in range(n):
                self.output(f"{name}[{i + 1}]", unit, f"{description} (element {i + 1})", depends=depends,
                            start=start, compute=None if compute is None else (lambda i=i: compute(i)))
            if compute is None:
                self.group(name, [f"{name}[{i + 1}]" for i in range(n)])
            return
        setattr(self, name, np.full(n, float(start)))
        for i in range(n):
            vname = f"{name}[{i + 1}]"
            get, put = self._element(name, i)

            self._add(Real(vname, causality=Fmi2Causality.output, variability=Fmi2Variability.continuous,
                           initial=Fmi2Initial.calculated, description=f"{description} (element {i + 1})",
                           getter=get, setter=put), unit)
            self._depends[vname] = tuple(depends)

    def group(self, name: str, names: Sequence[str]) -> None:
        """Make the registered scalar variables ``names`` the plain vector ``name``.

        Each must be a plain attribute (what :meth:`input`, :meth:`output` and :meth:`parameter`
        register; not a computed output).  :meth:`get_vector` reads them as a tuple in one C-level
        call (an ``operator.itemgetter`` on the instance dictionary) and :meth:`set_vector` writes
        them with one dictionary store each (a function written out for the names, see
        :func:`_compiled_writer`), both built here once.  They stay ordinary instance attributes:
        the FMU state holds them, and the ``fmi2GetReal``/``fmi2SetReal`` fast paths read and write
        them by name.  ``input_vector``/``output_vector`` with ``plain=True`` call this for
        ``name[1]..name[n]``; a facade calls it for signals with names of their own (``v_waist``,
        ``v_shoulder``, ...) or to write several vectors at once.
        """
        names = tuple(names)
        registered = {v.name for v in self.vars.values()}
        cls = type(self)
        wrong = [n for n in names if n not in registered or n in self._computed or n not in self.__dict__
                 or hasattr(type(getattr(cls, n, None)), "__set__")]    # a class descriptor would intercept it
        if not names or wrong or name in self._vnames:
            raise ValueError(f"{type(self).__name__}: plain vector {name!r}: " + (
                f"{wrong} are not plain scalar variables" if wrong else "no elements" if not names
                else "defined twice"))
        d = self.__dict__                   # the same dictionary for the instance's life (state restores update it)
        self._vnames[name] = names
        self._vget[name] = partial(itemgetter(*names) if len(names) > 1 else _one(names[0]), d)
        self._vput[name] = _compiled_writer(d, names)

    def get_vector(self, name: str) -> tuple:
        """The elements of the plain vector ``name`` (:meth:`group`), as a tuple."""
        return self._vget[name]()

    def set_vector(self, name: str, values: Sequence[float]) -> None:
        """Write the sequence ``values`` into the first ``len(values)`` elements of the plain vector
        ``name`` (:meth:`group`); the others keep their values (a controller's ``p`` channels in use).
        More values than elements are an error."""
        self._vput[name](values)

    # --------------------------------------------------------------- logging
    def warn(self, text: str) -> None:
        self.log(f"[{self.instance_name}] t={self._time:.6g} s: {text}", Fmi2Status.warning)

    def error(self, text: str) -> None:
        self.log(f"[{self.instance_name}] t={self._time:.6g} s: {text}", Fmi2Status.error)

    def _drain_warnings(self) -> None:
        model = self.model
        pending = getattr(model, "warnings", None)
        if pending:
            for text in pending:
                self.warn(text)
            pending.clear()

    # ------------------------------------------------------- FMI life cycle
    def _parameter_problems(self) -> list[str]:
        problems = []
        for spec in self._specs:
            value = spec.value_of(self) if isinstance(spec, _ArraySpec) else getattr(self, spec.name)
            why = spec.problem(value)
            if why is not None:
                problems.append(f"invalid parameter {spec.name} = {value!r}: {why}")
        if not problems:
            problems += self.validate()
        return problems

    def _get_real_initialising(self, vrs):
        # In initialisation mode the outputs must reflect the current
        # parameters and inputs: evaluate setup() provisionally.  Invalid
        # parameters are reported at exitInitializationMode, not here.
        try:
            if not self._parameter_problems():
                self.setup()
        except Exception:  # noqa: BLE001 - provisional evaluation only
            pass
        return Fmi2Slave.get_real(self, vrs)

    # ------------------------------------------------ per-call fast paths
    def _real_tables(self) -> tuple[dict, dict]:
        """Value reference -> how to read / write each Real variable, built on first use.

        A scalar variable registered by :meth:`parameter`, :meth:`input` or :meth:`output`
        (an element of a plain vector is one; without ``compute``, and without a dot in its name,
        which ``attrgetter`` would follow: the loop FMU's ``component.parameter``; brackets are
        fine) is the instance attribute of its name: the entry is that name,
        read from and written to ``self.__dict__`` directly (what its getter and setter do,
        without two Python calls).  An element of a vector registered by ``*_vector`` is the pair
        ``(array attribute, index)``, indexed in ``self.__dict__`` directly (what its getter and
        setter do).  Every other Real (computed outputs, an attribute shadowed by a class
        descriptor) keeps its registered getter and setter.
        """
        try:
            return self._rtab
        except AttributeError:
            pass
        d, cls = self.__dict__, type(self)
        plain_attr = lambda n: n in d and not hasattr(type(getattr(cls, n, None)), "__set__")  # noqa: E731
        get, put = {}, {}
        for vr, var in self.vars.items():
            if not isinstance(var, Real):
                continue
            name = var.name
            element = self._elements.get(name)
            if name in self._computed:
                entry = None
            elif element is not None:
                entry = element if plain_attr(element[0]) else None
            else:
                entry = name if plain_attr(name) and "." not in name else None   # attrgetter: a.b nests
            get[vr] = var.getter if entry is None else entry
            put[vr] = var.setter if entry is None else entry
        self._rtab = get, put
        return get, put

    def get_real(self, vrs):
        """``fmi2GetReal``: what pythonfmu's does, with one C-level read per request.

        The readers are cached per requested list of value references (a master asks
        for the same list every step): an ``operator.attrgetter`` of the names when
        every variable is a plain attribute, else a function compiled for the list.
        """
        key = tuple(vrs)
        try:
            read = self._rget[key]
        except (AttributeError, KeyError):
            read = self._reader(key)
        return read()

    def _reader(self, key: tuple):
        try:
            cache = self._rget
        except AttributeError:
            cache = self._rget = {}
        if len(cache) > 64:                     # an importer asking for ever new lists
            cache.clear()
        table = self._real_tables()[0]
        if any(table.get(vr) is None for vr in key):   # not a Real: pythonfmu's own error
            return lambda: Fmi2Slave.get_real(self, list(key))
        entries = [table[vr] for vr in key]
        if all(e.__class__ is str for e in entries):
            names = attrgetter(*entries) if entries else None
            if len(entries) == 1:
                read = lambda: [float(names(self))]  # noqa: E731
            elif entries:
                read = lambda: list(map(float, names(self)))  # noqa: E731
            else:
                read = list
        else:
            read = _compiled_reader(self.__dict__, entries)
        cache[key] = read
        return read

    def set_real(self, vrs, values):
        """``fmi2SetReal`` (what pythonfmu's does, with one dictionary store per plain variable
        or vector element)."""
        try:
            table = self._rtab[1]
        except AttributeError:
            table = self._real_tables()[1]
        d = self.__dict__
        try:
            for vr, v in zip(vrs, values):
                e = table[vr]
                if e.__class__ is str:
                    d[e] = v
                elif e.__class__ is tuple:
                    d[e[0]][e[1]] = v
                else:
                    e(v)
        except KeyError:                        # not a Real: pythonfmu's own error
            Fmi2Slave.set_real(self, vrs, values)

    def setup_experiment(self, start_time: float, stop_time, tolerance):
        self._time = float(start_time)

    def exit_initialization_mode(self):
        problems = self._parameter_problems()
        if problems:
            for p in problems:
                self.log(f"[{self.instance_name}] {p}", Fmi2Status.error)
            self._before_raising()
            raise ValueError("; ".join(problems))
        try:
            self.setup()
        except ModelError as e:
            self.log(f"[{self.instance_name}] initialisation failed: {e}", Fmi2Status.error)
            self._before_raising()
            raise
        except Exception:
            self.log(f"[{self.instance_name}] initialisation failed:\n{traceback.format_exc()}",
                     Fmi2Status.error)
            self._before_raising()
            raise
        self._drain_warnings()
        del self.get_real  # back to the plain class method: no per-call check afterwards

    def _before_raising(self) -> None:
        """Make the exception that follows safe for any importer.

        pythonfmu 0.7 turns an exception escaping a callback into fmi2Fatal and
        releases its three references (class, instance, log queue) right away;
        ``fmi2FreeInstance`` later releases them a second time.  Each release of
        a reference it never took would free live objects and corrupt the
        importer's heap (seen as crashes in libcosim, ecos and fmpy hosts).  So
        before raising, the FMU adds one reference to each of the three, which
        exactly pays for the second release: with the importer freeing the
        instance, everything is freed once; without, it leaks a few objects.
        """
        import ctypes

        if getattr(self, "_refs_donated", False):
            return
        self._refs_donated = True
        for obj in (type(self), self, self.log_queue):
            ctypes.pythonapi.Py_IncRef(ctypes.py_object(obj))

    def do_step(self, current_time: float, step_size: float) -> bool:
        n = self._calls
        self._calls = n + 1
        if self.decimation > 1:
            if n % self.decimation:
                return True                     # between samples: outputs held
            step_size = step_size * self.decimation
        self._time = current_time
        try:
            self.step(current_time, step_size)
        except ModelError as e:
            self.error(str(e))
            return False
        except Exception:  # noqa: BLE001 - the text must reach the importer
            self.error("unexpected exception in do_step:\n" + traceback.format_exc())
            return False
        if self.model is not None and getattr(self.model, "warnings", None):
            self._drain_warnings()
        return True

    def terminate(self):
        counts = getattr(self.model, "counts", None)
        if counts:
            summary = ", ".join(f"{k}: {n}" for k, n in counts.items())
            self.log(f"[{self.instance_name}] guarded conditions over the run: {summary}",
                     Fmi2Status.warning)

    # ------------------------------------------------------------ FMU state
    def _state_names(self) -> list[str]:
        skip = self._bookkeeping
        return [k for k in self.__dict__ if k not in skip]

    def _get_fmu_state(self) -> dict:
        # One deep copy of everything, so that references shared between the facade and
        # its core stay shared; a reference back to the slave itself stays that reference.
        state = {k: self.__dict__[k] for k in self._state_names()}
        return copy.deepcopy(state, {id(self): self})

    def _set_fmu_state(self, state: dict) -> None:
        for k in self._state_names():
            if k not in state:
                del self.__dict__[k]          # created after the save
        # deep copy again: the same saved state may be restored several times
        self.__dict__.update(copy.deepcopy(state, {id(self): self}))

    @staticmethod
    def _fmu_state_to_bytes(state: dict) -> bytes:
        return pickle.dumps(state, protocol=pickle.HIGHEST_PROTOCOL)

    @staticmethod
    def _fmu_state_from_bytes(state: bytes) -> dict:
        return pickle.loads(state)

    # --------------------------------------------------- modelDescription
    def to_xml(self, model_options: dict = dict()) -> Element:  # noqa: B006 - pythonfmu signature
        root = super().to_xml(model_options)
        cs = root.find("CoSimulation")
        cs.set("canGetAndSetFMUstate", "true")
        cs.set("canSerializeFMUstate", "true")

        variables = list(self.vars.values())
        index = {v.name: i + 1 for i, v in enumerate(variables)}

        # units on the type elements, and their definitions
        mv = root.find("ModelVariables")
        used = []
        for sv in mv.findall("ScalarVariable"):
            unit = self._units.get(sv.get("name"))
            real = sv.find("Real")
            if unit is not None and real is not None:
                real.set("unit", unit)
                if unit not in used:
                    used.append(unit)
        if used:
            ud = Element("UnitDefinitions")
            for unit in used:
                u = SubElement(ud, "Unit", {"name": unit})
                base = BASE_UNITS.get(unit)
                if base:
                    SubElement(u, "BaseUnit", {k: (repr(float(v)) if k in ("factor", "offset") else str(v))
                                               for k, v in base.items()})
                elif base is not None:  # dimensionless
                    SubElement(u, "BaseUnit", {})
            root.insert(list(root).index(cs) + 1, ud)

        # truthful model structure
        ms = root.find("ModelStructure")
        for child in list(ms):
            ms.remove(child)
        outputs = [v for v in variables if v.causality == Fmi2Causality.output]
        if outputs:
            out_el = SubElement(ms, "Outputs")
            for v in outputs:
                deps = self._depends[v.name]
                unknown = [d for d in deps if d not in self._inputs]
                if unknown:
                    raise ValueError(f"{type(self).__name__}: output {v.name} depends on "
                                     f"{unknown}, which are not inputs")
                SubElement(out_el, "Unknown", {
                    "index": str(index[v.name]),
                    "dependencies": " ".join(str(index[d]) for d in deps),
                    "dependenciesKind": " ".join("dependent" for _ in deps)})
            init_el = SubElement(ms, "InitialUnknowns")
            for v in outputs:
                SubElement(init_el, "Unknown", {"index": str(index[v.name])})
        return root


class _ArraySpec(ParameterSpec):
    """Range check of one element of a parameter vector."""

    def __init__(self, vname: str, array: str, i: int, **limits):
        super().__init__(vname, "Real", **limits)
        self.array, self.i = array, i

    def value_of(self, slave) -> float:
        return float(getattr(slave, self.array)[self.i])


def _compiled_reader(d: dict, entries: list) -> Callable[[], list]:
    """A function returning the values of ``entries`` read from the instance dictionary ``d``.

    Each entry is an attribute name, an ``(array attribute, index)`` pair or a getter (see
    :meth:`AicoSlave._real_tables`).  The function is written out for the list (each array
    converted to a list once per call, elements indexed with literal indices) and compiled once:
    a request for the 15 outputs of a controller is then one call instead of 15 closures.  The
    source is built only from indices and from names passed as string constants (``repr``).
    """
    arrays: dict[str, str] = {}
    getters: dict[str, Callable] = {}
    items = []
    for e in entries:
        if e.__class__ is str:
            items.append(f"float(d[{e!r}])")
        elif e.__class__ is tuple:
            a = arrays.setdefault(e[0], f"a{len(arrays)}")
            items.append(f"float({a}[{int(e[1])}])")
        else:
            g = f"g{len(getters)}"
            getters[g] = e
            items.append(f"float({g}())")
    lines = [f"def read(d=d, _list=_list{''.join(f', {g}={g}' for g in getters)}):"]
    lines += [f"    {a} = _list(d[{name!r}])" for name, a in arrays.items()]
    lines.append(f"    return [{', '.join(items)}]")
    namespace = {"d": d, "_list": _as_list, **getters}
    exec(compile("\n".join(lines), "<aicosim fmi2GetReal reader>", "exec"), namespace)  # noqa: S102 - our own source
    return namespace["read"]


def _one(key: str) -> Callable[[dict], tuple]:
    """The reader of a one-element plain vector: ``(d[key],)`` (``itemgetter`` of one key returns the value)."""
    return lambda d: (d[key],)


def _compiled_writer(d: dict, names: tuple) -> Callable[[Sequence], None]:
    """A function storing a sequence of values into the instance dictionary ``d`` under ``names``, in order.

    Written out for the names and compiled once (as :func:`_compiled_reader`): all of them in one
    unpacking store, or the first ``len(values)`` with one store each; ``dict.update(zip(...))``
    costs more than the stores for the few elements of a vector.  More values than names raise
    ``ValueError``.  The source holds only the names, as string constants (``repr``).
    """
    n = len(names)
    lines = ["def write(v, d=d):",
             "    k = len(v)",
             f"    if k == {n}:",
             f"        {', '.join(f'd[{name!r}]' for name in names)}, = v",
             "        return",
             f"    if k > {n}:",
             "        raise ValueError(f'{k} values for {elements}')"]
    lines += [f"    if k > {i}:\n        d[{name!r}] = v[{i}]" for i, name in enumerate(names[:-1])]
    namespace = {"d": d, "elements": f"the {n} elements {', '.join(names)}"}
    exec(compile("\n".join(lines), "<aicosim plain vector writer>", "exec"), namespace)  # noqa: S102 - our own source
    return namespace["write"]


def _as_list(a):
    """An array's elements as Python numbers in one call (``tolist``); a list or tuple as it is."""
    return a.tolist() if a.__class__ is np.ndarray else a
