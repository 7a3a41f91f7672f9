"""Co-simulation algorithms: who steps when, and when values move between components.

As in libcosim, the algorithm is separate from the execution (:class:`aicosim.stepping.Execution`
owns the instances, the value bus, the clock and the run) and from the observers
(:class:`aicosim.observing.Recorder` and :class:`~aicosim.observing.CsvStream`).  An algorithm is
built from the per-component plans of the execution (bus positions of each component's inputs and
outputs, the connections into it) and has one method the execution calls per chunk of ticks::

    algorithm.step(k, stop, ts, hcs, sample, pace)

which steps ticks ``k .. stop-1``: ``ts[i]`` is the time of tick ``k + i`` and ``hcs[m][i]`` the
step size there of a component with step multiple ``m`` (both from :class:`aicosim.clock.Clock`);
``sample(k1)`` is called after every macro step (the recorder), ``pace(k1)`` too when not None
(real-time pacing).  A failed FMI call raises :class:`StepFailed`; the execution turns it into the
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

The loops bind everything they touch to locals once per chunk, so each stepping component costs
one ``fmi2SetReal`` (if it has connected inputs), one ``fmi2DoStep`` and one ``fmi2GetReal``, plus
one element copy per incoming connection; every returned status is checked.
"""
from __future__ import annotations

import math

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


class Algorithm:
    """The interface: ``name``, ``order`` and :meth:`step` (see the module docstring)."""

    name = ""

    def __init__(self, system, plans: dict, bus, *, slow_outputs: str = "end"):
        self.system, self.plans, self.bus, self.slow_outputs = system, plans, bus, slow_outputs
        self.order = [c.name for c in system.components]

    def step(self, k: int, stop: int, ts: list, hcs: dict, sample, pace=None) -> None:
        raise NotImplementedError


class GaussSeidel(Algorithm):
    name = "gauss-seidel"

    def __init__(self, system, plans: dict, bus, *, slow_outputs: str = "end"):
        super().__init__(system, plans, bus, slow_outputs=slow_outputs)
        self.order = gauss_seidel_order(system)
        ft = feedthrough_outputs(system)
        self._fresh, by_m = {}, {}
        for name in self.order:
            p = plans[name]
            fresh = [x for x, conn in zip(p.incoming, p.connections) if not is_state_connection(system, conn, ft)]
            latched = [x for x, conn in zip(p.incoming, p.connections) if is_state_connection(system, conn, ft)]
            self._fresh[name] = _split(fresh)
            by_m.setdefault(p.m, []).extend(latched)
        # state outputs are read as their values at t by every component of the step: copied first
        self._latches = tuple((m, *_split(c)) for m, c in sorted(by_m.items()) if c)
        self._multirate = any(p.m > 1 for p in plans.values())

    def step(self, k: int, stop: int, ts: list, hcs: dict, sample, pace=None) -> None:
        rows = []
        for name in self.order:
            p = self.plans[name]
            inst = p.inst
            rows.append((p.m, *self._fresh[name], inst.raw_set_real, inst.raw_do_step, inst.raw_get_real,
                         inst.component, p.n_in, p.in_vr, p.in_ptr, hcs[p.m], p.n_out, p.out_vr, p.out_ptr, p))
        latches, multirate, bus = self._latches, self._multirate, self.bus
        i = 0
        while k < stop:
            t = ts[i]
            for m, copies, tcopies in latches:
                if k % m == 0:
                    for d, s in copies:
                        bus[d] = bus[s]
                    for d, s, f, o in tcopies:
                        bus[d] = f * bus[s] + o
            for (m, copies, tcopies, set_real, do_step, get_real, comp, n_in, in_vr, in_ptr,
                 hcl, n_out, out_vr, out_ptr, p) in rows:
                if multirate and k % m:
                    continue
                for d, s in copies:
                    bus[d] = bus[s]
                if tcopies:
                    for d, s, f, o in tcopies:
                        bus[d] = f * bus[s] + o
                if n_in and (st := set_real(comp, in_vr, n_in, in_ptr)) > 1:
                    raise StepFailed(k, p, "fmi2SetReal", t, st)
                if (st := do_step(comp, t, hcl[i], 1)) > 1:
                    raise StepFailed(k, p, "fmi2DoStep", t, st)
                if n_out and (st := get_real(comp, out_vr, n_out, out_ptr)) > 1:
                    raise StepFailed(k, p, "fmi2GetReal", t, st)
            k += 1
            i += 1
            sample(k)
            if pace is not None:
                pace(k)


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
        self._groups = tuple((L, *_split(c)) for L, c in sorted(by_l.items()))

    def step(self, k: int, stop: int, ts: list, hcs: dict, sample, pace=None) -> None:
        plans = [self.plans[n] for n in self.order]
        steppers = [(p.m, p.inst.raw_set_real, p.inst.raw_do_step, p.inst.component, p.n_in, p.in_vr, p.in_ptr,
                     hcs[p.m], p) for p in plans]
        # slow_outputs="end" (libcosim): a component with multiple m publishes its outputs when
        # its interval ends; "start" (ecos): right after it steps, every connection every tick.
        lag = 0 if self.slow_outputs == "start" else 1
        readers = [(p.m, p.inst.raw_get_real, p.inst.component, p.n_out, p.out_vr, p.out_ptr, p)
                   for p in plans if p.n_out]
        groups, bus = self._groups, self.bus
        i = 0
        while k < stop:
            t = ts[i]
            for m, set_real, do_step, comp, n_in, in_vr, in_ptr, hcl, p in steppers:
                if k % m == 0:
                    if n_in and (st := set_real(comp, in_vr, n_in, in_ptr)) > 1:
                        raise StepFailed(k, p, "fmi2SetReal", t, st)
                    if (st := do_step(comp, t, hcl[i], 1)) > 1:
                        raise StepFailed(k, p, "fmi2DoStep", t, st)
            k1 = k + 1
            kr = k + lag
            for m, get_real, comp, n_out, out_vr, out_ptr, p in readers:
                if kr % m == 0 and (st := get_real(comp, out_vr, n_out, out_ptr)) > 1:
                    raise StepFailed(k, p, "fmi2GetReal", t, st)
            # record before transferring: a recorded input is the value used in the step just taken
            sample(k1)
            for L, copies, tcopies in groups:
                if k1 % L == 0:
                    for d, s in copies:
                        bus[d] = bus[s]
                    for d, s, f, o in tcopies:
                        bus[d] = f * bus[s] + o
            k = k1
            i += 1
            if pace is not None:
                pace(k)


def make_algorithm(name: str, system, plans: dict, bus, *, slow_outputs: str = "end") -> Algorithm:
    return {"gauss-seidel": GaussSeidel, "jacobi": Jacobi}[name](system, plans, bus, slow_outputs=slow_outputs)
