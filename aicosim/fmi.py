"""One FMU instance seen by the master: life cycle, typed set/get, log messages, raw calls.

fmpy's :class:`~fmpy.fmi2.FMU2Slave` loads the binary and wraps the FMI
functions; its convenience methods allocate ctypes arrays on every call and
raise on a bad status.  The master uses them for the life cycle (instantiate,
initialise, terminate), where clarity matters more than microseconds, and
takes the raw ctypes functions (``_functions[...]``) for the hot loop, where
it passes pre-allocated arrays and checks the returned status itself.

Every FMU is instantiated with logging on.  Its log messages go to the
``aicosim.fmu`` Python logger and are kept per instance, so that an error can
quote what the FMU said.
"""
from __future__ import annotations

import ast
import ctypes
import logging
import re
from ctypes import c_double, c_int, c_uint
from pathlib import Path

from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE)

from aicosim.errors import UserError
from aicosim.loading import ComponentSpec
from aicosim.safety import Budget, extract

log = logging.getLogger("aicosim.fmu")
STATUS = {0: "ok", 1: "warning", 2: "discard", 3: "error", 4: "fatal", 5: "pending"}
# Warnings are shown as they come.  Errors are logged at DEBUG only: a failing call
# quotes them in its own error message (FMUCallFailed), so they are not shown twice.
_LEVEL = {0: logging.DEBUG, 1: logging.WARNING, 2: logging.DEBUG, 3: logging.DEBUG, 4: logging.DEBUG}


# pythonfmu 0.7 turns a Python exception escaping a callback into this fatal log message.  It
# fetches the exception only after running more Python code (draining its log queue), so the
# text is usually lost ("unknown error"); at fmi2Instantiate (the FMU's code raised at import)
# it is the exception's repr.
_PYTHONFMU_FATAL = re.compile(r"Fatal py exception encountered: \[(?P<where>[^\]]*)\][^\n]*\n?(?P<what>.*)\Z", re.S)


_CALLBACK = {"ctor": "fmi2Instantiate (loading the FMU's Python code)",
             "initialize": "fmi2Instantiate (creating the model object)"}


def _exception_text(what: str) -> str:
    """``ValueError('a b')`` -> ``ValueError: a b`` (the repr pythonfmu logs), else unchanged."""
    m = re.fullmatch(r"(?P<name>[A-Za-z_][\w.]*)\((?P<args>.*)\)", what, re.S)
    if m:
        try:
            args = ast.literal_eval(f"({m['args']},)") if m["args"] else ()
        except (ValueError, SyntaxError):
            return what
        if len(args) == 1 and isinstance(args[0], str):
            return f"{m['name']}: {args[0]}"
        if not args:
            return m["name"]
    return what


def clean_messages(said: list[str]) -> list[str]:
    """The FMU's error messages without pythonfmu's generic fatal-exception lines.

    Such a line is kept (as ``Python exception in <call>: <Type>: <text>``) only when it carries
    the exception's text and nothing the FMU logged before says it already; when the FMU said
    nothing else and the text was lost, one line says so.
    """
    out: list[str] = []
    generic: list[tuple[str, str]] = []
    for s in said:
        m = _PYTHONFMU_FATAL.match(s.strip())
        if m is None:
            out.append(s.rstrip())
        else:
            generic.append((m["where"], m["what"].strip()))
    for where, what in generic:
        if what and what != "unknown error":
            text = _exception_text(what)
            if not any(text.partition(": ")[2] in o for o in out if text.partition(": ")[2]):
                out.append(f"Python exception in {_CALLBACK.get(where, where)}: {text}")
        elif not out:
            out.append(f"the FMU's Python code raised an exception in {_CALLBACK.get(where, where)} "
                       "(pythonfmu did not pass on its text)")
    return out


class FMUCallFailed(Exception):
    """An FMI call returned a status worse than warning."""

    def __init__(self, instance: "Instance", function: str, status: int):
        self.instance, self.function, self.status = instance, function, status
        said = clean_messages(instance.recent_errors())
        text = f"{function} returned {STATUS.get(status, status)}"
        if said:
            text += "; the FMU said:\n" + "\n".join("  " + s for s in said)
        super().__init__(text)


def _unfold(text: str, folder: str, fmu_name: str) -> str:
    return text.replace(str(folder).rstrip("/") + "/", f"<{fmu_name}>/") if folder else text


class InstantiationFailed(Exception):
    """fmi2Instantiate returned NULL; the message quotes what the FMU logged."""


class LogSink:
    """Collects FMU log messages for all instances of one execution."""

    def __init__(self) -> None:
        self.messages: list[tuple[str, int, str, str]] = []
        self._lib = ctypes.CDLL(None)
        self.callbacks = fmi2CallbackFunctions()
        self.callbacks.logger = fmi2CallbackLoggerTYPE(self._logger)
        self.callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(self._calloc)
        self.callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(self._free)
        self._lib.calloc.restype = ctypes.c_void_p
        self._lib.calloc.argtypes = [ctypes.c_size_t, ctypes.c_size_t]
        self._lib.free.argtypes = [ctypes.c_void_p]

    def _calloc(self, n, size):
        return self._lib.calloc(n, size)

    def _free(self, ptr):
        self._lib.free(ptr)

    def _logger(self, env, instance, status, category, message):
        name = instance.decode(errors="replace") if instance else "?"
        text = message.decode(errors="replace") if message else ""
        cat = category.decode(errors="replace") if category else ""
        if text.startswith(f"[{name}] "):   # our facades name the instance for other hosts; we do below
            text = text[len(name) + 3:]
        self.messages.append((name, status, cat, text))
        log.log(_LEVEL.get(status, logging.ERROR), "%s: %s", name, text)

    def for_instance(self, name: str, min_status: int = 1) -> list[str]:
        return [t for (n, s, _c, t) in self.messages if n == name and s >= min_status]


class Instance:
    """An instantiated FMU component of the system."""

    def __init__(self, spec: ComponentSpec, unzip_root: Path, sink: LogSink, unzipped: dict,
                 budget: Budget | None = None):
        self.spec = spec
        self.name = spec.name
        self.sink = sink
        key = str(spec.fmu)
        if key not in unzipped:
            # bounded, checked extraction (aicosim.safety) into a plain-named folder: the path reaches
            # the FMU as its resource location, and pythonfmu 0.7 crashes on non-ASCII paths
            unzipped[key] = str(extract(spec.fmu, unzip_root / f"fmu{len(unzipped)}", f"FMU {spec.source}",
                                        budget or Budget()))
        md = spec.md
        from fmpy import platform, sharedLibraryExtension

        lib = Path(unzipped[key]) / "binaries" / platform / (md.coSimulation.modelIdentifier + sharedLibraryExtension)
        if not lib.is_file() or lib.is_symlink():
            raise UserError(f"FMU {spec.source} has no library binaries/{platform}/{lib.name}")
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipped[key],
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName=spec.name)
        self.unzip_dir = unzipped[key]
        try:
            self.fmu.instantiate(visible=False, callbacks=sink.callbacks, loggingOn=True)
        except Exception as e:  # noqa: BLE001 - fmpy raises a plain Exception without the FMU's words
            said = clean_messages(self.recent_errors())
            if not said:
                raise
            raise InstantiationFailed("fmi2Instantiate failed; the FMU said:\n"
                                      + "\n".join("  " + s for s in said)) from e
        self.component = self.fmu.component
        self.alive = True
        # After fmi2Fatal an instance must not be called again (FMI 2.0, 2.1.3).  With
        # pythonfmu 0.7 this is not only a rule: its exception path has already released
        # the Python objects, and fmi2FreeInstance releases them a second time (our own
        # FMUs pay for that, see AicoSlave._before_raising; third-party ones may not).
        # A fatal instance is abandoned, not freed.
        self.fatal = False
        f = self.fmu._functions
        self.raw_set_real = f["fmi2SetReal"]
        self.raw_get_real = f["fmi2GetReal"]
        self.raw_do_step = f["fmi2DoStep"]

    def recent_errors(self) -> list[str]:
        """The FMU's last error messages, with its temporary unpack folder shown as ``<X.fmu>``."""
        return [_unfold(s, self.unzip_dir, self.spec.fmu.name) for s in self.sink.for_instance(self.name, 2)[-5:]]

    def call(self, function: str, *args):
        """Call a life-cycle function through fmpy; FMUCallFailed on a bad status."""
        try:
            return getattr(self.fmu, function)(*args)
        except FMICallException as e:
            status = getattr(e, "status", 3)
            if status >= 4:
                self.fatal = True
            raise FMUCallFailed(self, getattr(e, "function", function), status) from None

    def set_values(self, values: dict) -> None:
        """Set typed values {name: python value} with one call per type."""
        by_type: dict[str, tuple[list, list]] = {}
        for name, value in values.items():
            var = self.spec.variables[name]
            vrs, vals = by_type.setdefault(var.type, ([], []))
            vrs.append(var.valueReference)
            vals.append(value)
        for typ, (vrs, vals) in by_type.items():
            if typ == "Real":
                self.call("setReal", vrs, vals)
            elif typ in ("Integer", "Enumeration"):
                self.call("setInteger", vrs, vals)
            elif typ == "Boolean":
                self.call("setBoolean", vrs, vals)
            else:
                self.call("setString", vrs, vals)

    def get_state(self):
        return self.call("getFMUstate")

    def set_state(self, state) -> None:
        self.call("setFMUstate", state)

    def free_state(self, state) -> None:
        self.call("freeFMUstate", state)

    def terminate(self) -> None:
        if not self.alive:
            return
        self.alive = False
        if self.fatal:
            return
        try:
            self.fmu.terminate()
        except Exception:  # noqa: BLE001 - best effort after a failure
            pass
        try:
            self.fmu.freeInstance()
        except Exception:  # noqa: BLE001
            pass


def exit_process(code: int = 0) -> None:
    """Flush and leave with ``os._exit``: for scripts that loaded FMUs (see ``docs/using-the-fmus.md``).

    pythonfmu 0.7's FMU libraries destroy their interpreter state twice in the C
    exit handlers of a normal exit, which sometimes ends a finished process with
    glibc's "corrupted double-linked list"; ``os._exit`` runs none of them.
    """
    import os
    import sys

    sys.stdout.flush()
    sys.stderr.flush()
    logging.shutdown()
    os._exit(code)


def vr_array(vrs: list[int]):
    return (c_uint * len(vrs))(*vrs)


__all__ = ["Instance", "LogSink", "FMUCallFailed", "InstantiationFailed", "clean_messages", "vr_array", "exit_process",
           "c_double", "c_int"]
