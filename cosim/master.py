"""A fixed-step Gauss-Seidel co-simulation master on fmpy.

Algorithm
---------
Components are stepped in a stated order with a fixed communication step h.
Communication points are t_k = t0 + k h (computed, never accumulated). At
step k each component in turn

1. reads its inputs from the latest outputs of its sources: outputs at
   t_{k+1} for sources earlier in the order, at t_k for sources later in it;
2. advances from t_k to t_{k+1} with those inputs held constant;
3. publishes its outputs at t_{k+1}.

With the plant first and the operator and controllers after it, the plant
holds the operator's command and the controllers' forces at t_k over the
step (a zero-order hold, exact for a piecewise-constant command that switches
on the grid), and each controller sees the plant's outputs at t_{k+1}, the
freshest there are. Each component ends its initialization after the sources of its
inputs (the order of the connections, a loop entered in the stepping order), with
the inputs from them set in initialization mode (FMI's inputs at the start time: an
FMU may keep them, as the InputShaper keeps the command from t0 on). Before the
first step one pass in the stepping order sets
every input from the initial outputs, so that the outputs recorded at t0
(including direct feedthrough, such as accelerations) are consistent.

With ``algorithm="jacobi"`` every component instead reads its inputs from the
outputs at t_k, whatever the order: the fixed-step algorithm of libcosim and
ecos, one step of delay on every connection from an earlier component.

Recorded outputs at t_{k+1} are those after the step, with the inputs held
during it: an output with direct feedthrough (an acceleration) is the left
limit at t_{k+1}.

First-order hold (option ``input_extrapolation``, off by default so that the
algorithm is plain Gauss-Seidel, as in libcosim and ecos): an FMU that
declares canInterpolateInputs gets each input fed by a *continuous* output as
a ramp over the step, u(t_k + s) = u(t_k) + r s, through fmi2SetRealInput-
Derivatives: r = (u(t_{k+1}) - u(t_k)) / h, an interpolation, when the source
has already stepped (earlier in the order), else r = (u(t_k) - u(t_{k-1})) / h,
an extrapolation (r = 0 in the first step). The coupling error becomes second
order in h. Outputs of discrete variability (a piecewise-constant command) are
never ramped, so the exact zero-order hold of the operator's command is kept.
"""

from __future__ import annotations

import csv
import math
import os
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .archive import extraction_budget
from .checks import check_conversion, check_feedthrough_loops
from .fmu import CosimError, FmuComponent, RealPort
from .outputs import Part, atomic_paths
from .recording import allocate_rows
from .step_loop import CLoop, loop_unavailable


@dataclass(frozen=True)
class ComponentSpec:
    """One FMU instance: its name, its FMU file and its parameter values."""

    name: str
    fmu: Path
    parameters: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Connection:
    """``source`` output feeds ``target`` input, both ``instance.variable``.

    The input receives ``factor * output + offset`` (SSP's linear
    transformation; identity by default).
    """

    source: str
    target: str
    factor: float = 1.0
    offset: float = 0.0

    def split(self) -> tuple[tuple[str, str], tuple[str, str]]:
        return _split(self.source), _split(self.target)


def _split(qualified: str) -> tuple[str, str]:
    instance, dot, variable = qualified.partition(".")
    if not dot or not instance or not variable:
        raise CosimError(f"connection end {qualified!r}: expected 'instance.variable'")
    return instance, variable


@dataclass(frozen=True)
class System:
    """Components in Gauss-Seidel order and the connections between them."""

    components: tuple[ComponentSpec, ...]
    connections: tuple[Connection, ...] = ()


@dataclass
class Result:
    """Recorded outputs: ``time`` and one column per ``instance.variable``.

    ``parameters``: every parameter and calculated parameter of every
    component (``instance.variable`` -> value), read back from the FMUs
    after initialization: what ran, not what was asked for.
    """

    time: np.ndarray
    columns: dict[str, np.ndarray]
    units: dict[str, str]
    parameters: dict[str, float | int | str] = field(default_factory=dict)
    #: Which step loop ran: ``"c"`` or ``"python"`` (:mod:`cosim.step_loop`).
    loop: str = "python"
    #: The coupling that ran: ``"gauss-seidel"`` or ``"jacobi"``, and whether the
    #: inputs were ramped over each step (``input_extrapolation``) or held.
    algorithm: str = "gauss-seidel"
    input_ramps: bool = False

    @property
    def coupling(self) -> str:
        """The coupling in words, for a run's ``ran:`` line."""
        name = "Gauss-Seidel" if self.algorithm == "gauss-seidel" else "Jacobi"
        if self.input_ramps:
            return f"{name} with input ramps"
        held = f"{name}, inputs held"
        return f"{held} (as libcosim and ecos)" if self.algorithm == "jacobi" else held

    def __getitem__(self, name: str) -> np.ndarray:
        if name == "time":
            return self.time
        try:
            return self.columns[name]
        except KeyError:
            raise KeyError(f"no recorded column {name!r}; have {sorted(self.columns)}") from None

    def to_csv(self, path: str | Path, columns: list[str] | None = None) -> Path:
        """Write a CSV whose header gives each column's unit, e.g. ``time [s]``."""
        path = Path(path)
        with atomic_paths(path) as (part,):
            self.write_csv(part, columns)
        return path

    def write_csv(
        self,
        part: Part,
        columns: list[str] | None = None,
        chunk: int = 20000,
        comment: str | None = None,
    ) -> None:
        """:meth:`to_csv` into a :class:`cosim.outputs.Part` (renamed by its caller), in chunks.

        ``comment``: a first line ``# comment`` before the header (readers skip
        lines that start with ``#``).
        """
        names = list(self.columns) if columns is None else list(columns)
        header = ["time [s]"] + [f"{n} [{self.units.get(n, '')}]" for n in names]
        with part.open("wb") as f:
            if comment is not None:
                f.write(("# " + " ".join(str(comment).split()) + "\r\n").encode())
            f.write(_csv_line(header))
            for first in range(0, len(self.time), chunk):
                block = np.column_stack(
                    [self.time[first : first + chunk]]
                    + [self.columns[n][first : first + chunk] for n in names]
                )
                f.write(csv_rows(block))


def _csv_line(cells) -> bytes:
    """One CSV line as :mod:`csv` writes it (quoted where it must be, CRLF)."""
    import io

    text = io.StringIO()
    csv.writer(text).writerow(cells)
    return text.getvalue().encode()


def csv_rows(block: np.ndarray) -> bytes:
    """The rows of a 2-D float array as CSV lines (comma-separated, CRLF as :mod:`csv`).

    Each number is written as the shortest text that reads back as the same
    double (Python's ``repr``; orjson's Ryu formatter where every number of the
    block is finite: ten times as fast, the same digits, ``0.00001`` for
    ``1e-05``); a block with NaN or infinity is written through ``repr``
    (``nan``, ``inf``, which JSON cannot hold).
    """
    block = np.ascontiguousarray(block, dtype=np.float64)
    if block.size == 0:
        return b""
    if np.isfinite(block).all():
        import orjson

        text = orjson.dumps(block, option=orjson.OPT_SERIALIZE_NUMPY)
        # [[a,b],[c,d]] -> a,b CRLF c,d CRLF
        return text[2:-2].replace(b"],[", b"\r\n") + b"\r\n"
    return "".join(",".join(map(repr, row)) + "\r\n" for row in block.tolist()).encode()


#: Most communication steps of one run (beyond, the step count is not even exact in a double).
MAX_STEPS = 10**12


def step_count(start_time: float, stop_time: float, step_size: float) -> int:
    """n with n h = stop - start (to 1e-9 relative), or CosimError naming the bad value."""
    for name, value in (
        ("start_time", start_time),
        ("stop_time", stop_time),
        ("step_size", step_size),
    ):
        if not math.isfinite(value):
            raise CosimError(f"{name} = {value!r}: must be finite")
    if step_size <= 0.0:
        raise CosimError(f"step_size = {step_size!r} s: must be > 0")
    span = stop_time - start_time
    if span <= 0.0:
        raise CosimError(
            f"stop_time = {stop_time!r} s: must be after start_time = {start_time!r} s"
        )
    ratio = span / step_size
    if not ratio <= MAX_STEPS:
        raise CosimError(
            f"stop_time = {stop_time!r} s with step_size = {step_size!r} s: "
            f"{ratio:.3g} steps, more than {MAX_STEPS:.0e}"
        )
    n = round(ratio)
    if n < 1 or abs(n * step_size - span) > 1e-9 * max(1.0, abs(span)):
        raise CosimError(
            f"stop_time - start_time = {span!r} s is not a whole number of steps of {step_size!r} s"
        )
    return n


def communication_points(start_time: float, stop_time: float, step_size: float) -> np.ndarray:
    """t_k = t0 + k h for k = 0..n, with n h = stop - start (to 1e-9 relative)."""
    n = step_count(start_time, stop_time, step_size)
    return start_time + np.arange(n + 1) * step_size


ALGORITHMS = ("gauss-seidel", "jacobi")


def cosimulate(
    system: System,
    step_size: float,
    stop_time: float,
    start_time: float = 0.0,
    record: list[str] | None = None,
    input_extrapolation: bool = False,
    algorithm: str = "gauss-seidel",
    timings: dict | None = None,
    loop: str | None = None,
) -> Result:
    """Run ``system`` and return the recorded outputs.

    Parameters
    ----------
    system : System
        Components in Gauss-Seidel order, and connections.
    step_size : float
        Communication step h, s.
    stop_time, start_time : float
        s; stop - start must be a whole number of steps.
    record : list of str, optional
        ``instance.variable`` names to record; default: every Real output.
    input_extrapolation : bool
        Ramp continuous inputs of FMUs that can interpolate them (see the
        module docstring).
    algorithm : str
        ``"gauss-seidel"`` (default) or ``"jacobi"``.
    timings : dict, optional
        Filled with ``setup_cpu``/``setup_wall`` (loading, initialization and the
        initial exchange) and ``steps_cpu``/``steps_wall`` (the stepping loop
        alone), s: ``time.process_time`` and ``time.perf_counter`` (benchmarks);
        the set-up's CPU in parts: ``load_cpu`` (extracting or checking the FMUs,
        loading their libraries), ``instantiate_cpu`` (fmi2Instantiate, or fmi2Reset
        of a kept instance), ``initialize_cpu`` (the rest: the plan, the parameters,
        initialization, the initial exchange); ``reused`` (instances taken back
        through fmi2Reset, :func:`cosim.fmu.reuse_instances`) of ``components``;
        and ``loop``: which loop ran, with the reason when it is not the C one.
    loop : str, optional
        The step loop: ``"c"`` (:mod:`cosim.step_loop`; an error if it cannot
        be built here), ``"python"``, or ``"auto"``: the C loop, or the Python
        one when the C one is not available. Default: ``$MASTSWAY_LOOP``, else
        ``"auto"``. Both give the same numbers to the bit.

    Raises
    ------
    CosimError
        With one line naming the instance and the reason, for a missing FMU,
        a bad connection or an FMU that reports an error.
    """
    n_steps = step_count(start_time, stop_time, step_size)
    if algorithm not in ALGORITHMS:
        raise CosimError(f"algorithm {algorithm!r}: choose from {', '.join(ALGORITHMS)}")
    use_c, loop_note = choose_loop(loop)
    jacobi = algorithm == "jacobi"
    components: dict[str, FmuComponent] = {}
    clock = (time.process_time(), time.perf_counter())
    try:
        with extraction_budget():  # every component's FMU against one limit
            for spec in system.components:
                if spec.name in components:
                    raise CosimError(f"component name {spec.name!r} is used twice")
                # a kept instance through fmi2Reset, or a new one (FmuComponent.acquire)
                components[spec.name] = FmuComponent.acquire(spec.fmu, spec.name)
        plan = _plan(system, components, record, input_extrapolation, jacobi)
        for spec in system.components:
            components[spec.name].begin_initialization(start_time, stop_time, spec.parameters)
        _initial_inputs(plan, components)
        parameters = {
            f"{name}.{variable}": value
            for name, component in components.items()
            for variable, value in component.parameter_values().items()
        }
        # Column 0 is time; large runs go to disk (cosim.recording).
        data = allocate_rows(
            n_steps + 1,
            1 + len(plan.recorded),
            f"stop_time = {stop_time!r} s, step_size = {step_size!r} s",
        )
        latest, start, older = plan.latest, plan.start, plan.older
        steps = tuple(
            (
                target.component,
                target.port,
                target.values_from,
                target.rates,
                target.rates_from,
                target.read,
            )
            for target in plan.targets
        )
        for component, port in plan.reads:
            component.get_port(port)
        for target in plan.targets:  # consistent initial outputs (see module docstring)
            if target.port is not None:
                target.values_from(latest)
                target.component.set_port(target.port)
            if target.read is not None:
                target.component.get_port(target.read)
        recorded = plan.recorded_index
        # the ndarray method and 1-D views: numpy's np.take wrapper and 2-D
        # indexing cost more per step than the copies themselves
        take, times, rows = latest.take, data[:, 0], data[:, 1:]
        times[0] = start_time
        take(recorded, out=rows[0], mode="clip")
        if use_c:
            stepper = plan.c_loop(data, jacobi)
        if timings is not None:
            stepping = (time.process_time(), time.perf_counter())
            load = sum(c.setup_cpu.get("load", 0.0) for c in components.values())
            instantiate = sum(c.setup_cpu.get("instantiate", 0.0) for c in components.values())
            timings.update(
                setup_cpu=stepping[0] - clock[0],
                setup_wall=stepping[1] - clock[1],
                load_cpu=load,
                instantiate_cpu=instantiate,
                # the rest of the set-up: the plan, every initialization, the first exchange
                initialize_cpu=stepping[0] - clock[0] - load - instantiate,
                reused=sum(c.reused for c in components.values()),
                components=len(components),
                loop=loop_note,
            )
        if use_c:
            stepper.run(n_steps, start_time, step_size)
        else:
            for k in range(n_steps):
                t = start_time + k * step_size
                older, start = start, older  # outputs at t_{k-1} (unused while k = 0)
                start[:] = latest  # outputs at t_k
                source = start if jacobi else latest
                for component, target_port, values_from, rates, rates_from, read in steps:
                    if target_port is not None:
                        values_from(source, start)
                        component.set_port(target_port)
                        if rates is not None:
                            rates_from(source, start, older, step_size, k > 0)
                            component.set_port_derivatives(rates)
                    component.step(t, step_size)
                    if read is not None:
                        component.get_port(read)
                times[k + 1] = start_time + (k + 1) * step_size
                take(recorded, out=rows[k + 1], mode="clip")
        if timings is not None:
            timings.update(
                steps_cpu=time.process_time() - stepping[0],
                steps_wall=time.perf_counter() - stepping[1],
            )
    finally:
        for component in components.values():
            component.release()  # kept for the next run (cosim.fmu.reuse_instances) or closed
    columns = {f"{c}.{v}": data[:, i + 1] for i, (c, v) in enumerate(plan.recorded)}
    return Result(
        data[:, 0],
        columns,
        plan.units,
        parameters,
        "c" if use_c else "python",
        algorithm,
        bool(input_extrapolation) and any(t.rates is not None for t in plan.targets),
    )


#: The values of ``cosimulate``'s ``loop`` (and of ``$MASTSWAY_LOOP``).
LOOPS = ("auto", "c", "python")


def choose_loop(loop: str | None = None) -> tuple[bool, str]:
    """Whether the C step loop runs, and what a run's ``loop`` timing says.

    ``loop``: one of :data:`LOOPS`, default ``$MASTSWAY_LOOP`` or ``"auto"``.
    """
    source = "loop"
    if loop is None:
        loop, source = os.environ.get("MASTSWAY_LOOP") or "auto", "MASTSWAY_LOOP"
    if loop not in LOOPS:
        raise CosimError(f"{source} = {loop!r}: choose from {', '.join(LOOPS)}")
    if loop == "python":
        return False, "python"
    reason = loop_unavailable()
    if reason is None:
        return True, "c"
    if loop == "c":
        raise CosimError(f"{source} = 'c': the C step loop is not available: {reason}")
    return False, f"python (the C step loop is not available: {reason})"


class _Target:
    """One component's inputs as arithmetic on the master's value vectors.

    The outputs every component reads are one float64 vector (``_Plan.latest``,
    slices per component that fmi2GetReal writes into). Each input is
    ``factor * source + offset`` of one entry, computed with Python floats in
    the order the module docstring states, into the component's :class:`RealPort`.
    """

    def __init__(self, component: FmuComponent, read, inputs, ramped_rates):
        self.component = component
        self.read = read  # RealPort of its outputs (a slice of latest), or None
        # inputs: (ref, (source index, factor, offset, interpolated)), in input order
        self.port: RealPort | None = None
        self.rates: RealPort | None = None
        if inputs:
            self.port = component.real_port([ref for ref, _ in inputs])
            self.values = self.port.values
            self.plain = tuple(
                (j, i, f, o) for j, (_, (i, f, o, interp)) in enumerate(inputs) if not interp
            )
            self.interpolated = tuple(
                (j, i, f, o) for j, (_, (i, f, o, interp)) in enumerate(inputs) if interp
            )
        if ramped_rates:
            # ramped_rates: (ref, source index, factor, interpolated), in input order
            self.rates = component.real_port([ref for ref, *_ in ramped_rates])
            self.rate_terms = tuple(
                (r, i, f, interp) for r, (_, i, f, interp) in enumerate(ramped_rates)
            )

    def values_from(self, source: np.ndarray, start: np.ndarray | None = None) -> None:
        """Input values from ``source`` (the latest outputs, or with Jacobi those at
        t_k); with ``start`` (outputs at t_k), a ramped input whose source has
        stepped takes its value at t_k."""
        values, at = self.values, source.item
        for j, i, f, o in self.plain:
            values[j] = f * at(i) + o
        if self.interpolated:
            at = at if start is None else start.item
            for j, i, f, o in self.interpolated:
                values[j] = f * at(i) + o

    def rates_from(self, source, start, older, step_size: float, have_older: bool) -> None:
        """Input rates: interpolated (source stepped) or extrapolated from t_{k-1}."""
        assert self.rates is not None  # only bound for a target with ramped inputs
        rates = self.rates.values
        get, at_start, at_older = source.item, start.item, older.item
        for r, i, f, interp in self.rate_terms:
            if interp:
                rates[r] = f * (get(i) - at_start(i)) / step_size
            elif have_older:
                rates[r] = f * (get(i) - at_older(i)) / step_size
            else:
                rates[r] = 0.0


def _initial_inputs(plan: _Plan, components: dict[str, FmuComponent]) -> None:
    """End every component's initialization, sources first, each with its inputs at the
    start time set in initialization mode from the sources that have ended theirs.

    FMI gives an input's value at the start time in initialization mode: an FMU that
    keeps it (the InputShaper's command from the start time on, the WheelEncoder's
    count origin) takes it when initialization ends. So the components end it in the
    order of the connections (:func:`initialization_order`: a source before what it
    feeds, wherever the two are in the stepping order; a loop is entered in the
    stepping order), as libcosim and ecos give every input its source's start value;
    a source's outputs are read only once it has ended its initialization (its
    parameters checked, a refusal in the line of that end).
    """
    done = set()
    for name in initialization_order(plan, list(components)):
        component = components[name]
        refs, values = [], []
        for (src, out), (f, o), ref in zip(
            plan.inputs[name], plan.transforms[name], plan.input_refs[name]
        ):
            if src in done:
                refs.append(ref)
                values.append(f * components[src].get(out) + o)
        if refs:
            component.set_reals(refs, values)
        component.end_initialization()
        done.add(name)


def initialization_order(plan: _Plan, order: list[str]) -> list[str]:
    """The components, each after the sources of its inputs (a topological order of the
    connections); where a loop leaves none without a pending source, the first left in
    the stepping order ``order`` goes next."""
    sources = {name: {src for src, _ in plan.inputs[name]} - {name} for name in order}
    left, out = list(order), []
    while left:
        ready = next((n for n in left if not (sources[n] & set(left))), left[0])
        out.append(ready)
        left.remove(ready)
    return out


#: Plans of runs whose instances were kept (:func:`cosim.fmu.reuse_instances`), for the
#: next run on the same instances: (component names, their ids, the connections, what
#: is recorded, ramps, Jacobi) -> (the instances, the plan).
_PLANS: dict[tuple, tuple[tuple[FmuComponent, ...], _Plan]] = {}
#: Most plans kept.
MAX_PLANS = 16


def _plan(system, components, record, input_extrapolation, jacobi) -> _Plan:
    """The plan of ``system`` on ``components``: a new one, or, when every instance was
    taken back through fmi2Reset and the last run on these very instances had the same
    connections, recording and coupling, that run's plan with every value it holds set
    to zero, as a new plan has them (:meth:`_Plan.clear`): the value references, the
    checks of the connections and the C loop's tables are those of the same FMUs."""
    from .fmu import reusing_instances

    if not reusing_instances():
        _PLANS.clear()
        return _Plan(system, components, record, input_extrapolation, jacobi)
    instances = tuple(components.values())
    key = (
        tuple(components),
        tuple(id(c) for c in instances),
        system.connections,
        None if record is None else tuple(record),
        bool(input_extrapolation),
        bool(jacobi),
    )
    kept = _PLANS.get(key)
    if (
        kept is not None
        and all(c.reused and not c._closed for c in instances)
        and len(kept[0]) == len(instances)
        and all(a is b for a, b in zip(kept[0], instances))
    ):
        kept[1].clear()
        return kept[1]
    plan = _Plan(system, components, record, input_extrapolation, jacobi)
    _PLANS.pop(key, None)
    _PLANS[key] = (instances, plan)
    while len(_PLANS) > MAX_PLANS:
        _PLANS.pop(next(iter(_PLANS)))
    return plan


class _Plan:
    """Value references resolved once: what each component reads and writes."""

    def __init__(
        self,
        system: System,
        components: dict[str, FmuComponent],
        record,
        input_extrapolation: bool = False,
        jacobi: bool = False,
    ):
        self.components = components
        # Per target: positions (in its input list) of inputs to extrapolate.
        self.ramped: dict[str, list[int]] = {name: [] for name in components}
        self.order = {name: i for i, name in enumerate(components)}
        if record is None:
            recorded = [
                (name, v.name)
                for name, c in components.items()
                for v in c.model_description.modelVariables
                if v.causality == "output" and v.type == "Real"
            ]
        else:
            recorded = [_split(r) for r in record]
        self.recorded = recorded
        needed: dict[str, list[str]] = {name: [] for name in components}
        self.inputs: dict[str, list[tuple[str, str]]] = {name: [] for name in components}
        self.input_refs: dict[str, list[int]] = {name: [] for name in components}
        self.transforms: dict[str, list[tuple[float, float]]] = {name: [] for name in components}
        seen_targets = set()
        for conn in system.connections:
            (src, out), (dst, inp) = conn.split()
            for inst in (src, dst):
                if inst not in components:
                    raise CosimError(
                        f"connection {conn.source} -> {conn.target}: no component {inst!r}"
                    )
            src_var = components[src].variable(out)
            dst_var = components[dst].variable(inp)
            if src_var.causality != "output":
                raise CosimError(f"connection source {conn.source} is not an output")
            if dst_var.causality != "input":
                raise CosimError(f"connection target {conn.target} is not an input")
            if src_var.type != dst_var.type:
                raise CosimError(
                    f"connection {conn.source} -> {conn.target}: type "
                    f"{src_var.type} does not match {dst_var.type}"
                )
            check_conversion(
                f"connection {conn.source} -> {conn.target}",
                src_var,
                components[src].model_description,
                dst_var,
                components[dst].model_description,
                conn.factor,
                conn.offset,
            )
            if conn.target in seen_targets:
                raise CosimError(f"input {conn.target} is connected twice")
            seen_targets.add(conn.target)
            if (
                input_extrapolation
                and components[dst].can_interpolate_inputs
                and src_var.variability == "continuous"
                and src_var.type == "Real"
            ):
                self.ramped[dst].append(len(self.inputs[dst]))
            self.inputs[dst].append((src, out))
            self.transforms[dst].append((conn.factor, conn.offset))
            self.input_refs[dst].extend(components[dst].value_references([inp]))
        check_feedthrough_loops(
            {n: c.model_description for n, c in components.items()},
            [c.split() for c in system.connections],
        )
        for inst, var in recorded:
            if inst not in components:
                raise CosimError(f"recorded variable {inst}.{var}: no component {inst!r}")
            components[inst].variable(var)
        for sources in self.inputs.values():
            for src, out in sources:
                needed[src].append(out)
        for inst, var in recorded:
            needed[inst].append(var)
        self.read_names = {name: list(dict.fromkeys(vars_)) for name, vars_ in needed.items()}
        self.read_refs = {
            name: components[name].value_references(vars_)
            for name, vars_ in self.read_names.items()
        }
        self.position = {
            name: {v: i for i, v in enumerate(vars_)} for name, vars_ in self.read_names.items()
        }
        self.units = {f"{c}.{v}": (components[c].variable(v).unit or "") for c, v in recorded}
        # One vector of every value read, a slice per component (fmi2GetReal writes it).
        offsets, size = {}, 0
        for name in components:
            offsets[name] = size
            size += len(self.read_refs[name])
        self.latest = np.zeros(size)
        self.start = np.zeros(size)  # outputs at t_k
        self.older = np.zeros(size)  # outputs at t_{k-1}

        def index(src: str, out: str) -> int:
            return offsets[src] + self.position[src][out]

        self.reads, self.targets = [], []
        for name, component in components.items():
            refs = self.read_refs[name]
            read = None
            if refs:
                view = self.latest[offsets[name] : offsets[name] + len(refs)]
                read = component.real_port(refs, view)
                self.reads.append((component, read))
            inputs, ramped_rates = [], []
            ramped = set(self.ramped[name])
            for j, ((src, out), (f, o), ref) in enumerate(
                zip(self.inputs[name], self.transforms[name], self.input_refs[name])
            ):
                # Gauss-Seidel: a ramped input whose source has stepped interpolates
                interp = j in ramped and not jacobi and self.order[src] < self.order[name]
                inputs.append((ref, (index(src, out), f, o, interp)))
                if j in ramped:
                    ramped_rates.append((ref, index(src, out), f, interp))
            self.targets.append(
                _Target(component, read, inputs, ramped_rates if input_extrapolation else [])
            )
        self.recorded_index = np.array([index(c, v) for c, v in recorded], dtype=np.intp)
        self._c_loop: CLoop | None = None

    def clear(self) -> None:
        """Every value the plan holds back to zero, as in a new plan: the outputs read,
        at t_k and t_{k-1}, and each component's inputs and input rates."""
        for vector in (self.latest, self.start, self.older):
            vector.fill(0.0)
        for target in self.targets:
            for port in (target.port, target.rates):
                if port is not None:
                    port.values.fill(0.0)

    def c_loop(self, rows: np.ndarray, jacobi: bool) -> CLoop:
        """The C loop over this plan recording into ``rows`` (its tables made once)."""
        if self._c_loop is None or self._c_loop.jacobi != jacobi:
            self._c_loop = CLoop(self, rows, jacobi)
        else:
            self._c_loop.record_into(rows)
        return self._c_loop
