"""Co-simulation algorithms: who steps when, and when values move between components.

As in libcosim, the algorithm is separate from the execution (:class:`aicosim.stepping.Execution`
owns the instances, the value bus, the clock and the run) and from the observers
(:class:`aicosim.observing.Recorder` and :class:`~aicosim.observing.CsvStream`).  An algorithm is
built from the per-component plans of the execution (bus positions of each component's inputs and
outputs, the connections into it) and has one method the execution calls per chunk of ticks::

    algorithm.step(k, stop, ts, hcs, rows, pace)

which steps ticks ``k .. stop-1``: ``ts[i]`` is the time of tick ``k + i`` and ``hcs[m][i]`` the
step size there of a component with step multiple ``m`` (both from :class:`aicosim.clock.Clock`);
``rows[i]`` receives a copy of the bus after the macro step that ends at tick ``k + i + 1`` (the
recorder's chunk, :meth:`aicosim.observing.Recorder.rows_for`); ``pace(k1)`` is called after
every macro step when not None (real-time pacing).  A failed FMI call raises :class:`StepFailed`; the execution turns it into the
error message.  ``order`` is the order in which components step (and are initialised).

* :class:`GaussSeidel` (default): components step in the order of :mod:`aicosim.ordering`.  Every
  connection from a state output is copied at the start of the macro step, so all its readers see
  the value at ``t`` whatever the order; every connection from a feedthrough output is copied just
  before its reader steps, after its source has stepped, so the reader sees the value computed from
  the inputs at ``t``.  A slow component's outputs are visible to the others as soon as it has
  stepped.
* :class:`Jacobi` (``algorithm="jacobi"``): every stepping component is given the inputs
  transferred at the end of the previous macro step, all step, then outputs are transferred:
  libcosim's fixed-step algorithm, decimation included (the outputs of a component with multiple
  ``m`` are read when its interval ends, and a connection between components with multiples ``a``
  and ``b`` transfers at ticks that are multiples of ``lcm(a, b)``).  ``slow_outputs="start"``
  gives ecos's variant: a slow component's outputs are read right after it steps and every
  connection transfers every tick.

Each algorithm writes its step function out for the system it runs and compiles it once
(:class:`_Program`; ``algorithm.source`` shows it): per component, in order, the element copies of
its incoming connections with literal bus indices, one ``fmi2SetReal`` (if it has connected
inputs), one ``fmi2DoStep`` and one ``fmi2GetReal``, every returned status checked, a test of the
tick only for a component whose multiple is not 1.  This keeps the master's own cost per macro step
near the cost of the FMI calls (``benchmarks/master_overhead.py``).
"""
from __future__ import annotations

import math

import numpy as np

from aicosim.ordering import feedthrough_outputs, gauss_seidel_order, is_state_connection

ALGORITHMS = ("gauss-seidel", "jacobi")


class StepFailed(Exception):
    """An FMI call in the hot loop returned an error status (the execution reports it)."""

    def __init__(self, tick: int, plan, function: str, time: float, status: int):
        super().__init__(function)
        self.tick, self.plan, self.function, self.time, self.status = tick, plan, function, time, status


def _split(copies):
    """(plain copies (dst, src), linear transformations (dst, src, factor, offset))."""
    plain = tuple((d, s) for d, s, f, o in copies if f == 1.0 and o == 0.0)
    linear = tuple((d, s, f, o) for d, s, f, o in copies if not (f == 1.0 and o == 0.0))
    return plain, linear


class _Program:
    """The Python source of one algorithm's step function, specialised to one system, and its objects.

    The hot loop is written out per component (bus indices as literals, no branch for what a
    component does not have, the step multiple tested only where it is not 1), then compiled
    once; the objects it calls (each instance's raw FMI functions, value references, pointers into
    the bus) are bound as closure variables.  ``source`` is kept for reading (``print(ex.algorithm.source)``).
    """

    def __init__(self):
        self.lines: list[str] = []
        self.objects: dict[str, object] = {}

    def ref(self, obj, name: str) -> str:
        self.objects[name] = obj
        return name

    def emit(self, depth: int, text: str) -> None:
        self.lines.append("    " * depth + text)

    def copies(self, depth: int, plain, linear, tag: str) -> None:
        for d, s in plain:
            self.emit(depth, f"bus[{d}] = bus[{s}]")
        for j, (d, s, f, o) in enumerate(linear):
            self.emit(depth, f"bus[{d}] = {self.ref(f, f'f_{tag}_{j}')} * bus[{s}] + {self.ref(o, f'o_{tag}_{j}')}")

    def call(self, depth: int, j: int, p, function: str, args: str, tick: str = "k") -> None:
        fn = {"fmi2SetReal": "raw_set_real", "fmi2DoStep": "raw_do_step", "fmi2GetReal": "raw_get_real"}[function]
        f = self.ref(getattr(p.inst, fn), f"{fn[4:]}_{j}")
        self.emit(depth, f"if (st := {f}(comp_{j}, {args})) > 1:")
        self.emit(depth + 1, f"raise StepFailed({tick}, plan_{j}, {function!r}, t, st)")

    def component(self, j: int, p) -> None:
        self.ref(p.inst.component, f"comp_{j}")
        self.ref(p, f"plan_{j}")
        self.ref(p.in_vr, f"in_vr_{j}")
        self.ref(p.in_ptr, f"in_ptr_{j}")
        self.ref(p.out_vr, f"out_vr_{j}")
        self.ref(p.out_ptr, f"out_ptr_{j}")

    def when(self, tick: str, m: int) -> int:
        """Emit a test that ``tick`` is a multiple of ``m`` (none for 1); returns the depth of the body."""
        if m == 1:
            return 0
        self.emit(0, f"if {tick} % {m} == 0:")
        return 1

    def set_and_step(self, j: int, p, fresh=((), ())) -> int:
        """Component ``j``: at its ticks, the copies ``fresh`` into it, set its inputs, step it."""
        self.component(j, p)
        self.emit(0, f"# {p.name}")
        depth = self.when("k", p.m)
        self.copies(depth, *fresh, str(j))
        if p.n_in:
            self.call(depth, j, p, "fmi2SetReal", f"in_vr_{j}, {p.n_in}, in_ptr_{j}")
        self.call(depth, j, p, "fmi2DoStep", f"t, h_{p.m}[i], 1")
        return depth

    def get(self, depth: int, j: int, p) -> None:
        if p.n_out:
            self.call(depth, j, p, "fmi2GetReal", f"out_vr_{j}, {p.n_out}, out_ptr_{j}")

    def compile(self, multiples, name: str):
        objects = dict(self.objects, StepFailed=StepFailed)
        head = [f"def _make(bus, {', '.join(n for n in objects if n != 'bus')}):",
                "    def step(k, stop, ts, hcs, rows, pace=None):",
                *[f"        h_{m} = hcs[{m}]" for m in sorted(multiples)],
                "        i = 0",
                "        while k < stop:",
                "            t = ts[i]"]
        self.source = "\n".join(head + ["    " * 3 + line for line in self.lines]
                                 + ["    return step", ""])
        namespace: dict = {}
        exec(compile(self.source, f"<aicosim {name} step>", "exec"), namespace)  # noqa: S102 - our own source
        return namespace["_make"](**objects)


class Algorithm:
    """The interface: ``name``, ``order`` and :meth:`step` (see the module docstring).

    ``step`` is compiled for the system by :class:`_Program` (``source`` shows it).
    """

    name = ""

    def __init__(self, system, plans: dict, bus, *, slow_outputs: str = "end"):
        self.system, self.plans, self.bus, self.slow_outputs = system, plans, bus, slow_outputs
        self.values = np.frombuffer(bus, dtype=np.float64)     # the bus as the recorder copies it
        self.order = [c.name for c in system.components]

    def step(self, k: int, stop: int, ts: list, hcs: dict, rows, pace=None) -> None:
        raise NotImplementedError

    def _compile(self, program: _Program) -> None:
        program.objects["bus"] = self.bus
        program.objects["values"] = self.values
        self.step = program.compile({p.m for p in self.plans.values()} | {1}, self.name)
        self.source = program.source


class GaussSeidel(Algorithm):
    name = "gauss-seidel"

    def __init__(self, system, plans: dict, bus, *, slow_outputs: str = "end"):
        super().__init__(system, plans, bus, slow_outputs=slow_outputs)
        self.order = gauss_seidel_order(system)
        ft = feedthrough_outputs(system)
        fresh, by_m = {}, {}
        for name in self.order:
            p = plans[name]
            fresh[name] = _split([x for x, conn in zip(p.incoming, p.connections)
                                  if not is_state_connection(system, conn, ft)])
            by_m.setdefault(p.m, []).extend(x for x, conn in zip(p.incoming, p.connections)
                                            if is_state_connection(system, conn, ft))
        prog = _Program()
        # state outputs are read as their values at t by every component of the step: copied first
        for m, latched in sorted(by_m.items()):
            if latched:
                prog.copies(prog.when("k", m), *_split(latched), f"latch{m}")
        # then each component in order: its fresh inputs (from feedthrough outputs, already
        # computed this step), set, step, get
        for j, name in enumerate(self.order):
            prog.get(prog.set_and_step(j, plans[name], fresh[name]), j, plans[name])
        for line in ("rows[i][...] = values", "k += 1", "i += 1", "if pace is not None:", "    pace(k)"):
            prog.emit(0, line)
        self._compile(prog)


class Jacobi(Algorithm):
    name = "jacobi"

    def __init__(self, system, plans: dict, bus, *, slow_outputs: str = "end"):
        super().__init__(system, plans, bus, slow_outputs=slow_outputs)
        by_l: dict[int, list] = {}
        for name in self.order:
            p = plans[name]
            for x, conn in zip(p.incoming, p.connections):
                L = 1 if slow_outputs == "start" else math.lcm(plans[conn.src[0]].m, p.m)
                by_l.setdefault(L, []).append(x)
        prog = _Program()
        # every component steps with the inputs transferred at the end of the previous step
        for j, name in enumerate(self.order):
            prog.set_and_step(j, plans[name])
        prog.emit(0, "k1 = k + 1")
        # slow_outputs="end" (libcosim): a component with multiple m publishes its outputs when
        # its interval ends; "start" (ecos): right after it steps, every connection every tick.
        read_at = "k" if slow_outputs == "start" else "k1"
        for j, name in enumerate(self.order):
            p = plans[name]
            if p.n_out:
                prog.get(prog.when(read_at, p.m), j, p)
        # record before transferring: a recorded input is the value used in the step just taken
        prog.emit(0, "rows[i][...] = values")
        for L, copies in sorted(by_l.items()):
            prog.copies(prog.when("k1", L), *_split(copies), f"L{L}")
        for line in ("k = k1", "i += 1", "if pace is not None:", "    pace(k)"):
            prog.emit(0, line)
        self._compile(prog)


def make_algorithm(name: str, system, plans: dict, bus, *, slow_outputs: str = "end") -> Algorithm:
    return {"gauss-seidel": GaussSeidel, "jacobi": Jacobi}[name](system, plans, bus, slow_outputs=slow_outputs)
