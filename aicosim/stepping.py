"""Stepping: the execution of a loaded system (owns instances, time and the value bus).

Semantics (design principle 5):

* **Fixed communication step, integer time.**  Time is a function of an
  integer ``tick``, no drift from adding floats: ``(start_ns + tick * h_ns) / 1e9``
  when start and step are whole nanoseconds (libcosim's representation), else
  ``start + tick * h``.  The step size passed to ``fmi2DoStep`` is
  ``time(tick + m) - time(tick)``, so that every step ends exactly on the grid.
  Other importers count time differently in the last bits (fmpy: ``k*h``, ecos:
  a float sum, fmpy's container FMU: ``k*h`` with every step exactly ``h``); ``clock="float"``,
  ``clock="accumulate"`` and ``clock="container"`` reproduce them, so
  that a loop that amplifies such differences can still be compared exactly.  A component with
  step-size hint ``m * h`` (OSP ``StepSizeHint``) steps at ticks that are
  multiples of ``m`` with step size ``m * h``.
* **Gauss-Seidel** (default): components step in the order of
  :mod:`aicosim.ordering`.  Every connection from a state output is copied at
  the start of the macro step, so all its readers see the value at ``t``
  whatever the order; every connection from a feedthrough output is copied
  just before its reader steps, after its source has stepped, so the reader
  sees the value computed from the inputs at ``t``.  A discrete controller and
  a plant give the usual digital loop: ``u_k = f(r_k, y_k)`` held over
  ``[t_k, t_k+1)``.  A slow component's outputs are visible to the others as
  soon as it has stepped.
* **Jacobi** (``algorithm="jacobi"``): every stepping component is given the
  inputs transferred at the end of the previous macro step, all step, then
  outputs are transferred.  This is libcosim's fixed-step algorithm,
  decimation included: the outputs of a component with multiple ``m`` are
  read when its interval ends (ticks that are multiples of ``m``), and a
  connection between components with multiples ``a`` and ``b`` transfers at
  ticks that are multiples of ``lcm(a, b)``.  Every connection carries one
  (base or slow) sample of delay.  ``slow_outputs="start"`` gives ecos's
  variant instead: a slow component's outputs are read right after it steps
  and every connection transfers every tick (the two agree when all
  components run at the base step).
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

The hot loop keeps per-component value-reference arrays and pointers into
one ctypes ``double`` array (the bus: each component's connected inputs and
its connected or recorded outputs, contiguous), so each stepping component
costs exactly one ``fmi2SetReal`` (if it has connected inputs), one
``fmi2DoStep`` and one ``fmi2GetReal``, plus one element copy per incoming
connection; every returned status is checked.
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

from aicosim.errors import SimulationError, UserError
from aicosim.fmi import FMUCallFailed, Instance, LogSink, vr_array
from aicosim.loading import SystemSpec, check_timing, match_variables
from aicosim.observing import CsvStream, Recorder
from aicosim.ordering import feedthrough_outputs, gauss_seidel_order, is_state_connection
from aicosim.safety import private_dir

ALGORITHMS = ("gauss-seidel", "jacobi")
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
#: how time is counted (see Execution): integer ns like libcosim, float k*h like fmpy, float sum like ecos
CLOCKS = ("nanoseconds", "float", "accumulate", "container")


@dataclass
class _Plan:
    """What the hot loop needs for one component."""

    name: str
    inst: Instance
    m: int
    copies: tuple            # ((dst, src), ...) bus indices, from feedthrough outputs
    tcopies: tuple           # ((dst, src, factor, offset), ...), from feedthrough outputs
    n_in: int
    in_vr: object
    in_ptr: object
    n_out: int
    out_vr: object
    out_ptr: object
    lcopies: tuple = ()      # the same, from state outputs: latched at the start of a Gauss-Seidel step
    ltcopies: tuple = ()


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
        if clock not in CLOCKS:
            raise UserError(f"clock must be one of {', '.join(CLOCKS)} (got {clock!r})")
        self.slow_outputs = slow_outputs
        self.clock = clock
        if isinstance(record_every, bool) or not isinstance(record_every, (int, np.integer)) or record_every < 1:
            raise UserError(f"the recording interval must be a whole number of steps >= 1 (got {record_every!r})")
        self.record_every = int(record_every)
        if algorithm not in ALGORITHMS:
            raise UserError(f"unknown algorithm {algorithm!r} (choose {' or '.join(ALGORITHMS)})")
        self.system = system
        self.algorithm = algorithm
        self.start = system.start_time if start_time is None else float(start_time)
        stop = system.stop_time if stop_time is None else stop_time
        step = system.step_size if step_size is None else step_size
        if stop is None:
            raise UserError(f"{system.ssd}: no stop time in the DefaultExperiment; give --stop-time")
        if step is None:
            raise UserError(f"{system.ssd}: no base step size (OSP FixedStepAlgorithm annotation); "
                            "give --step-size")
        self.stop, self.h = float(stop), float(step)
        self.n_steps, self.multiples = check_timing(system, self.start, self.stop, self.h)
        # Time of tick k is (t0 + k*hn) / den.  clock="nanoseconds" (default): when start and step
        # are whole nanoseconds, libcosim's representation (integer ns converted by division), so an
        # FMU sees bit-identical times and step sizes in both masters; otherwise, and with
        # clock="float", start + k*h (fmpy's); clock="container": start + k*h with every step
        # exactly m*h (fmpy's container FMU steps its components so: measured).
        h_ns, t0_ns = round(self.h * 1e9), round(self.start * 1e9)
        # ... and while every tick's time in ns fits the int64 arithmetic of the recorded times
        last_ns = abs(t0_ns) + (self.n_steps + max(self.multiples.values(), default=1)) * h_ns
        if (clock == "nanoseconds" and h_ns > 0 and h_ns / 1e9 == self.h and t0_ns / 1e9 == self.start
                and last_ns < 2**63):
            self._t0, self._hn, self._den = t0_ns, h_ns, 1e9
        else:
            self._t0, self._hn, self._den = self.start, self.h, 1.0
        # clock="accumulate" reproduces masters that add the step to a float time (ecos):
        # t_k+1 = t_k + h, and a component with multiple m steps with m*h.
        self._tacc = self.start
        self.order = (gauss_seidel_order(system) if algorithm == "gauss-seidel"
                      else [c.name for c in system.components])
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
            self._ft = feedthrough_outputs(system)
            self._plans = {c.name: self._plan(c) for c in system.components}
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
            self.stream = CsvStream(output, self.record_names, self._t0, self._hn, self._den)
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
        inst = self.instances[c.name]
        fresh, latched = ([], []), ([], [])
        for conn in self.system.connections:
            if conn.dst[0] == c.name:
                d, s = self.index[conn.dst], self.index[conn.src]
                copies, tcopies = latched if is_state_connection(self.system, conn, self._ft) else fresh
                if conn.factor == 1.0 and conn.offset == 0.0:
                    copies.append((d, s))
                else:
                    tcopies.append((d, s, conn.factor, conn.offset))
        m = self.multiples[c.name]
        in0 = self.index[(c.name, ins[0])] if ins else 0
        out0 = self.index[(c.name, outs[0])] if outs else 0
        return _Plan(c.name, inst, m, tuple(fresh[0]), tuple(fresh[1]),
                     len(ins), vr_array([c.variables[n].valueReference for n in ins]), self._ptr(in0),
                     len(outs), vr_array([c.variables[n].valueReference for n in outs]), self._ptr(out0),
                     tuple(latched[0]), tuple(latched[1]))

    def time_of(self, tick: int) -> float:
        """Simulation time of a tick (see the clock in ``__init__``)."""
        return (self._t0 + tick * self._hn) / self._den

    # ---------------------------------------------------------- failures
    def _fail(self, message: str, *, time: float, component: str | None = None, variable: str | None = None):
        """Raise SimulationError with the rows recorded so far (non-finite values found first)."""
        bad = self.recorder.flush()
        if bad is not None:
            raise self._nonfinite(bad, later=f"then: {message}")
        raise SimulationError(message, time=time, component=component, variable=variable,
                              result=self.recorder.result(self._t0, self._hn, self._den))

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
                               result=self.recorder.result(self._t0, self._hn, self._den))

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
        for d, s in p.copies + p.lcopies:
            bus[d] = bus[s]
        for d, s, f, o in p.tcopies + p.ltcopies:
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
        last call (about every 512 steps).  ``real_time`` paces the run to
        the wall clock at that factor (1.0 = real time) and records overruns
        in :attr:`real_time`.  ``interrupted()`` is polled at the same points;
        when it returns True the run stops with KeyboardInterrupt at a step
        boundary (the CLI turns Ctrl-C into this, so that the interrupt never
        lands inside an FMU's Python code, where pythonfmu would make it fatal).
        """
        if interrupted is not None and interrupted():
            raise KeyboardInterrupt
        if not self._initialized:
            self.initialize()
        end = self.n_steps if ticks is None else min(self.n_steps, self.tick + int(ticks))
        if real_time is not None:
            if not (real_time > 0 and math.isfinite(real_time)):
                raise UserError(f"--real-time factor must be a positive number (got {real_time})")
            self.real_time = self.real_time or RealTimeReport(real_time)
        jacobi = self.algorithm == "jacobi"
        while self.tick < end:
            stop = min(end, self.tick + 512)
            if real_time is not None:
                self._run_paced(stop, jacobi, real_time)
            elif jacobi:
                self._run_jacobi(stop)
            else:
                self._run_gauss_seidel(stop)
            if progress is not None:
                progress(self.recorder.fill)
            bad = self.recorder.flush()
            if bad is not None:
                raise self._nonfinite(bad)
            if interrupted is not None and interrupted():
                raise KeyboardInterrupt

    def _run_gauss_seidel(self, stop: int, pace=None) -> None:
        plans = [self._plans[n] for n in self.order]
        t0, hn, den = self._t0, self._hn, self._den
        multirate = any(p.m > 1 for p in plans)
        rows = [(p.m, p.copies, p.tcopies, p.inst.raw_set_real, p.inst.raw_do_step, p.inst.raw_get_real,
                 p.inst.component, p.n_in, p.in_vr, p.in_ptr, p.m * hn, p.n_out, p.out_vr, p.out_ptr, p)
                for p in plans]
        # state outputs are read as their values at t by every component of the step: copy them first
        by_m: dict[int, tuple[list, list]] = {}
        for p in plans:
            c, tc = by_m.setdefault(p.m, ([], []))
            c.extend(p.lcopies)
            tc.extend(p.ltcopies)
        latches = [(m, tuple(c), tuple(tc)) for m, (c, tc) in sorted(by_m.items()) if c or tc]
        bus = self.bus
        rec = self.recorder
        acc, h, tacc = self.clock == "accumulate", self.h, self._tacc
        fixed = acc or self.clock == "container"
        k = self.tick
        while k < stop:
            tk = t0 + k * hn
            if acc:
                t, tacc = tacc, tacc + h
            else:
                t = tk / den
            for m, copies, tcopies in latches:
                if k % m == 0:
                    for d, s in copies:
                        bus[d] = bus[s]
                    for d, s, f, o in tcopies:
                        bus[d] = f * bus[s] + o
            for (m, copies, tcopies, set_real, do_step, get_real, comp, n_in, in_vr, in_ptr,
                 mhn, n_out, out_vr, out_ptr, p) in rows:
                if multirate and k % m:
                    continue
                # the step ends exactly on the grid: t + hc == time(k + m) (libcosim does the same)
                hc = m * h if fixed else (tk + mhn) / den - t
                for d, s in copies:
                    bus[d] = bus[s]
                if tcopies:
                    for d, s, f, o in tcopies:
                        bus[d] = f * bus[s] + o
                if n_in and (st := set_real(comp, in_vr, n_in, in_ptr)) > 1:
                    self.tick = k
                    self._fail_call(p, "fmi2SetReal", t, st)
                if (st := do_step(comp, t, hc, 1)) > 1:
                    self.tick = k
                    self._fail_call(p, "fmi2DoStep", t, st)
                if n_out and (st := get_real(comp, out_vr, n_out, out_ptr)) > 1:
                    self.tick = k
                    self._fail_call(p, "fmi2GetReal", t, st)
            k += 1
            rec.sample(k)
            if pace is not None:
                pace(k)
        self.tick = k
        self._tacc = tacc

    def _run_jacobi(self, stop: int, pace=None) -> None:
        plans = [self._plans[n] for n in self.order]
        groups = self._jacobi_groups(plans)
        # slow_outputs="end" (libcosim): a component with multiple m publishes its outputs when
        # its interval ends; "start" (ecos): right after it steps, every connection every tick.
        at_start = self.slow_outputs == "start"
        bus = self.bus
        rec = self.recorder
        t0, hn, den = self._t0, self._hn, self._den
        acc, h, tacc = self.clock == "accumulate", self.h, self._tacc
        fixed = acc or self.clock == "container"
        k = self.tick
        while k < stop:
            tk = t0 + k * hn
            if acc:
                t, tacc = tacc, tacc + h
            else:
                t = tk / den
            for p in plans:
                if k % p.m == 0:
                    inst = p.inst
                    if p.n_in and (st := inst.raw_set_real(inst.component, p.in_vr, p.n_in, p.in_ptr)) > 1:
                        self.tick = k
                        self._fail_call(p, "fmi2SetReal", t, st)
                    hc = p.m * h if fixed else (tk + p.m * hn) / den - t
                    if (st := inst.raw_do_step(inst.component, t, hc, 1)) > 1:
                        self.tick = k
                        self._fail_call(p, "fmi2DoStep", t, st)
            k1 = k + 1
            for p in plans:
                if ((k if at_start else k1) % p.m == 0) and p.n_out:
                    inst = p.inst
                    if (st := inst.raw_get_real(inst.component, p.out_vr, p.n_out, p.out_ptr)) > 1:
                        self.tick = k
                        self._fail_call(p, "fmi2GetReal", t, st)
            # record before transferring: a recorded input is the value used in the step just taken
            rec.sample(k1)
            for L, copies, tcopies in groups:
                if k1 % L == 0:
                    for d, s in copies:
                        bus[d] = bus[s]
                    for d, s, f, o in tcopies:
                        bus[d] = f * bus[s] + o
            k = k1
            if pace is not None:
                pace(k)
        self.tick = k
        self._tacc = tacc

    def _jacobi_groups(self, plans):
        by_l: dict[int, tuple[list, list]] = {}
        mult = self.multiples
        for conn in self.system.connections:
            L = 1 if self.slow_outputs == "start" else math.lcm(mult[conn.src[0]], mult[conn.dst[0]])
            c, tc = by_l.setdefault(L, ([], []))
            d, s = self.index[conn.dst], self.index[conn.src]
            if conn.factor == 1.0 and conn.offset == 0.0:
                c.append((d, s))
            else:
                tc.append((d, s, conn.factor, conn.offset))
        return [(L, tuple(c), tuple(tc)) for L, (c, tc) in sorted(by_l.items())]

    def _run_paced(self, stop: int, jacobi: bool, factor: float) -> None:
        rt = self.real_time
        if rt.steps == 0:
            self._rt_origin = _time.perf_counter() - (self.tick * self.h) / factor
        origin, h, clock, sleep = self._rt_origin, self.h, _time.perf_counter, _time.sleep

        def pace(k1: int) -> None:
            """After the step that ends at tick k1: wait for its deadline, or count an overrun."""
            late = clock() - (origin + (k1 * h) / factor)
            rt.steps += 1
            if late > 0:
                rt.overruns += 1
                if late > rt.max_late:
                    rt.max_late = late
            else:
                sleep(-late)

        (self._run_jacobi if jacobi else self._run_gauss_seidel)(stop, pace)
        rt.wall = _time.perf_counter() - self._rt_origin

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
        return self.recorder.result(self._t0, self._hn, self._den)

    @property
    def rows(self) -> int:
        """Rows recorded so far (checked and kept or written)."""
        return self.recorder.rows

    def span(self) -> tuple[float, float] | None:
        """Times of the first and the last recorded row, or None."""
        res = self.recorder.result(self._t0, self._hn, self._den)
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


def simulate(path, *, algorithm: str = "gauss-seidel", stop_time: float | None = None,
             step_size: float | None = None, start_time: float | None = None,
             overrides: list[str] | None = None, variant: str | None = None,
             record: list[str] | None = None, fmu_dirs: list[Path] | None = None,
             progress=None, real_time: float | None = None, slow_outputs: str = "end",
             record_every: int = 1, data: bytes | None = None) -> np.ndarray:
    """Load, run and close a loop; return the structured result array.

    ``record_every = n`` keeps every n-th row of the full recording (rows 0, n, 2n, ...).
    ``data``: the bytes of an ``.ssp`` archive (``path`` then only names it).

    Raises :class:`~aicosim.errors.SimulationError` (with ``.result``) if the
    run fails and :class:`~aicosim.errors.UserError` for bad input.
    """
    from aicosim.loading import load_system

    with load_system(path, fmu_dirs=fmu_dirs, variant=variant, overrides=overrides, data=data) as system:
        with Execution(system, algorithm=algorithm, start_time=start_time, stop_time=stop_time,
                       step_size=step_size, record=record, slow_outputs=slow_outputs,
                       record_every=record_every) as ex:
            ex.advance(progress=progress, real_time=real_time)
            return ex.result()
