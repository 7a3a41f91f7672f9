"""Stepping: the execution of a loaded system (owns the instances, the value bus and the run).

The master has four parts (libcosim separates the same ones):

* the **execution** (:class:`Execution`, here): instantiates the FMUs, lays out the value bus,
  initialises, runs the algorithm chunk by chunk between which it checks the recorded values,
  paces to the wall clock and polls for a stop request, saves and restores (rollback), and
  reports failures by component, variable and time;
* the **clock** (:class:`aicosim.clock.Clock`): time as a function of an integer tick, the step
  multiples of the components and the grid arithmetic (three ways of counting time:
  ``nanoseconds``, ``float``, ``accumulate``);
* the **algorithm** (:mod:`aicosim.algorithms`: :class:`~aicosim.algorithms.GaussSeidel`,
  :class:`~aicosim.algorithms.Jacobi`): who steps when and when values move along connections;
* the **observers** (:mod:`aicosim.observing`): the :class:`~aicosim.observing.Recorder` keeps
  the bus as it is after every macro step and finds NaN/Inf, a :class:`~aicosim.observing.CsvStream`
  writes the rows as they come.

:func:`run` is the one entry point that runs a loaded system to its end (streaming, progress,
stop polling and real-time pacing as parameters); :func:`simulate` (load, run, close, raise on
failure) and ``aicosim run`` both use it.

* **Initialisation** (both algorithms): parameters and start values are set
  before ``fmi2EnterInitializationMode``; then, as libcosim does, N rounds
  (N = number of components) of "set connected inputs, get outputs" in
  initialisation mode propagate initial values along feedthrough chains;
  then every component exits initialisation mode, outputs are read and all
  connections transfer once.  The first recorded row (``tick = 0``) holds
  these initial values.
* **Recording**: after every macro step, the row for the new time
  ``t + h``: outputs as read after the step (a feedthrough output is the
  value held over the step just taken), inputs as the values used in that
  step.  This is also what libcosim's time-series observer records.

The bus is one ctypes ``double`` array: each component's connected inputs and its connected or
recorded outputs, contiguous, so that one ``fmi2SetReal`` and one ``fmi2GetReal`` per component
move them (the plans hold the value references and pointers into the bus).
"""
from __future__ import annotations

import ctypes
import math
import os
import shutil
import time as _time
from ctypes import POINTER, c_double
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from aicosim.algorithms import ALGORITHMS, StepFailed, make_algorithm
from aicosim.clock import CLOCKS, Clock
from aicosim.errors import AicoError, SimulationError, UserError
from aicosim.fmi import FMUCallFailed, Instance, LogSink, vr_array
from aicosim.loading import SystemSpec
from aicosim.observing import CHUNK, CsvStream, OutputError, Recorder, match_variables
from aicosim.safety import private_dir

__all__ = ["ALGORITHMS", "CLOCKS", "Execution", "Outcome", "RealTimeReport", "Snapshot", "StopRequested",
           "run", "simulate"]
#: a deliberately low estimate of the CSV text per value ("%.17g" prints 18 to 24 characters for
#: most doubles), so that only runs that surely cannot fit on the disk are refused up front
MIN_CSV_BYTES_PER_VALUE = 8


def available_memory() -> int | None:
    """Bytes of memory available to a new allocation (Linux MemAvailable), or None if unknown."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


class StopRequested(KeyboardInterrupt):
    """``advance(interrupted=...)`` was asked to stop; raised at a step boundary."""


@dataclass
class _Plan:
    """One component as the algorithms see it: its instance, multiple and bus positions."""

    name: str
    inst: Instance
    m: int
    incoming: tuple          # ((dst, src, factor, offset), ...) bus indices, one per connection into it
    connections: tuple       # the ConnectionSpec of each, in the same order
    copies: tuple            # the plain ones of incoming: ((dst, src), ...)
    tcopies: tuple           # the linear transformations: ((dst, src, factor, offset), ...)
    n_in: int
    in_vr: object
    in_ptr: object
    n_out: int
    out_vr: object
    out_ptr: object


@dataclass
class RealTimeReport:
    factor: float
    steps: int = 0
    overruns: int = 0
    max_late: float = 0.0
    wall: float = 0.0

    def __str__(self) -> str:
        return (f"real time x{self.factor:g}: {self.steps} steps in {self.wall:.3f} s wall, "
                f"{self.overruns} overruns (steps finished after their deadline), "
                f"largest lateness {self.max_late * 1e3:.3f} ms")


@dataclass
class Snapshot:
    tick: int
    states: dict
    bus: np.ndarray
    rows: int
    fill: int = 0
    _freed: bool = field(default=False, repr=False)


class Execution:
    """A co-simulation of one system: instantiate, initialise, step, observe, terminate.

    Use as a context manager or call :meth:`close`.  With ``output`` (a CSV
    path) the rows are streamed to a temporary file next to it as they are
    recorded, and :meth:`finish_output` renames it into place (memory stays
    flat; :meth:`result` then holds a decimated copy for plots); without, every
    row is kept in memory.  A run whose rows cannot fit (memory, or free disk
    space for the output, estimated before starting) is refused with a
    :class:`~aicosim.errors.UserError`.
    """

    def __init__(self, system: SystemSpec, *, algorithm: str = "gauss-seidel",
                 start_time: float | None = None, stop_time: float | None = None,
                 step_size: float | None = None, record: list[str] | None = None, slow_outputs: str = "end",
                 clock: str = "nanoseconds", output: str | os.PathLike | None = None,
                 record_every: int = 1):
        if slow_outputs not in ("end", "start"):
            raise UserError(f"slow_outputs must be 'end' or 'start' (got {slow_outputs!r})")
        self.slow_outputs = slow_outputs
        if isinstance(record_every, bool) or not isinstance(record_every, (int, np.integer)) or record_every < 1:
            raise UserError(f"the recording interval must be a whole number of steps >= 1 (got {record_every!r})")
        self.record_every = int(record_every)
        if algorithm not in ALGORITHMS:
            raise UserError(f"unknown algorithm {algorithm!r} (choose {' or '.join(ALGORITHMS)})")
        self.system = system
        start = system.start_time if start_time is None else float(start_time)
        stop = system.stop_time if stop_time is None else stop_time
        step = system.step_size if step_size is None else step_size
        if stop is None:
            raise UserError(f"{system.ssd}: no stop time in the DefaultExperiment; give --stop-time")
        if step is None:
            raise UserError(f"{system.ssd}: no base step size (OSP FixedStepAlgorithm annotation); "
                            "give --step-size")
        self.clock = Clock(system, start, float(stop), float(step), clock)
        self.start, self.stop, self.h = self.clock.start, self.clock.stop, self.clock.h
        self.n_steps, self.multiples = self.clock.n_steps, self.clock.multiples
        self.tick = 0
        self.instances: dict[str, Instance] = {}
        self._tmpdir = private_dir("run")      # removed by close(); a killed run's by the next run
        self._tmp = str(self._tmpdir.path)
        self.sink = LogSink()
        self._initialized = False
        self.real_time: RealTimeReport | None = None
        self.stream: CsvStream | None = None
        try:
            self._layout(record, output)
            unzipped: dict = {}
            budget = system.budget.fork() if system.budget is not None else None
            for c in system.components:
                try:
                    self.instances[c.name] = Instance(c, Path(self._tmp), self.sink, unzipped, budget)
                except Exception as e:  # noqa: BLE001 - fmpy raises plain exceptions
                    raise UserError(f"{system.ssd} line {c.line}: component {c.name!r}: cannot "
                                    f"instantiate FMU {c.source}: {e}") from e
            self._plans = {c.name: self._plan(c) for c in system.components}
            self.algorithm = make_algorithm(algorithm, system, self._plans, self.bus, slow_outputs=slow_outputs)
            self.order = self.algorithm.order
        except BaseException:
            self.close()
            raise

    # ------------------------------------------------------------- layout
    def _layout(self, record: list[str] | None, output=None) -> None:
        sys_ = self.system
        if record:
            rec_pairs = match_variables(sys_, record)
        else:
            rec_pairs = [(c.name, n) for c in sys_.components for n in c.connectors
                         if c.variables[n].type == "Real" and c.variables[n].causality in ("input", "output")]
        connected_in = {conn.dst for conn in sys_.connections}
        sources = {conn.src for conn in sys_.connections}
        rec_set = set(rec_pairs)
        index: dict[tuple[str, str], int] = {}
        self._segments: dict[str, tuple[list[str], list[str]]] = {}
        pos = 0
        for c in sys_.components:
            ins = [v.name for v in c.md.modelVariables if v.causality == "input" and (c.name, v.name) in connected_in]
            outs = [v.name for v in c.md.modelVariables if v.causality == "output" and v.type == "Real"
                    and ((c.name, v.name) in sources or (c.name, v.name) in rec_set)]
            for n in ins + outs:
                index[(c.name, n)] = pos
                pos += 1
            self._segments[c.name] = (ins, outs)
        # recorded inputs that are not connected hold their start value: static bus entries
        self._static: list[tuple[int, str, str]] = []
        for pair in rec_pairs:
            if pair not in index:
                index[pair] = pos
                self._static.append((pos, *pair))
                pos += 1
        self.index = index
        self.bus = (c_double * max(pos, 1))()
        self.bus_np = np.frombuffer(self.bus, dtype=np.float64)[:pos]
        self.record_names = [f"{c}.{v}" for c, v in rec_pairs]
        self._check_capacity(output)
        if output is not None:
            self.stream = CsvStream(output, self.record_names, *self.clock.grid)
        self.recorder = Recorder(self.record_names, [index[p] for p in rec_pairs], self.bus_np,
                                 self.n_steps + 1, stream=self.stream, every=self.record_every)
        self._names_of_column = {i: f"{c}.{v}" for (c, v), i in index.items()}

    def _check_capacity(self, output) -> None:
        """Refuse a run whose recorded rows cannot fit, before it starts (never a MemoryError later)."""
        rows, cols = self.n_steps // self.record_every + 1, len(self.record_names) + 1
        span = (f"{rows} rows x {cols} columns ({self.start:g} .. {self.stop:g} s in steps of {self.h:g} s)")
        if output is None:
            need = 2 * 8 * rows * cols           # the recorded rows and the result array made from them
            avail = available_memory()
            if avail is not None and need > avail:
                raise UserError(f"{self.system.ssd}: this run records {span} in memory, about {need / 2**30:.3g} "
                                f"GiB, more than the {avail / 2**30:.3g} GiB available; record fewer variables, "
                                "shorten the run, or write the rows to a file as they come (aicosim run streams them)")
            return
        parent = Path(output).parent if str(Path(output).parent) else Path(".")
        try:
            free = shutil.disk_usage(parent).free
        except OSError:
            return
        need = MIN_CSV_BYTES_PER_VALUE * rows * cols
        if need > free:
            raise UserError(f"cannot write {output}: this run writes {span}, at least {need / 2**30:.3g} GiB "
                            f"of CSV, and {parent} has {free / 2**30:.3g} GiB free; record fewer variables "
                            "(--record) or shorten the run")

    def _ptr(self, offset: int):
        return ctypes.cast(ctypes.addressof(self.bus) + 8 * offset, POINTER(c_double))

    def _plan(self, c) -> _Plan:
        ins, outs = self._segments[c.name]
        into = [conn for conn in self.system.connections if conn.dst[0] == c.name]
        incoming = tuple((self.index[conn.dst], self.index[conn.src], conn.factor, conn.offset) for conn in into)
        in0 = self.index[(c.name, ins[0])] if ins else 0
        out0 = self.index[(c.name, outs[0])] if outs else 0
        return _Plan(c.name, self.instances[c.name], self.multiples[c.name], incoming, tuple(into),
                     tuple((d, s) for d, s, f, o in incoming if f == 1.0 and o == 0.0),
                     tuple(x for x in incoming if not (x[2] == 1.0 and x[3] == 0.0)),
                     len(ins), vr_array([c.variables[n].valueReference for n in ins]), self._ptr(in0),
                     len(outs), vr_array([c.variables[n].valueReference for n in outs]), self._ptr(out0))

    def time_of(self, tick: int) -> float:
        """Simulation time of a tick (see :class:`aicosim.clock.Clock`)."""
        return self.clock.time_of(tick)

    # ---------------------------------------------------------- failures
    def _fail(self, message: str, *, time: float, component: str | None = None, variable: str | None = None):
        """Raise SimulationError with the rows recorded so far (non-finite values found first)."""
        bad = self.recorder.flush()
        if bad is not None:
            raise self._nonfinite(bad, later=f"then: {message}")
        raise SimulationError(message, time=time, component=component, variable=variable,
                              result=self.recorder.result(*self.clock.grid))

    def _nonfinite(self, bad, later: str | None = None) -> SimulationError:
        row_tick, column, value = bad
        t = self.time_of(row_tick)
        name = self._names_of_column.get(column, f"column {column}")
        comp, _, var = name.partition(".")
        msg = (f"{name} became {value} at t = {t:.9g} s (tick {row_tick}); the run stopped there. "
               f"Results up to t = {t - self.h:.9g} s are kept.")
        if later:
            msg += f" ({later})"
        return SimulationError(msg, time=t, component=comp, variable=var,
                               result=self.recorder.result(*self.clock.grid))

    def _call_failed(self, e: FMUCallFailed, t: float):
        return f"component {e.instance.name!r} ({e.instance.spec.model_name}) at t = {t:.9g} s: {e}"

    # ------------------------------------------------------ initialisation
    def initialize(self) -> None:
        sys_ = self.system
        t0 = self.start
        phase = "setting parameters"
        try:
            for c in sys_.components:
                inst = self.instances[c.name]
                if c.values:
                    inst.set_values({n: v for n, (v, _o) in c.values.items()})
            phase = "setupExperiment / enterInitializationMode"
            for c in sys_.components:
                inst = self.instances[c.name]
                inst.call("setupExperiment", None, t0, None)
                inst.call("enterInitializationMode")
            phase = "initialisation exchange"
            order = [self._plans[n] for n in self.order]
            for _ in range(len(order)):
                for p in order:
                    self._exchange(p)
            phase = "exitInitializationMode"
            for p in order:
                self._set_inputs(p)
                p.inst.call("exitInitializationMode")
            phase = "reading initial outputs"
            for p in order:
                self._get_outputs(p)
            for p in order:
                self._transfer(p)
        except FMUCallFailed as e:
            raise UserError(f"{sys_.ssd}: initialisation failed ({phase}) in component "
                            f"{e.instance.name!r} ({e.instance.spec.model_name}): {e}") from None
        for pos, comp, var in self._static:
            c = sys_.component(comp)
            v = c.values.get(var, (None,))[0]
            self.bus[pos] = float(v if v is not None else (c.variables[var].start or 0.0))
        self._initialized = True
        self.tick = 0
        self.recorder.sample(0)
        bad = self.recorder.flush()
        if bad is not None:
            raise self._nonfinite(bad)

    def _transfer(self, p: _Plan) -> None:
        bus = self.bus
        for d, s in p.copies:
            bus[d] = bus[s]
        for d, s, f, o in p.tcopies:
            bus[d] = f * bus[s] + o

    def _set_inputs(self, p: _Plan) -> None:
        self._transfer(p)
        if p.n_in:
            st = p.inst.raw_set_real(p.inst.component, p.in_vr, p.n_in, p.in_ptr)
            if st > 1:
                raise FMUCallFailed(p.inst, "fmi2SetReal", st)

    def _get_outputs(self, p: _Plan) -> None:
        if p.n_out:
            st = p.inst.raw_get_real(p.inst.component, p.out_vr, p.n_out, p.out_ptr)
            if st > 1:
                raise FMUCallFailed(p.inst, "fmi2GetReal", st)

    def _exchange(self, p: _Plan) -> None:
        self._set_inputs(p)
        self._get_outputs(p)

    # ----------------------------------------------------------- stepping
    def advance(self, ticks: int | None = None, *, progress=None, real_time: float | None = None,
                interrupted=None) -> None:
        """Step ``ticks`` macro steps (default: to the stop time).

        ``progress(n)`` is called with the number of steps done since the
        last call (every chunk of :data:`~aicosim.observing.CHUNK` steps).  ``real_time`` paces the run to
        the wall clock at that factor (1.0 = real time) and records overruns
        in :attr:`real_time`.  ``interrupted()`` is polled at the same points;
        when it returns True the run stops with KeyboardInterrupt at a step
        boundary (the CLI turns Ctrl-C into this, so that the interrupt never
        lands inside an FMU's Python code, where pythonfmu would make it fatal).
        """
        if interrupted is not None and interrupted():
            raise StopRequested
        if not self._initialized:
            self.initialize()
        end = self.n_steps if ticks is None else min(self.n_steps, self.tick + int(ticks))
        pace = None
        if real_time is not None:
            if not (real_time > 0 and math.isfinite(real_time)):
                raise UserError(f"--real-time factor must be a positive number (got {real_time})")
            self.real_time = self.real_time or RealTimeReport(real_time)
            pace = self._pacer(real_time)
        step, chunk, rec, multiples = self.algorithm.step, self.clock.chunk, self.recorder, self._step_multiples
        while self.tick < end:
            stop = min(end, self.tick + CHUNK)   # the recorder checks and keeps a chunk at a time
            ts, hcs = chunk(self.tick, stop, multiples)
            k = self.tick
            try:
                step(k, stop, ts, hcs, rec.rows_for(stop - k), pace)
            except StepFailed as e:
                rec.taken(k + 1, e.tick - k)          # the steps before the failed one are recorded
                self.tick = e.tick
                self._fail_call(e.plan, e.function, e.time, e.status)
            rec.taken(k + 1, stop - k)
            self.tick = stop
            if pace is not None:
                self.real_time.wall = _time.perf_counter() - self._rt_origin
            if progress is not None:
                progress(self.recorder.fill)
            bad = self.recorder.flush()
            if bad is not None:
                raise self._nonfinite(bad)
            if interrupted is not None and interrupted():
                raise StopRequested

    @property
    def _step_multiples(self) -> tuple[int, ...]:
        return tuple(sorted(set(self.multiples.values()) | {1}))

    def _pacer(self, factor: float):
        """``pace(k1)``: after the step that ends at tick k1, wait for its deadline or count an overrun."""
        rt = self.real_time
        if rt.steps == 0:
            self._rt_origin = _time.perf_counter() - (self.tick * self.h) / factor
        origin, h, clock, sleep = self._rt_origin, self.h, _time.perf_counter, _time.sleep

        def pace(k1: int) -> None:
            late = clock() - (origin + (k1 * h) / factor)
            rt.steps += 1
            if late > 0:
                rt.overruns += 1
                if late > rt.max_late:
                    rt.max_late = late
            else:
                sleep(-late)

        return pace

    def _fail_call(self, p: _Plan, function: str, t: float, status: int):
        if status >= 4:
            p.inst.fatal = True
        self._fail(self._call_failed(FMUCallFailed(p.inst, function, status), t), time=t, component=p.name)

    # ------------------------------------------------------------ rollback
    def save(self) -> Snapshot:
        """Save the state of every FMU, the bus and the time (for rollback)."""
        if self.recorder.stream is not None:
            rows_before, bad = self.recorder.mark()
            if bad is not None:
                raise self._nonfinite(bad)
        else:
            rows_before = self.recorder.rows + self.recorder.pending()
        try:
            states = {n: inst.get_state() for n, inst in self.instances.items()}
        except FMUCallFailed as e:
            raise SimulationError(f"cannot save state: {e}") from None
        return Snapshot(self.tick, states, self.bus_np.copy(), rows_before)

    def restore(self, snap: Snapshot) -> None:
        """Return to a saved snapshot; rows recorded after it are dropped."""
        try:
            for n, inst in self.instances.items():
                inst.set_state(snap.states[n])
        except FMUCallFailed as e:
            raise SimulationError(f"cannot restore state: {e}") from None
        self.bus_np[:] = snap.bus
        if self.recorder.stream is not None:
            self.recorder.truncate(snap.rows)
        else:
            self.recorder.flush()
            self.recorder.rows = self.recorder.kept = min(self.recorder.rows, snap.rows)
        self.tick = snap.tick

    def free(self, snap: Snapshot) -> None:
        if not snap._freed:
            for n, inst in self.instances.items():
                if inst.alive:
                    inst.free_state(snap.states[n])
            snap._freed = True

    # ------------------------------------------------------------- results
    def result(self) -> np.ndarray:
        """The recorded rows so far (structured array: time, component.variable...).

        With ``output`` (streaming) a decimated copy: every ``recorder.stride``-th row and the
        last; every row is in the file.
        """
        bad = self.recorder.flush()
        if bad is not None:
            raise self._nonfinite(bad)
        return self.recorder.result(*self.clock.grid)

    @property
    def rows(self) -> int:
        """Rows recorded so far (checked and kept or written)."""
        return self.recorder.rows

    def span(self) -> tuple[float, float] | None:
        """Times of the first and the last recorded row, or None."""
        res = self.recorder.result(*self.clock.grid)
        return (float(res["time"][0]), float(res["time"][-1])) if len(res) else None

    def finish_output(self) -> Path | None:
        """Rename the streamed CSV into place with the rows recorded so far (non-finite rows never)."""
        if self.stream is None:
            return None
        self.recorder.flush()
        stream, self.stream = self.stream, None
        return stream.finish()

    def messages(self) -> list[tuple[str, int, str, str]]:
        return list(self.sink.messages)

    def close(self) -> None:
        """Terminate and free every instance, remove the unpacked FMUs and an unfinished output file."""
        if getattr(self, "stream", None) is not None:
            self.stream.abort()
            self.stream = None
        for inst in getattr(self, "instances", {}).values():
            inst.terminate()
        self.instances = {}
        if getattr(self, "_tmpdir", None) is not None:
            self._tmpdir.remove()
            self._tmpdir = self._tmp = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


@dataclass
class Outcome:
    """What :func:`run` gives back: the rows, and how the run ended.

    ``failure`` is the :class:`~aicosim.errors.SimulationError` (an FMU error, a NaN or Inf) or
    :class:`~aicosim.observing.OutputError` (the output could not be written) that stopped the
    run, ``stopped`` is True when ``interrupted()`` asked it to stop; in both cases the rows so far
    are kept (``result``, and the output file).  ``result`` holds every row, or with ``output`` a
    decimated copy of a long run (every row is in the file); ``rows`` counts them all.
    """

    result: np.ndarray
    rows: int
    span: tuple[float, float] | None
    output: Path | None
    failure: AicoError | None = None
    stopped: bool = False
    real_time: RealTimeReport | None = None


def run(system: SystemSpec, *, output: str | os.PathLike | None = None, progress=None, interrupted=None,
        real_time: float | None = None, **options) -> Outcome:
    """Run a loaded system from its start to its stop time; the one entry point of a whole run.

    ``options`` are those of :class:`Execution` (algorithm, times, record, clock, ...).
    ``output``: stream the rows to this CSV as they come (renamed into place at the end, also
    after a failure or a stop: the rows so far).  ``progress(total)`` is called once with the
    number of steps and returns a callable that receives the steps done since its last call (or
    None).  ``interrupted()`` is polled between chunks of steps; when it returns True the run
    stops at a step boundary (``Outcome.stopped``).  ``real_time`` paces the run (see
    :meth:`Execution.advance`).  A bad input raises :class:`~aicosim.errors.UserError` before the
    run starts; a failure during the run is returned in ``Outcome.failure``.
    """
    with Execution(system, output=output, **options) as ex:
        failure, stopped = None, False
        update = progress(ex.n_steps) if progress is not None else None
        try:
            ex.advance(progress=update, real_time=real_time, interrupted=interrupted)
            ex.result()                         # the last chunk is checked for NaN/Inf too
        except (SimulationError, OutputError) as e:
            failure = e
        except StopRequested:
            stopped = True
            try:
                ex.result()
            except SimulationError as e:
                failure = e
        path = ex.finish_output()               # the rows so far, renamed into place
        return Outcome(ex.result(), ex.rows, ex.span(), path, failure, stopped, ex.real_time)


def simulate(path, *, algorithm: str = "gauss-seidel", stop_time: float | None = None,
             step_size: float | None = None, start_time: float | None = None,
             overrides: list[str] | None = None, variant: str | None = None,
             record: list[str] | None = None, fmu_dirs: list[Path] | None = None,
             progress=None, real_time: float | None = None, slow_outputs: str = "end",
             record_every: int = 1, data: bytes | None = None, clock: str = "nanoseconds") -> np.ndarray:
    """Load, run (:func:`run`) and close a loop; return the structured result array.

    ``record_every = n`` keeps every n-th row of the full recording (rows 0, n, 2n, ...).
    ``data``: the bytes of an ``.ssp`` archive (``path`` then only names it).  ``progress``: as
    for :func:`run`.

    Raises :class:`~aicosim.errors.SimulationError` (with ``.result``) if the
    run fails and :class:`~aicosim.errors.UserError` for bad input.
    """
    from aicosim.loading import load_system

    with load_system(path, fmu_dirs=fmu_dirs, variant=variant, overrides=overrides, data=data) as system:
        outcome = run(system, progress=progress, real_time=real_time, algorithm=algorithm,
                      start_time=start_time, stop_time=stop_time, step_size=step_size, record=record,
                      slow_outputs=slow_outputs, record_every=record_every, clock=clock)
    if outcome.failure is not None:
        raise outcome.failure
    return outcome.result
