"""Ordering: the Gauss-Seidel step order from the FMUs' declared output dependencies.

Timing convention of every component (see :mod:`aicosim.facade`): in
``doStep(t, h)`` a component reads its inputs as values at ``t``.  An output
that *depends* on inputs (direct feedthrough, listed in
``ModelStructure/Outputs/Unknown/@dependencies``) is computed from them and
held over ``[t, t+h)``; an output with ``dependencies=""`` is a function of
the state and, after the step, is the value at ``t+h``.

In Gauss-Seidel stepping (:mod:`aicosim.stepping`) every connection from a
state output is therefore latched at the start of the macro step: all its
readers see the value at ``t``, whatever the order.  Only feedthrough
connections constrain the order: if B reads a feedthrough output of A, A must
step before B.  A cycle of such constraints through feedthrough variables is
an **algebraic loop** and an error naming the variables of the cycle; a cycle
between components whose variables do not form one (each component would have
to step twice) is an error too, with the advice to use Jacobi.  Components
without constraints between them keep their SSD order.

For the usual digital loop (controller with feedthrough ``u(r, y)``, plant
with state output ``y``) this gives controller-before-plant: ``u_k`` is
computed from ``y_k`` and applied over ``[t_k, t_k+1)``, with no extra delay.
Jacobi stepping (every component reads the values of the previous macro step)
needs no order and adds one sample of delay to every feedthrough connection.
"""
from __future__ import annotations

from aicosim.errors import UserError
from aicosim.loading import SystemSpec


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


def gauss_seidel_order(system: SystemSpec) -> list[str]:
    """Component names in Gauss-Seidel step order; :class:`UserError` on an algebraic loop."""
    names = [c.name for c in system.components]
    ft = feedthrough_outputs(system)
    hard: dict[str, set[str]] = {n: set() for n in names}      # node -> predecessors
    for conn in system.connections:
        a, out = conn.src
        b = conn.dst[0]
        if not ft[a].get(out):
            continue                    # a state output: latched at the start of the step
        if a == b:
            raise UserError(f"{system.ssd} line {conn.line}: algebraic loop: {conn} connects a "
                            "feedthrough output of a component back to its own input")
        hard[b].add(a)

    order: list[str] = []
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
        order.append(ready[0])
        remaining.remove(ready[0])
    return order


def is_state_connection(system: SystemSpec, conn, ft=None) -> bool:
    """True if the connection starts at an output that depends on no input."""
    ft = feedthrough_outputs(system) if ft is None else ft
    return not ft[conn.src[0]].get(conn.src[1])
