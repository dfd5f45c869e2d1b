"""Checks of a system before it runs: unit conversions and algebraic loops.

Both read only the FMUs' model descriptions (fmpy's
:class:`~fmpy.model_description.ModelDescription`), so the SSP reader and
the master call them before anything is instantiated.

Unit conversions
----------------
A connection from output ``a`` to input ``b`` hands the input
``u_b = factor * y_a + offset`` (SSP's LinearTransformation, identity by
default). With each unit's definition in its own model description,
``value_SI = f * value + o`` (FMI 2.0 BaseUnit ``factor``, ``offset``), the
connection is consistent exactly when both units have the same SI exponents
(kg, m, s, A, K, mol, cd, rad) and

.. math:: \\mathrm{factor} = f_a / f_b, \\qquad \\mathrm{offset} = (o_a - o_b) / f_b,

so that the physical quantity is unchanged. Anything else (a length into a
velocity input behind any factor, or a factor that is not the conversion) is
refused. Tolerance: the factor to 1e-12 relative (a double's rounding of a
conversion factor), the offset to 1e-12 of its scale; 1.0000001 fails.

Algebraic loops
---------------
An output depends directly on an input when the model description's
``ModelStructure/Outputs`` lists that input among its dependencies (no
``dependencies`` attribute means: on every input, FMI 2.0 section 2.2.8).
A cycle output -> input (a connection) -> output (direct dependency) -> ...
is an algebraic loop: a fixed-step master would resolve it with a delay it
does not state, so it is refused, naming the loop.
"""

from __future__ import annotations

import math

from .errors import CosimError

_EXPONENTS = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


def unit_of(variable) -> str | None:
    """A variable's unit, its own or its declared type's."""
    unit = getattr(variable, "unit", None)
    if unit is None and getattr(variable, "declaredType", None) is not None:
        unit = getattr(variable.declaredType, "unit", None)
    return unit or None


def base_unit(unit: str | None, description):
    """(exponents, factor, offset) of ``unit`` from ``description``'s UnitDefinitions.

    None when the unit is not defined there (or is None).
    """
    if unit is None:
        return None
    for u in getattr(description, "unitDefinitions", None) or ():
        if u.name == unit:
            b = u.baseUnit
            if b is None:
                return (0,) * len(_EXPONENTS), 1.0, 0.0
            exps = tuple(int(getattr(b, k, 0) or 0) for k in _EXPONENTS)
            factor = float(
                getattr(b, "factor", 1.0) if getattr(b, "factor", None) is not None else 1.0
            )
            offset = float(getattr(b, "offset", 0.0) or 0.0)
            return exps, factor, offset
    return None


def _dims(exps) -> str:
    parts = [f"{k}^{e}" for k, e in zip(_EXPONENTS, exps) if e]
    return " ".join(parts) or "dimensionless"


def check_conversion(
    what: str, source, source_md, target, target_md, factor: float = 1.0, offset: float = 0.0
) -> None:
    """Refuse a connection whose transformation is not its unit conversion (module doc)."""
    if not (math.isfinite(factor) and math.isfinite(offset)):
        raise CosimError(f"{what}: factor {factor!r} and offset {offset!r} must be finite")
    ua, ub = unit_of(source), unit_of(target)
    if getattr(source, "type", "Real") != "Real":
        if factor != 1.0 or offset != 0.0:
            raise CosimError(f"{what}: a transformation on a {source.type} connection")
        return
    da, db = base_unit(ua, source_md), base_unit(ub, target_md)
    if da is None or db is None:
        if (ua or "") != (ub or ""):
            missing = ua if da is None else ub
            raise CosimError(
                f"{what}: unit {ua} does not match {ub} and unit {missing} has no "
                "definition (UnitDefinitions) to convert it"
            )
        expected_factor, expected_offset = 1.0, 0.0
    else:
        (ea, fa, oa), (eb, fb, ob) = da, db
        if ea != eb:
            raise CosimError(
                f"{what}: unit {ua} ({_dims(ea)}) does not convert to {ub} ({_dims(eb)})"
            )
        if fb == 0.0 or not math.isfinite(fa / fb):
            raise CosimError(f"{what}: unit {ub} has a base-unit factor of {fb!r}")
        expected_factor, expected_offset = fa / fb, (oa - ob) / fb
    if not math.isclose(factor, expected_factor, rel_tol=1e-12, abs_tol=0.0):
        raise CosimError(
            f"{what}: factor {factor!r} is not the conversion from {ua} to {ub} "
            f"({expected_factor!r})"
        )
    scale = max(abs(expected_offset), abs(expected_factor), 1.0)
    if abs(offset - expected_offset) > 1e-12 * scale:
        raise CosimError(
            f"{what}: offset {offset!r} is not the conversion from {ua} to {ub} "
            f"({expected_offset!r})"
        )


def direct_dependencies(description) -> dict[str, set[str]]:
    """Output name -> names of the inputs it depends on directly."""
    inputs = {v.name for v in description.modelVariables if v.causality == "input"}
    out: dict[str, set[str]] = {}
    listed = {}
    for unknown in getattr(description, "outputs", None) or ():
        listed[unknown.variable.name] = unknown.dependencies
    for v in description.modelVariables:
        if v.causality != "output":
            continue
        deps = listed.get(v.name)
        out[v.name] = set(inputs) if deps is None else {d.name for d in deps if d.name in inputs}
    return out


#: Loops of the project's own FMUs that the master's Gauss-Seidel order resolves with
#: one step of delay on the later component's output, validated against the monolithic
#: linear model (README, "Accuracy against the monolithic linear model": first order in h,
#: second with the first-order hold): the proof-mass actuator's tip force depends on the
#: tip acceleration, which depends on the tip force. Connections as (model identifier,
#: output, model identifier, input).
VALIDATED_LOOP_CONNECTIONS = frozenset(
    edge
    for plant in ("LumpedPlant", "ContinuousPlant")
    for edge in (
        (plant, "tip_acceleration", "ProofMassActuator", "tip_acceleration"),
        ("ProofMassActuator", "tip_force", plant, "tip_force"),
    )
)


def _identifier(md) -> str | None:
    cs = getattr(md, "coSimulation", None)
    return getattr(cs, "modelIdentifier", None)


def check_feedthrough_loops(descriptions: dict, connections, allow: bool = False) -> None:
    """Refuse an algebraic loop (module docstring), naming it.

    ``descriptions``: instance -> model description; ``connections``:
    ((src, output), (dst, input)) pairs. A strongly connected group of
    outputs whose connections all belong to
    :data:`VALIDATED_LOOP_CONNECTIONS` is accepted; so is every loop with
    ``allow``.
    """
    if allow:
        return
    deps = {name: direct_dependencies(md) for name, md in descriptions.items()}
    ident = {name: _identifier(md) for name, md in descriptions.items()}
    # Graph on outputs: (src, out) -> (dst, out2), through input inp of dst that out2 needs.
    edges: dict[tuple, list[tuple[tuple, str]]] = {}
    for (src, out), (dst, inp) in connections:
        for out2, inputs in sorted(deps.get(dst, {}).items()):
            if inp in inputs:
                edges.setdefault((src, out), []).append(((dst, out2), inp))
    for group in _strongly_connected(edges):
        inner = [(a, b, inp) for a in group for b, inp in edges.get(a, ()) if b in group]
        if not inner:
            continue
        validated = all(
            (ident.get(a[0]), a[1], ident.get(b[0]), inp) in VALIDATED_LOOP_CONNECTIONS
            for a, b, inp in inner
        )
        if not validated:
            raise CosimError(
                "algebraic loop of direct feedthrough: " + _describe_cycle(group, edges)
            )


def _strongly_connected(edges) -> list[set]:
    """Tarjan's strongly connected components (iterative)."""
    nodes = set(edges) | {b for out in edges.values() for b, _ in out}
    index, low, on, stack, groups, counter = {}, {}, set(), [], [], [0]
    for root in sorted(nodes):
        if root in index:
            continue
        work = [(root, iter(edges.get(root, ())))]
        index[root] = low[root] = counter[0]
        counter[0] += 1
        stack.append(root)
        on.add(root)
        while work:
            node, children = work[-1]
            step = next(children, None)
            if step is not None:
                child = step[0]
                if child not in index:
                    index[child] = low[child] = counter[0]
                    counter[0] += 1
                    stack.append(child)
                    on.add(child)
                    work.append((child, iter(edges.get(child, ()))))
                elif child in on:
                    low[node] = min(low[node], index[child])
                continue
            work.pop()
            if work:
                parent = work[-1][0]
                low[parent] = min(low[parent], low[node])
            if low[node] == index[node]:
                group = set()
                while True:
                    x = stack.pop()
                    on.discard(x)
                    group.add(x)
                    if x == node:
                        break
                groups.append(group)
    return groups


def _describe_cycle(group: set, edges) -> str:
    """One cycle inside ``group`` as text: a.y -> b.u -> b.z -> a.v -> a.y."""
    start = min(group)
    # breadth-first search back to start within the group
    previous: dict = {start: None}
    frontier = [start]
    found: tuple | None = None
    while frontier and found is None:
        nxt = []
        for node in frontier:
            for child, inp in edges.get(node, ()):
                if child not in group:
                    continue
                if child == start:
                    found = (node, inp)
                    break
                if child not in previous:
                    previous[child] = (node, inp)
                    nxt.append(child)
            if found:
                break
        frontier = nxt
    chain = []  # (node, input used to reach the next node)
    assert found is not None  # the group is a strongly connected component: a cycle exists
    node, inp = found
    chain.append((node, inp))
    while previous[node] is not None:
        node, inp = previous[node]
        chain.append((node, inp))
    chain.reverse()  # start first
    parts = []
    for i, (node, inp) in enumerate(chain):
        following = chain[i + 1][0] if i + 1 < len(chain) else start
        parts.append(f"{node[0]}.{node[1]} -> {following[0]}.{inp}")
    return " -> ".join(parts) + f" -> {start[0]}.{start[1]}"
