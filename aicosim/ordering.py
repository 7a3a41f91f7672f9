"""Ordering: the Gauss-Seidel step order from the FMUs' declared output dependencies.

Timing convention of every component (see :mod:`aicosim.facade`): in
``doStep(t, h)`` a component reads its inputs as values at ``t``.  An output
that *depends* on inputs (direct feedthrough, listed in
``ModelStructure/Outputs/Unknown/@dependencies``) is computed from them and
held over ``[t, t+h)``; an output with ``dependencies=""`` is a function of
the state and, after the step, is the value at ``t+h``.

Within one macro step this gives two kinds of ordering constraint:

* **hard**: if B reads a feedthrough output of A, A must step before B, or B
  would see A's value from the previous sample.  A cycle of hard constraints
  through feedthrough variables is an **algebraic loop** and an error;
* **soft**: if B reads a state-only output of A, B should step before A, so
  that B sees the value at ``t`` and not already the one at ``t+h``.  Two
  state components reading each other cannot both be satisfied; the order
  then follows the SSD (and :func:`gauss_seidel_order` reports which reads
  see the new value).

For the usual digital loop (controller with feedthrough ``u(r, y)``, plant
with state output ``y``) this gives controller-before-plant: ``u_k`` is
computed from ``y_k`` and applied over ``[t_k, t_k+1)``, with no extra delay.
Jacobi stepping (every component reads the values of the previous macro step)
needs no order and adds one sample of delay to every connection.
"""
from __future__ import annotations

from dataclasses import dataclass

from aicosim.errors import UserError
from aicosim.loading import SystemSpec


@dataclass
class Order:
    names: list[str]                       # component names in step order
    late_reads: list[tuple[str, str]]      # (reader, "comp.var") that see the t+h value (soft violations)


def feedthrough_outputs(system: SystemSpec) -> dict[str, dict[str, list[str]]]:
    """component -> {output: inputs it depends on}; ``None`` dependencies mean all inputs."""
    result = {}
    for c in system.components:
        inputs = [v.name for v in c.md.modelVariables if v.causality == "input"]
        result[c.name] = {o: (inputs if d is None else d) for o, d in c.output_dependencies().items()}
    return result


def _variable_cycle(system: SystemSpec, ft, members: set[str]) -> list[str] | None:
    """A cycle of variables (output -> input via connection, input -> output via feedthrough)."""
    succ: dict[str, list[str]] = {}
    for conn in system.connections:
        if conn.src[0] in members and conn.dst[0] in members:
            succ.setdefault(f"{conn.src[0]}.{conn.src[1]}", []).append(f"{conn.dst[0]}.{conn.dst[1]}")
    for comp, outs in ft.items():
        if comp not in members:
            continue
        for o, ins in outs.items():
            for i in ins:
                succ.setdefault(f"{comp}.{i}", []).append(f"{comp}.{o}")
    color: dict[str, int] = {}
    stack: list[str] = []

    def visit(v: str):
        color[v] = 1
        stack.append(v)
        for w in succ.get(v, []):
            if color.get(w, 0) == 1:
                return stack[stack.index(w):] + [w]
            if color.get(w, 0) == 0:
                found = visit(w)
                if found:
                    return found
        stack.pop()
        color[v] = 2
        return None

    for v in list(succ):
        if color.get(v, 0) == 0:
            found = visit(v)
            if found:
                return found
    return None


def gauss_seidel_order(system: SystemSpec) -> Order:
    """Step order for Gauss-Seidel; :class:`UserError` on an algebraic loop."""
    names = [c.name for c in system.components]
    ft = feedthrough_outputs(system)
    hard: dict[str, set[str]] = {n: set() for n in names}      # node -> predecessors
    soft: dict[str, set[str]] = {n: set() for n in names}      # node -> preferred predecessors
    for conn in system.connections:
        a, out = conn.src
        b = conn.dst[0]
        if a == b:
            if ft[a].get(out):
                raise UserError(f"{system.ssd} line {conn.line}: algebraic loop: {conn} connects a "
                                "feedthrough output of a component back to its own input")
            continue
        if ft[a].get(out):
            hard[b].add(a)
        else:
            soft[a].add(b)   # b should step before a

    order: list[str] = []
    late: list[tuple[str, str]] = []
    remaining = list(names)
    while remaining:
        ready = [n for n in remaining if not (hard[n] - set(order))]
        if not ready:
            members = set(remaining)
            cycle = _variable_cycle(system, ft, members)
            if cycle:
                raise UserError(f"{system.ssd}: algebraic loop (a cycle of direct feedthrough): "
                                + " -> ".join(cycle)
                                + ". Break it with a component whose output depends only on its state, "
                                "or run with --algorithm jacobi (one sample of delay on every connection).")
            stuck = sorted(n for n in remaining if hard[n] & members)
            raise UserError(f"{system.ssd}: components {', '.join(stuck)} read each other's feedthrough "
                            "outputs, so no Gauss-Seidel order exists; run with --algorithm jacobi")
        pick = next((n for n in ready if not (soft[n] - set(order))), ready[0])
        for reader in sorted(soft[pick] - set(order)):
            late += [(reader, f"{c.src[0]}.{c.src[1]}") for c in system.connections
                     if c.src[0] == pick and c.dst[0] == reader]
        order.append(pick)
        remaining.remove(pick)
    return Order(order, late)
