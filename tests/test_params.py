"""A parameter is declared once, in its core (``aicosim.core.Param``), and the FMUs follow.

* Every core an FMU builds takes its parameters by keyword only: a positional call is a
  ``TypeError``, so two swapped numbers of one type cannot pass silently.
* Every FMU parameter that comes from a core has, in the built FMU's modelDescription, the
  core's default (start), unit and description, and the FMU checks the core's range.
* Every parameter value a loop of ``ssp/`` gives (SSD, ``.ssv``, variants) lies in its declared range.
"""
from __future__ import annotations

import inspect
import tempfile

import fmpy
import pytest
from conftest import ROOT

from aicosim.building import MODEL_PACKAGES, default_packages, discover_facades, loop_dirs
from aicosim.core import Core, Param
from aicosim.loading import apply_variant, load_system

FACADES = {f.name: f.cls for f in discover_facades(default_packages(ROOT), list(MODEL_PACKAGES))}

#: Facades without a core: a static map from inputs to outputs, whose parameters the facade declares
#: itself (there is no second place for them).
NO_CORE = {"OutputFeedback", "Potentiometer", "Kinematics", "LinearTransform"}


def _slave(cls):
    with tempfile.TemporaryDirectory() as res:
        return cls(instance_name="params", resources=res)


def _initialised(cls):
    s = _slave(cls)
    s.setup_experiment(0.0, None, None)
    s.exit_initialization_mode()
    return s


def test_every_facade_with_a_core_registers_declared_parameters():
    missing = NO_CORE - set(FACADES)
    assert not missing, f"not facades (renamed?): {sorted(missing)}"
    declared = {name for name, cls in FACADES.items() if _slave(cls)._exposed}
    assert declared | NO_CORE == set(FACADES), sorted(set(FACADES) - declared - NO_CORE)
    for name in NO_CORE:
        assert _initialised(FACADES[name]).model is None, name
    assert len(declared) >= 30, sorted(declared)          # 30 today


@pytest.mark.parametrize("name", sorted(set(FACADES) - NO_CORE))
def test_the_core_an_fmu_builds_takes_keywords_only(name):
    """The FMU builds its core from its declared parameters, and that core refuses positional arguments."""
    s = _initialised(FACADES[name])
    core = type(s.model)
    assert issubclass(core, Core) and core.params, core
    assert core in s._exposed, (core, list(s._exposed))
    for p in core.params.values():
        assert isinstance(p, Param)
        one = p.default[0] if p.vector else p.default
        with pytest.raises(TypeError):
            core(one)                                     # e.g. LNT(4): refused, not taken as m
    # built by keyword from the FMU's values: the core holds them
    for core_name, fmu_name in s._exposed[core].items():
        got, want = getattr(s.model, core_name, None), getattr(s, fmu_name)
        if core.params[core_name].vector:
            continue                                      # cores may trim or slice vectors
        assert got == want, (core_name, got, want)


@pytest.mark.parametrize("name", sorted(set(FACADES) - NO_CORE))
def test_the_signature_of_every_core_an_fmu_builds_is_keyword_only(name):
    """Its signature (what help() shows) has no positional argument: one is refused."""
    core = type(_initialised(FACADES[name]).model)
    sig = inspect.signature(core)
    positional = [p.name for p in sig.parameters.values()
                  if p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD, p.VAR_POSITIONAL)]
    assert not positional, (core.__name__, positional)
    with pytest.raises(TypeError):
        sig.bind(1)


def _md_variables(project_build, name):
    md = fmpy.read_model_description(str(project_build.fmus[name]))
    return {v.name: v for v in md.modelVariables}


@pytest.mark.parametrize("name", sorted(set(FACADES) - NO_CORE))
def test_modeldescription_defaults_units_ranges_are_the_core_declarations(project_build, name):
    s = _slave(FACADES[name])
    mv = _md_variables(project_build, name)
    specs = {p.name: p for p in s._specs}
    checked = 0
    for core, exposed in s._exposed.items():
        for core_name, fmu_name in exposed.items():
            p = core.params[core_name]
            elements = ([(f"{fmu_name}[{i + 1}]", d, f"{p.description} (element {i + 1})")
                         for i, d in enumerate(p.default)] if p.vector else [(fmu_name, p.default, p.description)])
            for var, default, description in elements:
                v = mv[var]
                assert v.causality == "parameter", var
                assert v.type == p.kind, (var, v.type, p.kind)
                start = {"Real": float, "Integer": int, "Boolean": lambda t: t in ("true", "1", True),
                         "String": str}[p.kind](v.start)
                assert start == default, (var, v.start, default)
                assert (v.unit if p.kind == "Real" else None) == p.unit, (var, v.unit, p.unit)
                assert v.description == description, (var, v.description, description)
                spec = specs[var]
                assert (spec.low, spec.high, spec.low_open, spec.high_open, spec.choices) == (
                    p.low, p.high, p.low_open, p.high_open, p.choices), var
                checked += 1
    assert checked >= 1


def test_a_value_outside_the_declared_range_is_refused_by_the_core_and_by_the_fmu():
    from aicosim.controllers.lnt import LNT

    with pytest.raises(ValueError, match=r"LNT: invalid parameter beta_E = 1.0: must be in \(0, 1\)"):
        LNT(beta_E=1.0)
    s = _slave(FACADES["LNTController"])
    s.beta_E = 1.0
    assert s._parameter_problems() == ["invalid parameter beta_E = 1.0: must be in (0, 1)"]
    with pytest.raises(TypeError, match="unexpected keyword"):
        LNT(beta=1.0)


def _bindings(loop):
    """(where, component, FMU name, variable, value) of every parameter value of a loop and its variants."""
    fmus = [ROOT / "fmus"]
    with load_system(loop, fmu_dirs=fmus) as system:
        variants = list(system.variants)
    out = []
    for variant in [None] + variants:
        with load_system(loop, fmu_dirs=fmus) as system:
            if variant is not None:
                apply_variant(system, variant)
            for c in system.components:
                for var, (value, origin) in c.values.items():
                    out.append((f"{loop.name}{'' if variant is None else '@' + variant}", c.name,
                                c.model_name, var, value))
    return out


def test_every_loop_parameter_value_lies_in_its_declared_range(project_build):
    problems, checked = [], 0
    specs = {}
    for loop in loop_dirs(ROOT / "ssp"):
        for where, comp, model, var, value in _bindings(loop):
            if model not in specs:
                specs[model] = {p.name: p for p in _slave(FACADES[model])._specs}
            spec = specs[model][var]
            why = spec.problem(value)
            checked += 1
            if why is not None:
                problems.append(f"{where}: {comp}.{var} = {value!r} {why}")
    assert not problems, "\n".join(problems)
    assert checked >= 1400, checked          # 1454 values in the 29 loops and their variants today


def test_declarations_are_checked_and_values_converted_to_their_kind():
    with pytest.raises(ValueError, match=r"Param default 0 must be in \[1, inf\)"):
        class Bad(Core):                                  # noqa: F841 - a default outside its own range
            k = Param(0, "1", "gain", low=1)

    class C(Core):
        n = Param(2, "1", "count", low=1)
        v = Param((1.0, 2.0), "1", "vector", low=0.0)

        def __init__(self, **values):
            super().__init__(**values)

    c = C(n=3.0, v=[3, 4])
    assert type(c.n) is int and c.n == 3 and c.v.dtype == float and list(c.v) == [3.0, 4.0]
    c.v[0] = 9.0
    assert list(C().v) == [1.0, 2.0]                      # each core gets its own copy of a vector default
    with pytest.raises(TypeError, match="must be an integer"):
        C(n=2.5)
    with pytest.raises(ValueError, match=r"C: invalid parameter v = .*must be in \[0, inf\)"):
        C(v=[1.0, -1.0])
    assert list(C.params) == ["n", "v"] and str(inspect.signature(C)) == "(*, n=2, v=(1.0, 2.0))"
