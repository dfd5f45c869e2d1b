"""The Python API: one variant, run for one scenario, as ``cosim run`` runs it.

>>> from cosim import simulate
>>> sim = simulate("dashpot_scheduled", fork_height="250in", payload="1000lb",
...                drive_lag="100ms", stop=15)                        # doctest: +SKIP
>>> sim.metrics["residual_percent_of_braking"]                        # doctest: +SKIP
>>> sim["plant.deflection"]           # numpy arrays; sim.to_dataframe() with pandas

:func:`simulate` is what ``cosim run --variant`` calls, so the two give the
same numbers bit for bit; ``metrics`` has the keys of ``cosim run --json``.

:func:`simulate_into` and :func:`run_archive` are ``cosim run``: a variant or an
archive run into its own folder under ``--out`` (:mod:`cosim.run_outputs`), the
CSV and the figure written together; :func:`export` is ``cosim export``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .fmu import WARNINGS, CosimError
from .scenarios import Scenario, check_acting, folder_tag, what_ran
from .variants import DEFAULT_BUILD_DIR, Run, Variant, load_variant, run_variant

__all__ = [
    "ArchiveRun",
    "Simulation",
    "export",
    "prepare",
    "run_archive",
    "simulate",
    "simulate_into",
]


@dataclass
class Simulation:
    """A finished run: what ran (read back from the FMUs), its metrics and its signals."""

    variant: Variant
    scenario: Scenario
    run: Run
    ran: dict
    overrides: dict
    warnings: list[str] = field(default_factory=list)

    @property
    def name(self) -> str:
        """The run's name: the variant and what the scenario changed (``h250in_...``)."""
        tag = folder_tag(self.ran, self.scenario)
        return self.variant.name + (f"-{tag}" if tag else "")

    @property
    def time(self) -> np.ndarray:
        """Communication points, s."""
        return self.run.result.time

    @property
    def columns(self) -> dict[str, np.ndarray]:
        """Every recorded output, ``instance.variable`` -> values (SI)."""
        return self.run.result.columns

    def __getitem__(self, name: str) -> np.ndarray:
        return self.run.result[name]

    @property
    def metrics(self) -> dict:
        """The figures of merit, the keys of ``cosim run --json``."""
        return report(self)

    def to_dataframe(self):
        """The signals as a pandas DataFrame indexed by time (needs pandas)."""
        try:
            import pandas as pd
        except ImportError:
            raise CosimError("to_dataframe needs pandas (pip install pandas)") from None
        frame = pd.DataFrame(self.columns, index=pd.Index(self.time, name="time"))
        return frame


def report(sim: Simulation) -> dict:
    """The JSON of ``cosim run --json``: the run, what ran, its metrics, per stop."""
    metrics = sim.run.metrics
    return {
        "variant": sim.variant.name,
        "step_size": float(sim.time[1] - sim.time[0]),
        "stop_time": float(sim.time[-1]),
        **metrics.as_dict(),
        "stops": [dict(s) for s in metrics.stops],
        "ran": sim.ran,
        "scenario": sim.scenario.as_dict(),
        "warnings": list(sim.warnings),
    }


def prepare(
    variant: str | Path | Variant,
    scenario: Scenario,
    overrides: dict | None = None,
    plant: str = "LumpedPlant",
    what: str = "--set",
) -> tuple[Variant, dict]:
    """The variant with ``plant`` and every parameter value the run sets.

    The scenario's values (:meth:`Scenario.overrides`), then ``overrides``
    (``--set``; ``what`` names them in messages), refused where the scenario owns
    them, they would not act or are not of the parameter's type
    (:func:`cosim.scenarios.check_acting`).
    """
    chosen = load_variant(variant) if not isinstance(variant, Variant) else variant
    chosen = chosen.with_plant(plant)
    owned = scenario.overrides(chosen)
    user = dict(overrides or {})
    check_acting(chosen, user, owned, what)
    merged = {**owned, **user}
    _check_command_ends_at_rest(chosen, scenario, merged, what)
    return chosen, merged


def _check_command_ends_at_rest(variant: Variant, scenario: Scenario, merged: dict, what: str):
    """Refuse an Operator command that does not leave the truck at rest (a ``--set`` of
    its go-stop, as a table is at ``--manoeuvre``): its last move has no stop to score."""
    from mastsway.parameters import ParameterError

    from .scenarios import check_ends_at_rest

    operator = next((n for n, m, _ in variant.components if m == "Operator"), None)
    if operator is None:
        return
    try:
        command = variant.manoeuvre(merged)
    except ParameterError:
        return  # a bad value: the Operator FMU refuses it with its own line
    # vehicle_mass, which the scenario sets, does not change the command
    keys = [k for k in merged if k.startswith(f"{operator}.") and not k.endswith(".vehicle_mass")]
    if scenario.manoeuvre is not None:
        shown = f"--manoeuvre {scenario.manoeuvre.name}"
    elif keys:
        shown = f"the manoeuvre of {what} {', '.join(keys)}"
    else:
        shown = f"variant {variant.name}'s manoeuvre"
    check_ends_at_rest(command, shown)


def simulate(
    variant: str | Path | Variant = "dashpot_scheduled",
    *,
    fork_height: str | None = None,
    payload: str | None = None,
    drive_lag: str | None = None,
    design_fork_height: str | None = None,
    design_payload: str | None = None,
    manoeuvre=None,
    parameters: str | None = None,
    set: dict | None = None,
    plant: str = "LumpedPlant",
    step: float = 1e-3,
    stop: float = 30.0,
    build: str | Path | None = None,
    algorithm: str = "gauss-seidel",
    zero_order_hold: bool = False,
    scenario: Scenario | None = None,
) -> Simulation:
    """Co-simulate ``variant`` for a scenario given in units.

    Parameters
    ----------
    variant : str, path or Variant
        A shipped variant's name (``cosim list``) or a TOML file.
    fork_height, payload, drive_lag, design_fork_height, design_payload : str
        With their unit: ``"250in"``, ``"6.35m"``; ``"1000lb"``, ``"453kg"``;
        ``"100ms"``, ``"0.1s"``. The design point is what the scheduled
        components are told (default: the truck's).
    manoeuvre : str, path, Manoeuvre or CommandTable
        ``seed`` (default), ``harsh``, ``double``, ``warehouse``, ``jerk_limited``,
        ``joystick``, ``inching``, or a CSV
        table of time [s], acceleration [m/s2].
    parameters : str
        A named parameter set (``h180in_load0lb``): its fork height and load.
    set : dict
        ``instance.parameter`` -> value, on top (refused if the scenario owns it
        or it would not act).
    plant : str
        ``LumpedPlant`` or ``ContinuousPlant``.
    step, stop : float
        Communication step and stop time, s.
    build : path
        The folder of the FMUs (default: the repository's ``build/``).
    scenario : Scenario
        Instead of the separate values.

    Raises
    ------
    CosimError
        One line naming a bad or ineffective value, or the FMU that failed.
    """
    _check_arguments(
        step=step,
        stop=stop,
        set=set,
        plant=plant,
        algorithm=algorithm,
        zero_order_hold=zero_order_hold,
        parameters=parameters,
        scenario=scenario,
    )
    if scenario is None:
        scenario = Scenario.from_options(
            fork_height, payload, drive_lag, design_fork_height, design_payload, manoeuvre
        )
    if parameters is not None:
        if scenario.gives_point:
            raise CosimError(
                f"--parameters {parameters}: a parameter set is a fork height and a load; "
                "give either it or --fork-height/--payload"
            )
        scenario = _with_point(scenario, Scenario.from_parameter_set(parameters))
    chosen, overrides = prepare(variant, scenario, set, plant)
    before = dict(WARNINGS)
    run = run_variant(
        chosen,
        step,
        stop,
        DEFAULT_BUILD_DIR if build is None else build,
        overrides,
        input_extrapolation=not zero_order_hold,
        algorithm=algorithm,
    )
    models = {name: model for name, model, _ in chosen.components}
    ran = what_ran(
        models,
        run.result.parameters,
        scenario,
        run.result.coupling,
        stop_time=float(run.result.time[-1]),
    )
    warnings = _new_warnings(before)
    return Simulation(chosen, scenario, run, ran, overrides, warnings)


def _check_arguments(**arguments) -> None:
    """Refuse an argument of :func:`simulate` of the wrong type, in one CosimError naming it.

    (The values themselves are checked where they act: a step the FMUs refuse, an
    unknown plant or parameter.)
    """
    from collections.abc import Mapping

    def refuse(name: str, expected: str) -> None:
        shown = repr(arguments[name])
        shown = shown if len(shown) <= 60 else shown[:60] + "..."
        raise CosimError(f"simulate({name}={shown}): {expected}")

    for name in ("step", "stop"):
        value = arguments[name]
        if not (isinstance(value, (int, float)) and not isinstance(value, bool)):
            refuse(name, "a number of seconds, e.g. 1e-3 (not text)")
    given = arguments["set"]
    if given is not None:
        if not isinstance(given, Mapping):
            refuse("set", "a dict of 'instance.parameter' -> value")
        for key in given:
            if not (isinstance(key, str) and "." in key):
                refuse("set", f"its key {key!r} is not 'instance.parameter' text")
    for name in ("plant", "algorithm"):
        if not isinstance(arguments[name], str):
            refuse(name, "text")
    if arguments["parameters"] is not None and not isinstance(arguments["parameters"], str):
        refuse("parameters", "a parameter set's name, e.g. 'h180in_load0lb'")
    if not isinstance(arguments["zero_order_hold"], bool):
        refuse("zero_order_hold", "True or False")
    if arguments["scenario"] is not None and not isinstance(arguments["scenario"], Scenario):
        refuse("scenario", "a cosim.scenarios.Scenario")


def _with_point(scenario: Scenario, point: Scenario) -> Scenario:
    from dataclasses import replace

    return replace(
        scenario, fork_height=point.fork_height, payload=point.payload, origin=point.origin
    )


def _new_warnings(before: dict) -> list[str]:
    """The FMU warnings logged since ``before`` (a copy of cosim.fmu.WARNINGS)."""
    lines = []
    for (name, message), n in WARNINGS.items():
        count = n - before.get((name, message), 0)
        if count > 0:
            text = f"{name}: {' '.join(message.split())}"
            lines.append(text + (f" ({count} times)" if count > 1 else ""))
    return lines


@dataclass
class Written:
    """A run written into its folder: the run, what ran and the files."""

    folder: Path
    csv: Path
    png: Path | None  # None unless a figure was asked for


def simulate_into(
    out: str | Path,
    variant="dashpot_scheduled",
    *,
    force: bool = False,
    figure: bool = False,
    **options,
):
    """:func:`simulate` into its own folder under ``out``, as ``cosim run --variant``.

    The folder is named after what ran (:func:`cosim.run_outputs.run_folder_name`) and
    claimed before the run from what was asked, so that a result already there is
    refused (unless ``force``) before any time is spent; the CSV and, with
    ``figure``, the figure are written together (:func:`cosim.run_outputs.write_run`;
    the figure costs about as much CPU as a 15 s run: matplotlib's import and the PNG).

    Returns
    -------
    (Simulation, Written)
    """
    from .outputs import check_out_dir, output_lock
    from .run_outputs import claim_run_folder, describe_run, run_folder_name, write_run
    from .scenarios import predicted_tag

    out = Path(out)
    check_out_dir(out)  # before simulating
    scenario = options.pop("scenario", None)
    if scenario is None:
        scenario = Scenario.from_options(
            *(
                options.pop(k, None)
                for k in (
                    "fork_height",
                    "payload",
                    "drive_lag",
                    "design_fork_height",
                    "design_payload",
                    "manoeuvre",
                )
            )
        )
    plant = options.get("plant", "LumpedPlant")
    shown_plant = None if plant == "LumpedPlant" else plant
    user = dict(options.get("set") or {})
    asked = predicted_tag(scenario, options.get("parameters"))
    label = Path(variant).stem if not isinstance(variant, Variant) else variant.name
    folder = claim_run_folder(
        out
        / run_folder_name(
            label + (f"-{asked}" if asked else ""), plant=shown_plant, overrides=user
        ),
        force,
    )
    sim = simulate(variant, scenario=scenario, **options)
    ran_folder = out / run_folder_name(sim.name, plant=shown_plant, overrides=user)
    if ran_folder != folder:  # what ran names the folder
        folder = claim_run_folder(ran_folder, force)
    described = describe_run(
        label, None, user, options.get("step", 1e-3), shown_plant, ran=sim.ran["text"]
    )
    check_out_dir(folder)
    with output_lock(folder):
        csv_path, png_path = write_run(
            sim.run,
            folder,
            sim.variant.manoeuvre(sim.overrides),
            described,
            stops=sim.run.metrics.stops,
            figure=figure,
        )
    return sim, Written(folder, csv_path, png_path)


@dataclass
class ArchiveRun:
    """An SSP archive's run: the run, what ran (read back from its FMUs), its files."""

    run: Run
    ran: dict
    written: Written


def run_archive(
    ssp: str | Path,
    out: str | Path,
    *,
    system: str | None = None,
    parameters: str | None = None,
    step: float | None = None,
    stop: float | None = None,
    input_ramps: bool = False,
    algorithm: str = "jacobi",
    force: bool = False,
    figure: bool = False,
) -> ArchiveRun:
    """Run an SSP archive into its own folder under ``out``, as ``cosim run ARCHIVE``.

    It runs as the SSP engines run it (libcosim, ecos: Jacobi, inputs held) unless told
    otherwise; what ran, the coupling included, is read back from the FMUs. The
    figure is drawn only with ``figure`` (as :func:`simulate_into`).
    """
    from .outputs import check_out_dir, output_lock
    from .run_outputs import claim_run_folder, describe_run, run_folder_name, write_run
    from .scenarios import archive_manoeuvre
    from .ssp import component_models, run_ssp

    ssp, out = Path(ssp), Path(out)
    check_out_dir(out)  # before simulating
    label = ssp.stem
    folder = claim_run_folder(out / run_folder_name(label, system, parameters, None, {}), force)
    run = run_ssp(ssp, system, parameters, step, stop, input_ramps, algorithm)
    ran = what_ran(
        component_models(ssp, system, parameters),
        run.result.parameters,
        coupling=run.result.coupling,
        stop_time=float(run.result.time[-1]),
    )
    described = describe_run(
        label if system is None else f"{label}/{system}",
        parameters,
        {},
        step,
        None,
        ran=ran["text"],
    )
    check_out_dir(folder)
    with output_lock(folder):
        csv_path, png_path = write_run(
            run,
            folder,
            archive_manoeuvre(run.result.parameters),
            described,
            stops=run.metrics.stops,
            figure=figure,
        )
    return ArchiveRun(run, ran, Written(folder, csv_path, png_path))


def export(
    variant: str | Path | Variant,
    out: str | Path,
    *,
    scenario: Scenario | None = None,
    parameters: str | None = None,
    set: dict | None = None,
    plant: str = "LumpedPlant",
    build: str | Path | None = None,
    step: float = 1e-3,
    stop: float = 30.0,
) -> str:
    """Write an SSP archive of ``variant`` for the scenario, as ``cosim export``: every
    engine then runs it the same. Returns the line that says what was written."""
    from dataclasses import replace

    from .master import step_count
    from .scenarios import cut_note
    from .ssp import SCENARIO_SET, write_scenario_archive

    out = Path(out)
    if out.suffix != ".ssp":
        raise CosimError(f"--out {out}: the archive's name must end in .ssp")
    if not out.parent.is_dir():
        raise CosimError(f"--out {out}: folder {out.parent} does not exist")
    step_count(0.0, stop, step)  # a default experiment every engine can run
    scenario = Scenario() if scenario is None else scenario
    if parameters is not None:
        if scenario.gives_point:
            raise CosimError("--parameters and --fork-height/--payload: give one of them")
        point = Scenario.from_parameter_set(parameters)
        scenario = replace(scenario, fork_height=point.fork_height, payload=point.payload)
    chosen, overrides = prepare(variant, scenario, dict(set or {}), plant)
    path = write_scenario_archive(
        out,
        chosen,
        Path(DEFAULT_BUILD_DIR if build is None else build),
        overrides,
        step_size=step,
        stop_time=stop,
    )
    return (
        f"wrote {path}: variant {chosen.name}, parameter set {SCENARIO_SET!r} in "
        f"SystemStructure.ssd, {len(overrides)} values set by the scenario and --set"
        + cut_note(chosen, overrides, stop)
    )
