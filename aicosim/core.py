"""FMI-free helpers shared by the algorithm cores in ``controllers/`` and ``plants/``.

This module is bundled into every FMU that needs it, so it imports nothing but
numpy and the standard library.  Cores are plain Python classes with explicit
state and a ``step`` method; they never talk to FMI.  What they need from a
host is a way to report trouble:

* :class:`ModelError` is raised when a core cannot continue (finite escape
  time of a plant, a singular system, ...).  A facade turns it into an FMI
  error whose log message is the exception text.
* :class:`Core` gives a core a list of pending warnings (``warn``,
  ``warn_once``).  A facade drains that list into FMU log messages after each
  step, so a guarded numerical operation (an ``atanh`` argument clipped into
  (-1, 1), a vanishing divisor replaced) is reported instead of silently
  producing a NaN.  The list is plain data, so ``copy.deepcopy`` of a core
  (used for FMU state save/restore) stays cheap and self-contained.
* :class:`Param` declares one parameter of a core, once: its default, unit,
  description and allowed values.  A core lists them as class attributes;
  :class:`Core` collects them (``Core.params``, in declaration order), makes
  the constructor keyword-only (``LNT(beta_C=2.8)``; ``LNT(4, 4)`` is a
  ``TypeError``, so two swapped numbers cannot pass silently), fills in the
  defaults, converts each value to its kind, checks it against its range and
  sets it as an instance attribute.  A facade registers its FMU parameters
  from these declarations (``AicoSlave.parameters_of``) and builds the core
  by keyword (``AicoSlave.make_core``), so the modelDescription's start
  values, units, descriptions and ranges are the core's.
"""
from __future__ import annotations

import inspect
import math

import numpy as np

__all__ = ["ModelError", "Core", "Param", "Limits", "per_channel", "rk4_substeps", "MODEL_DIVERGED"]

#: The words every warning of an internal model leaving its divergence bound starts with
#: (:meth:`Core.model_diverged`).
MODEL_DIVERGED = "internal model diverging"


class ModelError(RuntimeError):
    """A core cannot continue; the message says why, in user terms."""


class Limits:
    """Allowed values of one parameter: a range (closed or open at either end) or ``choices``.

    ``kind`` is the FMI type name ("Real", "Integer", "Boolean", "String").  A
    Real must also be finite.  Used by :class:`Param` (checked when a core is
    built) and by the FMU facades (checked when initialisation ends).
    """

    def __init__(self, kind: str, low=None, high=None, low_open: bool = False, high_open: bool = False,
                 choices: dict | None = None):
        self.kind = kind
        self.low, self.high = low, high
        self.low_open, self.high_open = low_open, high_open
        self.choices = choices

    def limits(self) -> dict:
        """The keyword arguments that give these limits (for ``AicoSlave.parameter``)."""
        return {"low": self.low, "high": self.high, "low_open": self.low_open, "high_open": self.high_open,
                "choices": self.choices}

    def allowed(self) -> str:
        if self.choices is not None:
            return "one of " + ", ".join(f"{k} ({v})" for k, v in self.choices.items())
        if self.kind == "Boolean":
            return "true or false"
        lo = "-inf" if self.low is None else f"{self.low:g}"
        hi = "inf" if self.high is None else f"{self.high:g}"
        left = "(" if (self.low is None or self.low_open) else "["
        right = ")" if (self.high is None or self.high_open) else "]"
        return f"{left}{lo}, {hi}{right}"

    def problem(self, value) -> str | None:
        """Return a description of what is wrong with ``value``, or None."""
        if self.kind == "Boolean" or self.kind == "String":
            return None
        if self.kind == "Real" and not math.isfinite(value):
            return f"must be finite, allowed {self.allowed()}"
        if self.choices is not None:
            return None if value in self.choices else f"must be {self.allowed()}"
        if self.low is not None and (value < self.low or (self.low_open and value == self.low)):
            return f"must be in {self.allowed()}"
        if self.high is not None and (value > self.high or (self.high_open and value == self.high)):
            return f"must be in {self.allowed()}"
        return None


def _kind_of(default) -> str:
    if isinstance(default, bool):
        return "Boolean"
    if isinstance(default, int):
        return "Integer"
    if isinstance(default, str):
        return "String"
    return "Real"


class Param(Limits):
    """The one declaration of a core parameter: default, unit, description, allowed values.

    ``Param(default, unit, description, low=, high=, low_open=, high_open=, choices=)``
    as a class attribute of a :class:`Core` subclass; the attribute's name is
    the parameter's name.  The kind follows ``default`` (bool, int, str, else
    Real); a tuple default declares a Real vector (any length; the limits apply
    to every element, and an FMU registers ``name[1]..name[len(default)]``).
    ``unit`` is an FMI unit name of ``aicosim.facade.BASE_UNITS`` (None for
    Boolean and String).
    """

    def __init__(self, default, unit: str | None = "1", description: str = "", *, low=None, high=None,
                 low_open: bool = False, high_open: bool = False, choices: dict | None = None):
        self.vector = isinstance(default, tuple)
        kind = "Real" if self.vector else _kind_of(default)
        super().__init__(kind, low, high, low_open, high_open, choices)
        if self.vector:
            default = tuple(float(v) for v in default)
        elif kind == "Real":
            default = float(default)
        self.default = default
        self.unit = unit if kind == "Real" else None
        self.description = description
        self.name = ""
        for v in (default if self.vector else (default,)):
            why = self.problem(v)
            if why is not None:
                raise ValueError(f"Param default {v!r} {why}")

    def __set_name__(self, owner, name: str) -> None:
        self.name = name

    def __repr__(self) -> str:
        return f"Param({self.default!r}, {self.unit!r}, {self.description!r}, allowed {self.allowed()})"

    def convert(self, value):
        """``value`` as this parameter's kind (a new float array for a vector)."""
        if self.vector:
            return np.array(value, dtype=float).reshape(-1)
        if self.kind == "Real":
            return float(value)
        if self.kind == "Integer":
            if isinstance(value, (bool, np.bool_)) or int(value) != value:
                raise TypeError(f"{self.name} = {value!r} must be an integer")
            return int(value)
        if self.kind == "Boolean":
            return bool(value)
        return str(value)


class Core:
    """Base class of algorithm cores: declared parameters and warning bookkeeping.

    Parameters: a subclass declares each as a class attribute ``name =
    Param(...)``; ``Core.__init__(self, **values)`` (called first by the
    subclass's ``__init__(self, **values)``) takes keyword arguments only,
    fills in the defaults, converts and range-checks every value (a
    ``ValueError`` naming the core, the parameter, the value and the allowed
    range) and sets ``self.<name>``.  ``params`` maps the names to their
    :class:`Param` in declaration order (a base class's first).

    ``warn_once(key, text)`` reports the first occurrence of a condition and
    counts the rest, so a guard that fires every sample does not flood the log;
    ``counts`` keeps the totals (a facade reports them at termination).  ``text``
    may be a function of no arguments that returns the message: it is then
    formatted only for the first occurrence (a diverged model trips its guards
    every sample, and formatting numbers costs more than the control law).
    """

    params: dict[str, Param] = {}

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        own = {k: v for k, v in cls.__dict__.items() if isinstance(v, Param)}
        cls.params = {**cls.params, **own}
        if cls.params:
            # what inspect.signature and help() show: the constructor's own arguments, then the parameters
            own_args = [a for a in list(inspect.signature(cls.__init__).parameters.values())[1:]
                        if a.kind is not inspect.Parameter.VAR_KEYWORD and a.name not in cls.params]
            cls.__signature__ = inspect.Signature(own_args + [
                inspect.Parameter(k, inspect.Parameter.KEYWORD_ONLY, default=p.default)
                for k, p in cls.params.items()])

    def __init__(self, **values) -> None:
        self.warnings: list[str] = []
        self.counts: dict[str, int] = {}
        params = type(self).params
        unknown = [k for k in values if k not in params]
        if unknown:
            raise TypeError(f"{type(self).__name__}() got unexpected keyword argument(s) {', '.join(unknown)} "
                            f"(its parameters: {', '.join(params) or 'none'})")
        for name, p in params.items():
            value = p.convert(values[name]) if name in values else (
                np.array(p.default) if p.vector else p.default)
            for v in (value if p.vector else (value,)):
                why = p.problem(v)
                if why is not None:
                    raise ValueError(f"{type(self).__name__}: invalid parameter {name} = {value!r}: {why}")
            setattr(self, name, value)

    def warn(self, text: str) -> None:
        self.warnings.append(text)

    def warn_once(self, key: str, text) -> None:
        n = self.counts.get(key, 0)
        self.counts[key] = n + 1
        if n == 0:
            if callable(text):
                text = text()
            self.warnings.append(text + " (reported once; further occurrences are counted)")

    def model_diverged(self, variable: str, value, bound: str, limit: float, what: str = "") -> None:
        """Report once that an internal model or identifier state left its bound ``|variable| <= bound``.

        Called by a core only after its own cheap check (``if not abs(x) <= self.bound``, which is
        also true for NaN) tripped, so the check costs one compare per step.  The warning starts
        with :data:`MODEL_DIVERGED` (``aicosim.jacobi`` counts a run with it as diverging); the
        facade adds the instance and the time.  The count under ``"diverged <variable>"`` (the
        "already warned" flag, state of the core) is reported at termination.  ``what`` says in
        words what ``variable`` is.
        """
        named = f"{variable} ({what})" if what else variable
        self.warn_once(f"diverged {variable}",
                       lambda: f"{MODEL_DIVERGED}: {named} = {float(value):.6g} left the bound |{variable}| <= "
                               f"{bound} = {limit:g}; its outputs are no longer a model of the plant")


def per_channel(values, p: int, name: str = "values") -> np.ndarray:
    """The first ``p`` elements of a per-channel parameter vector, as a new float array.

    A core with ``p`` channels declares such a parameter with a default of the largest number of
    channels it allows (``Param((1.0,) * 4, ...)``: an FMU registers ``name[1]..name[4]`` and
    ignores the channels above ``p``); a single value stands for every channel.
    """
    v = np.asarray(values, dtype=float).reshape(-1)
    if v.size == 1:
        return np.full(p, v[0])
    if v.size < p:
        raise ValueError(f"{name}: {v.size} values for {p} channels")
    return v[:p].copy()


def rk4_substeps(f, x: np.ndarray, u, h: float, n: int) -> np.ndarray:
    """Integrate ``dx/dt = f(x, u)`` over ``h`` with ``n`` classical RK4 substeps.

    The input ``u`` is held constant over the interval (zero-order hold), which
    is what a co-simulation master gives a continuous plant between
    communication points.  Returns the new state (a new array).
    """
    dt = h / n
    half = 0.5 * dt
    for _ in range(n):
        k1 = f(x, u)
        k2 = f(x + half * k1, u)
        k3 = f(x + half * k2, u)
        k4 = f(x + dt * k3, u)
        x = x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
    return x
