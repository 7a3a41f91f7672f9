"""The loop FMU: our master inside one co-simulation FMU (what ``aicosim export LOOP`` makes).

:func:`aicosim.exporting.export_loop` packs a loop into one pythonfmu FMU whose
``resources/`` hold

* ``loop/``: the loop as a folder (its ``SystemStructure.ssd``, parameter files
  and every inner FMU under the path its component's ``source`` names);
* ``aicosim_loop.json``: what the FMU exposes (parameters, outputs with units
  and descriptions, the DefaultExperiment, the algorithm and clock);
* the master's code, a copy of the modules of :mod:`aicosim` that this module
  imports, under a package of its own name (``aicomaster_<hash of the code>``),
  so that the FMU never runs an ``aicosim`` installed in the host, nor the
  copies of ``aicosim.core``/``aicosim.facade`` that the inner FMUs bundle;
  two loop FMUs with the same code share one copy in a process.

:class:`LoopSlave` is that FMU's facade.  When initialisation ends (and, as for
every aicosim FMU, when an importer reads an output in initialisation mode) it
loads ``loop/`` with the bundled loader, gives every component the values of
the loop FMU's parameters (named ``component.parameter`` like the container
export's) and instantiates and initialises the inner FMUs with the bundled
:class:`~aicosim.stepping.Execution` (fmpy loads them; each instance unpacks
them into a private temporary folder of its own, :mod:`aicosim.safety`, removed
at ``fmi2Terminate`` or when the instance is freed).  ``fmi2DoStep(t, H)`` then
advances that execution ``H / h`` base steps: the loop's Gauss-Seidel order with
latched state outputs, multi-rate by step multiples, the integer-nanosecond
clock, exactly as ``aicosim run LOOP`` (the README's "Semantics of the
master"), so that every output equals that run's column bit for bit.

The loop FMU has no inputs; its outputs are the inner outputs at the end of the
step (``depends=()``: truthful, nothing feeds through).  ``H`` must be a whole
multiple of the loop's base step ``h``, and ``t`` the time the execution has
reached; anything else fails the step with an FMI error naming both.
FMU state (``canGetAndSetFMUstate``, ``canSerializeFMUstate``): ``fmi2GetFMUstate``
saves every inner FMU's state (their own ``fmi2GetFMUstate``), the bus and the
tick (:meth:`Execution.save`), and ``fmi2SetFMUstate`` restores them, so an
importer can roll the whole loop back; the inner states are freed with the
loop FMU's state.  Serialising it serialises every inner state
(``fmi2SerializeFMUstate``), so it needs inner FMUs that can (every aicosim FMU
can), and a serialised state is restored into the same instance (the inner
FMUs are the same).
"""
from __future__ import annotations

import json
import os
import uuid
import weakref

from pythonfmu.enums import Fmi2Status

from aicosim.core import ModelError
from aicosim.facade import AicoSlave

MANIFEST = "aicosim_loop.json"
LOOP_FOLDER = "loop"
#: base steps of an execution whose importer gives no stop time: 2**40 (35 years at 1 ms), fewer
#: where the integer-nanosecond clock would not hold them (2**62 ns: 146 years)
OPEN_ENDED = 2**40
#: the executions of the live loop FMU instances, by token (serialised states name theirs)
_RUNS: "weakref.WeakValueDictionary[str, object]" = weakref.WeakValueDictionary()


class _Saved:
    """An FMU state of the loop FMU: the execution's snapshot, whose inner states are freed with it."""

    def __init__(self, slave: "LoopSlave", snap):
        self.ex, self.snap, self.calls = slave._ex, snap, slave._calls

    def __del__(self):
        try:
            if self.ex is not None and self.ex.instances:
                self.ex.free(self.snap)
        except Exception:  # noqa: BLE001 - freeing during shutdown
            pass


class LoopSlave(AicoSlave):
    """A whole loop as one FMU, run by the bundled master (see the module docstring)."""

    abstract = True

    def define(self) -> None:
        with open(os.path.join(self.resources, MANIFEST), encoding="utf-8") as f:
            self._loop = loop = json.load(f)
        self._ex = self._system = self._values = self._bus = self._stop = None
        self._initialising = False
        self._index: dict[str, int] = {}
        self._said = 0
        type(self).description = loop["description"]     # pythonfmu writes the class attribute
        for p in loop["parameters"]:
            self.parameter(p["name"], p["start"], p["unit"], p["description"], kind=p["kind"])
        for o in loop["outputs"]:
            self.output(o["name"], o["unit"], o["description"], depends=(),
                        compute=lambda n=o["name"]: self._read(n))
        from pythonfmu.default_experiment import DefaultExperiment

        self.default_experiment = DefaultExperiment(start_time=loop["start"], stop_time=loop["stop"],
                                                    step_size=loop["step"])

    # ----------------------------------------------------------- the execution
    def _read(self, name: str) -> float:
        return float(self._bus[self._index[name]]) if self._bus is not None else 0.0

    def _parameter_values(self) -> tuple:
        return tuple(getattr(self, p["name"]) for p in self._loop["parameters"])

    def setup_experiment(self, start_time: float, stop_time, tolerance):
        super().setup_experiment(start_time, stop_time, tolerance)
        self._stop = stop_time

    def enter_initialization_mode(self):
        self._initialising = True

    def setup(self) -> None:
        if not self._initialising:
            return              # before fmi2EnterInitializationMode (pythonfmu reads start values at build)
        values = self._parameter_values()
        if self._ex is not None and values == self._values:
            return
        self._close()
        from aicosim.errors import AicoError

        try:
            self._open(values)
        except AicoError as e:          # a bad parameter value, an inner FMU that fails: its message only
            raise ModelError(str(e)) from None

    def _open(self, values: tuple) -> None:
        from aicosim.loading import load_system
        from aicosim.stepping import Execution

        loop = self._loop
        system = load_system(os.path.join(self.resources, LOOP_FOLDER))
        try:
            for p, value in zip(loop["parameters"], values):
                system.component(p["component"]).values[p["variable"]] = (value, "loop FMU parameter")
            h, start = loop["step"], self._time
            stop = self._stop
            ticks = (min(OPEN_ENDED, 2**62 // max(1, round(h * 1e9))) if stop is None
                     else round((stop - start) / h))
            ex = Execution(system, algorithm=loop["algorithm"], clock=loop["clock"], start_time=start,
                           stop_time=start + max(1, ticks) * h, step_size=h, record_every=max(1, ticks))
            try:
                ex.initialize()
            except BaseException:
                ex.close()
                raise
        except BaseException:
            system.close()
            raise
        self._system, self._ex, self._values = system, ex, values
        ex.loop_token = uuid.uuid4().hex
        _RUNS[ex.loop_token] = ex
        self._bus = ex.bus_np
        self._index = {o["name"]: ex.index[(o["component"], o["variable"])] for o in loop["outputs"]}
        self._said = 0
        self._relay()

    def _relay(self) -> None:
        """Pass the inner FMUs' new log messages on as this FMU's (warnings and errors)."""
        said = self._ex.sink.messages
        for name, status, category, text in said[self._said:]:
            if status >= 1:
                self.log(f"[{self.instance_name}] {name}: {text}", Fmi2Status(min(status, 3)))
        self._said = len(said)

    def _close(self) -> None:
        ex, system = self._ex, self._system
        self._ex = self._system = self._values = self._bus = None
        if ex is not None:
            ex.close()
        if system is not None:
            system.close()

    def step(self, t: float, h: float) -> None:
        ex = self._ex
        base = ex.h
        m = round(h / base)
        if m < 1 or abs(h - m * base) > 1e-9 * base:
            raise ModelError(f"communication step {h!r} s is not a whole multiple of the loop's base step "
                             f"{base!r} s (the loop FMU steps its inner FMUs at the base step)")
        now = ex.time_of(ex.tick)
        if abs(t - now) > 1e-6 * base:
            raise ModelError(f"doStep at t = {t!r} s, but the loop is at t = {now!r} s (tick {ex.tick}); "
                             "the loop FMU advances from where it is")
        if ex.tick + m > ex.n_steps:
            raise ModelError(f"a step of {h!r} s from t = {t!r} s goes past the stop time {ex.stop!r} s "
                             "given to fmi2SetupExperiment")
        from aicosim.errors import AicoError

        try:
            ex.advance(m)
        except AicoError as e:
            raise ModelError(str(e)) from None
        finally:
            self._relay()

    def terminate(self) -> None:
        self._close()

    def __del__(self):
        try:
            self._close()
        except Exception:  # noqa: BLE001 - the interpreter may be shutting down
            pass

    # -------------------------------------------------------------- FMU state
    def _get_fmu_state(self) -> _Saved:
        if self._ex is None:
            raise RuntimeError("the loop FMU has no state before initialisation ends")
        return _Saved(self, self._ex.save())

    def _set_fmu_state(self, state: _Saved) -> None:
        if state.ex is not self._ex:
            raise RuntimeError("this FMU state belongs to another run of the loop FMU")
        self._ex.restore(state.snap)
        self._calls = state.calls

    def to_xml(self, model_options: dict = dict()):  # noqa: B006 - pythonfmu signature
        """The capability flags say what every inner FMU can (a third-party FMU may not save its state)."""
        root = super().to_xml(model_options)
        cs = root.find("CoSimulation")
        cs.set("canGetAndSetFMUstate", "true" if self._loop["can_get_set"] else "false")
        cs.set("canSerializeFMUstate", "true" if self._loop["can_serialize"] else "false")
        return root

    # pythonfmu calls these two on the class: the execution is found by the token in the bytes
    @staticmethod
    def _fmu_state_to_bytes(state: _Saved) -> bytes:
        """Each inner FMU's serialised state (``fmi2SerializeFMUstate``), the bus, tick and counters."""
        import pickle

        snap = state.snap
        inner = {n: inst.fmu.serializeFMUstate(snap.states[n]) for n, inst in state.ex.instances.items()}
        return pickle.dumps({"run": state.ex.loop_token, "inner": inner, "tick": snap.tick, "bus": snap.bus,
                             "rows": snap.rows, "calls": state.calls}, protocol=pickle.HIGHEST_PROTOCOL)

    @staticmethod
    def _fmu_state_from_bytes(data: bytes) -> _Saved:
        import pickle

        from aicosim.stepping import Snapshot

        d = pickle.loads(data)
        ex = _RUNS.get(d.get("run"))
        if ex is None or not ex.instances:
            raise RuntimeError("this serialised state belongs to a run of the loop FMU that is no longer "
                               "instantiated (a loop FMU restores its serialised states into the same instance)")
        states = {n: inst.fmu.deSerializeFMUstate(d["inner"][n]) for n, inst in ex.instances.items()}
        saved = _Saved.__new__(_Saved)
        saved.ex, saved.snap, saved.calls = ex, Snapshot(d["tick"], states, d["bus"], d["rows"]), d["calls"]
        return saved

