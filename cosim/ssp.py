"""SSP 1.0 archives of the variants: written by ``make build``, read by our master.

Writing (``python -m cosim.ssp --build build``): for each variant TOML in
``cosim/variants`` an archive ``build/<variant>.ssp`` whose
``SystemStructure.ssd`` is that variant, holding its FMUs in ``resources/``,
and its twin ``build/<variant>_continuous.ssp`` with the continuous plant
swapped in;
and ``build/variants.ssp`` holding every variant as an additional
``<variant>.ssd`` (``SystemStructure.ssd`` is ``open_loop``), the way SSP
provides for tools that support variants. Every archive carries the named
parameter sets of :func:`mastsway.configure.parameter_sets` (``seed_default``
and one per Table A2 row, from :mod:`mastsway.schedule`) as
``parameters/<variant>/<set>/<component>.ssv``; ``--heights IN,.. --loads
LB,..`` adds a set at every point of that grid of the schedule.

Written so that every engine reads them the same way:

* the SSP 1.0 namespaces with the prefixes ``ssd``, ``ssc`` and ``ssv``
  (ecos and libcosim match element names with these prefixes literally);
* one flat system; components in Gauss-Seidel order (our master's order);
* a type and, for Real, an SI unit on every connector, taken from the FMU's
  model description; identical units at both ends of every connection,
  checked when writing; ``factor`` and ``offset`` both written on any linear
  transformation (ecos reads a missing factor as 0);
* parameter sets as component-level bindings to .ssv files, one binding per
  named set, ``seed_default`` first: libcosim applies the first binding, ecos
  applies the set it is asked for by name, our master either. Each set holds
  a component's complete values (the variant's own parameters included), so
  applying one set alone is always right;
* the step size as a libcosim ``osp:FixedStepAlgorithm`` annotation.

Reading (:func:`load_system`): validates the SSD against the XSD schema that
fmpy ships, then checks every FMU, connector, connection, unit and parameter
against the FMUs' model descriptions before anything is simulated; each
problem is a :class:`cosim.fmu.CosimError` with one line naming it.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
import zipfile
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

from lxml import etree

from mastsway.configure import parameter_sets
from mastsway.interfaces import UNITS
from mastsway.parameters import OperatingPoint, ParameterError
from mastsway.schedule import table_a2_points

from .fmu import CosimError
from .master import ComponentSpec, Connection, System, cosimulate
from .schedule_report import grid_points, parse_numbers
from .variants import DEFAULT_BUILD_DIR, Variant, load_variant, variant_names

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
}
DEFAULT_SET = "seed_default"
DEFAULT_STEP = 1e-3
DEFAULT_STOP = 30.0
_BASE_UNIT_ORDER = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


def _q(prefix: str, tag: str) -> str:
    return f"{{{NS[prefix]}}}{tag}"


def _fmt(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    return repr(float(value))


# --------------------------------------------------------------------------- writing
def _model_descriptions(variant: Variant, build_dir: Path) -> dict:
    from fmpy import read_model_description

    out = {}
    for _, model, _ in variant.components:
        path = build_dir / f"{model}.fmu"
        if not path.is_file():
            raise CosimError(f"{path} does not exist: build the FMUs first (make build)")
        out[model] = read_model_description(str(path))
    return out


def _units_element(parent, tag_prefix: str, names) -> None:
    units = etree.SubElement(parent, _q(tag_prefix, "Units"))
    for name in sorted(names):
        unit = etree.SubElement(units, _q("ssc", "Unit"), name=name)
        exponents = UNITS[name]
        etree.SubElement(unit, _q("ssc", "BaseUnit"),
                         {k: str(exponents[k]) for k in _BASE_UNIT_ORDER if k in exponents})


def ssd_xml(variant: Variant, descriptions: dict, set_names: list[str],
            step_size: float = DEFAULT_STEP, stop_time: float = DEFAULT_STOP) -> bytes:
    """The SystemStructure.ssd of one variant."""
    root = etree.Element(_q("ssd", "SystemStructureDescription"), nsmap=NS,
                         version="1.0", name=variant.name)
    system = etree.SubElement(root, _q("ssd", "System"), name=variant.name,
                              description=variant.description)
    elements = etree.SubElement(system, _q("ssd", "Elements"))
    used_units: set[str] = set()
    variables = {}
    for name, model, _ in variant.components:
        md = descriptions[model]
        variables[name] = {v.name: v for v in md.modelVariables}
        comp = etree.SubElement(elements, _q("ssd", "Component"), name=name,
                                type="application/x-fmu-sharedlibrary",
                                source=f"resources/{model}.fmu")
        connectors = etree.SubElement(comp, _q("ssd", "Connectors"))
        for v in md.modelVariables:
            if v.causality not in ("input", "output") or v.type != "Real":
                continue
            c = etree.SubElement(connectors, _q("ssd", "Connector"), name=v.name,
                                 kind=v.causality)
            etree.SubElement(c, _q("ssc", "Real"), unit=v.unit)
            used_units.add(v.unit)
        bindings = etree.SubElement(comp, _q("ssd", "ParameterBindings"))
        for set_name in set_names:
            etree.SubElement(bindings, _q("ssd", "ParameterBinding"),
                             type="application/x-ssp-parameter-set",
                             source=f"parameters/{variant.name}/{set_name}/{name}.ssv")
    connections = etree.SubElement(system, _q("ssd", "Connections"))
    for conn in variant.connections:
        (src, out), (dst, inp) = conn.split()
        a, b = variables[src].get(out), variables[dst].get(inp)
        if a is None or b is None:
            raise CosimError(f"variant {variant.name}: connection {conn.source} -> {conn.target} "
                             "names a variable the FMU does not have")
        if a.unit != b.unit:
            raise CosimError(f"variant {variant.name}: connection {conn.source} -> {conn.target} "
                             f"joins unit {a.unit} to {b.unit}")
        element = etree.SubElement(connections, _q("ssd", "Connection"), startElement=src,
                                   startConnector=out, endElement=dst, endConnector=inp)
        if conn.factor != 1.0 or conn.offset != 0.0:
            etree.SubElement(element, _q("ssc", "LinearTransformation"),
                             factor=_fmt(conn.factor), offset=_fmt(conn.offset))
    _units_element(root, "ssd", used_units)
    experiment = etree.SubElement(root, _q("ssd", "DefaultExperiment"), startTime="0.0",
                                  stopTime=_fmt(stop_time))
    annotations = etree.SubElement(experiment, _q("ssd", "Annotations"))
    annotation = etree.SubElement(annotations, _q("ssc", "Annotation"),
                                  type="com.opensimulationplatform")
    algorithm = etree.SubElement(annotation, _q("osp", "Algorithm"))
    etree.SubElement(algorithm, _q("osp", "FixedStepAlgorithm"), baseStepSize=_fmt(step_size))
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)


def ssv_xml(set_name: str, values: dict, variables: dict) -> bytes:
    """One component's parameter set, with units."""
    root = etree.Element(_q("ssv", "ParameterSet"), nsmap={k: NS[k] for k in ("ssc", "ssv")},
                         version="1.0", name=set_name)
    params = etree.SubElement(root, _q("ssv", "Parameters"))
    units = set()
    for name, value in values.items():
        var = variables.get(name)
        if var is None or var.causality != "parameter":
            raise CosimError(f"parameter set {set_name}: {name!r} is not a parameter of the FMU")
        p = etree.SubElement(params, _q("ssv", "Parameter"), name=name)
        if var.type == "Real":
            etree.SubElement(p, _q("ssv", "Real"), value=_fmt(float(value)), unit=var.unit)
            units.add(var.unit)
        elif var.type == "Integer":
            etree.SubElement(p, _q("ssv", "Integer"), value=str(int(value)))
        elif var.type == "Boolean":
            etree.SubElement(p, _q("ssv", "Boolean"), value=_fmt(bool(value)))
        else:
            etree.SubElement(p, _q("ssv", "String"), value=str(value))
    if units:
        _units_element(root, "ssv", units)
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)


def _set_values(variant: Variant, sets: dict) -> dict[str, dict[str, dict]]:
    """set name -> component name -> complete values for that component."""
    out = {}
    for set_name, by_model in sets.items():
        out[set_name] = {name: {**by_model.get(model, {}), **params}
                         for name, model, params in variant.components}
    return out


def write_archive(target: Path, variants: list[Variant], build_dir: Path,
                  points: Iterable[OperatingPoint] | None = None) -> Path:
    """Write one .ssp holding ``variants`` (the first is SystemStructure.ssd).

    Its parameter sets are :func:`mastsway.configure.parameter_sets` of
    ``points`` (default: the Table A2 rows).
    """
    sets = parameter_sets(points)
    set_names = list(sets)
    fmus: set[str] = set()
    files: dict[str, bytes] = {}
    for i, variant in enumerate(variants):
        descriptions = _model_descriptions(variant, build_dir)
        xml = ssd_xml(variant, descriptions, set_names)
        files["SystemStructure.ssd" if i == 0 else f"{variant.name}.ssd"] = xml
        if len(variants) > 1 and i == 0:
            files[f"{variant.name}.ssd"] = xml
        for set_name, by_component in _set_values(variant, sets).items():
            for name, model, _ in variant.components:
                variables = {v.name: v for v in descriptions[model].modelVariables}
                path = f"parameters/{variant.name}/{set_name}/{name}.ssv"
                files[path] = ssv_xml(set_name, by_component[name], variables)
        fmus.update(model for _, model, _ in variant.components)
    tmp = target.with_suffix(".ssp.part")
    with zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as z:
        for name, content in files.items():
            z.writestr(name, content)
        for model in sorted(fmus):
            z.write(build_dir / f"{model}.fmu", f"resources/{model}.fmu")
    shutil.move(tmp, target)
    return target


def write_all(build_dir: Path = DEFAULT_BUILD_DIR,
              points: Iterable[OperatingPoint] | None = None) -> list[Path]:
    """Every variant's archive and the all-variants archive, into ``build_dir``.

    ``points``: the operating points of the parameter sets (besides
    ``seed_default``); default the Table A2 rows.
    """
    build_dir = Path(build_dir)
    variants = [load_variant(n) for n in variant_names()]
    variants.sort(key=lambda v: (v.name != "open_loop", v.name))
    # Every variant also with the continuous plant swapped in (same controllers).
    variants += [v.with_plant("ContinuousPlant") for v in list(variants)]
    points = None if points is None else tuple(points)
    paths = [write_archive(build_dir / f"{v.name}.ssp", [v], build_dir, points)
             for v in variants]
    paths.append(write_archive(build_dir / "variants.ssp", variants, build_dir, points))
    return paths


# --------------------------------------------------------------------------- reading
def validate_ssd(root) -> None:
    """Validate an SSD tree against fmpy's SSP 1.0 schema, or raise CosimError."""
    _validate(root, "SystemStructureDescription.xsd", "SSD")


def validate_ssv(root) -> None:
    """Validate an SSV tree against fmpy's SSP 1.0 schema, or raise CosimError."""
    _validate(root, "SystemStructureParameterValues.xsd", "SSV")


def _validate(root, schema: str, kind: str) -> None:
    from fmpy.ssp.ssd import validate_tree

    try:
        validate_tree(root, schema)
    except Exception as error:  # fmpy raises a plain Exception with the schema's log
        first = str(error).splitlines()[1:2] or [str(error)]
        raise CosimError(f"{kind} does not conform to the SSP 1.0 schema: {first[0].strip()}") \
            from None


@dataclass
class SspSystem:
    """An SSD read from an archive, checked and ready for :func:`cosim.master.cosimulate`."""

    name: str
    system: System
    parameter_sets: list[str]
    step_size: float | None
    stop_time: float | None
    variants: list[str] = field(default_factory=list)
    workdir: tempfile.TemporaryDirectory | None = None

    def close(self) -> None:
        if self.workdir is not None:
            self.workdir.cleanup()
            self.workdir = None


def _parse(path: Path, what: str):
    try:
        return etree.parse(str(path)).getroot()
    except (OSError, etree.XMLSyntaxError) as error:
        raise CosimError(f"{what}: not readable XML ({error})") from None


def archive_variants(ssp_path: Path) -> list[str]:
    """Names of the SSDs in an archive (SystemStructure first)."""
    with zipfile.ZipFile(ssp_path) as z:
        names = [n[:-4] for n in z.namelist() if n.endswith(".ssd") and "/" not in n]
    return sorted(names, key=lambda n: (n != "SystemStructure", n))


def load_system(ssp_path: str | Path, variant: str | None = None,
                parameter_set: str | None = None) -> SspSystem:
    """Read, validate and check one SSD of an archive; bind one parameter set.

    ``variant`` names an additional ``<variant>.ssd`` (default:
    SystemStructure.ssd); ``parameter_set`` names the set to apply (default:
    each component's first binding, as libcosim does).
    """
    from fmpy import read_model_description

    ssp_path = Path(ssp_path)
    if not ssp_path.is_file():
        raise CosimError(f"{ssp_path}: no such SSP file")
    work = tempfile.TemporaryDirectory(prefix="cosim_ssp_")
    try:
        try:
            with zipfile.ZipFile(ssp_path) as z:
                z.extractall(work.name)
        except (zipfile.BadZipFile, OSError) as error:
            raise CosimError(f"{ssp_path}: not a valid SSP archive ({error})") from None
        root_dir = Path(work.name)
        ssd_name = "SystemStructure" if variant is None else variant
        ssd_path = root_dir / f"{ssd_name}.ssd"
        if not ssd_path.is_file():
            available = ", ".join(archive_variants(ssp_path))
            raise CosimError(f"{ssp_path.name}: no variant {ssd_name!r} (has {available})")
        root = _parse(ssd_path, f"{ssp_path.name}/{ssd_path.name}")
        validate_ssd(root)
        system_el = root.find("ssd:System", NS)
        components, sets_seen, descriptions = [], None, {}
        for comp in system_el.findall("ssd:Elements/ssd:Component", NS):
            name = comp.get("name")
            fmu = (ssd_path.parent / comp.get("source", "")).resolve()
            if not fmu.is_file():
                raise CosimError(f"component {name}: FMU {comp.get('source')} is missing from "
                                 f"{ssp_path.name}")
            try:
                md = read_model_description(str(fmu))
            except Exception as error:
                raise CosimError(f"component {name}: {comp.get('source')} is not a valid FMU "
                                 f"({error})") from None
            variables = {v.name: v for v in md.modelVariables}
            descriptions[name] = variables
            for c in comp.findall("ssd:Connectors/ssd:Connector", NS):
                _check_connector(name, c, variables)
            values, names = _bound_parameters(name, comp, ssd_path.parent, parameter_set,
                                              variables)
            sets_seen = names if sets_seen is None else [n for n in sets_seen if n in names]
            components.append(ComponentSpec(name, fmu, values))
        if parameter_set is not None and sets_seen is not None and parameter_set not in sets_seen:
            raise CosimError(f"{ssp_path.name}: no parameter set {parameter_set!r} "
                             f"(has {', '.join(sets_seen)})")
        connections = []
        declared = {c.get("name"): {x.get("name") for x in
                                    c.findall("ssd:Connectors/ssd:Connector", NS)}
                    for c in system_el.findall("ssd:Elements/ssd:Component", NS)}
        for c in system_el.findall("ssd:Connections/ssd:Connection", NS):
            src, out = c.get("startElement"), c.get("startConnector")
            dst, inp = c.get("endElement"), c.get("endConnector")
            for element, connector in ((src, out), (dst, inp)):
                if element not in declared:
                    raise CosimError(f"connection {src}.{out} -> {dst}.{inp}: no component "
                                     f"{element!r}")
                if connector not in declared[element]:
                    raise CosimError(f"connection {src}.{out} -> {dst}.{inp}: component "
                                     f"{element} has no connector {connector!r}")
            a, b = descriptions[src][out], descriptions[dst][inp]
            t = c.find("ssc:LinearTransformation", NS)
            factor = float(t.get("factor", 1.0)) if t is not None else 1.0
            offset = float(t.get("offset", 0.0)) if t is not None else 0.0
            if a.type != b.type:
                raise CosimError(f"connection {src}.{out} -> {dst}.{inp}: type {a.type} does not "
                                 f"match {b.type}")
            if (a.unit or "") != (b.unit or "") and t is None:
                raise CosimError(f"connection {src}.{out} -> {dst}.{inp}: unit {a.unit} does not "
                                 f"match {b.unit} and no transformation converts it")
            connections.append(Connection(f"{src}.{out}", f"{dst}.{inp}", factor, offset))
        step, stop = _default_experiment(root)
        return SspSystem(root.get("name"), System(tuple(components), tuple(connections)),
                         sets_seen or [], step, stop, archive_variants(ssp_path), work)
    except BaseException:
        work.cleanup()
        raise


def _check_connector(component: str, connector, variables: dict) -> None:
    name, kind = connector.get("name"), connector.get("kind")
    var = variables.get(name)
    if var is None:
        raise CosimError(f"component {component}: connector {name!r} is not a variable of its FMU")
    if kind in ("input", "output") and var.causality != kind:
        raise CosimError(f"component {component}: connector {name} is declared {kind} but the "
                         f"FMU's variable is {var.causality}")
    for type_name in ("Real", "Integer", "Boolean", "String"):
        typed = connector.find(f"ssc:{type_name}", NS)
        if typed is not None:
            if type_name != var.type:
                raise CosimError(f"component {component}: connector {name} is {type_name} but "
                                 f"the FMU's variable is {var.type}")
            unit = typed.get("unit")
            if unit is not None and unit != (var.unit or ""):
                raise CosimError(f"component {component}: connector {name} has unit {unit} but "
                                 f"the FMU's variable has {var.unit}")


def _bound_parameters(component: str, element, base: Path, wanted: str | None,
                      variables: dict) -> tuple[dict, list[str]]:
    """Values of the chosen (or first) bound parameter set, and all set names."""
    chosen, names = None, []
    for binding in element.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
        source = binding.get("source")
        if source is not None:
            path = base / source
            if not path.is_file():
                raise CosimError(f"component {component}: parameter file {source} is missing")
            set_el = _parse(path, f"{component}: {source}")
            validate_ssv(set_el)
        else:
            set_el = binding.find("ssd:ParameterValues/ssv:ParameterSet", NS)
            if set_el is None:
                continue
        names.append(set_el.get("name"))
        if chosen is None and (wanted is None or set_el.get("name") == wanted):
            chosen = set_el
    values = {}
    if chosen is not None:
        for p in chosen.findall("ssv:Parameters/ssv:Parameter", NS):
            name = p.get("name")
            var = variables.get(name)
            if var is None:
                raise CosimError(f"component {component}: parameter set {chosen.get('name')}: "
                                 f"unknown parameter {name!r}")
            if var.causality not in ("parameter", "input"):
                raise CosimError(f"component {component}: {name} is an {var.causality}, not a "
                                 "parameter")
            typed = next(iter(p))
            kind = etree.QName(typed).localname
            if kind != var.type:
                raise CosimError(f"component {component}: parameter {name} given as {kind}, the "
                                 f"FMU's variable is {var.type}")
            unit = typed.get("unit")
            if unit is not None and unit != (var.unit or ""):
                raise CosimError(f"component {component}: parameter {name} in {unit}, the FMU "
                                 f"expects {var.unit}")
            text = typed.get("value")
            values[name] = (float(text) if kind == "Real" else int(text) if kind == "Integer"
                            else text.lower() == "true" if kind == "Boolean" else text)
    return values, names


def _default_experiment(root) -> tuple[float | None, float | None]:
    de = root.find("ssd:DefaultExperiment", NS)
    if de is None:
        return None, None
    stop = de.get("stopTime")
    fixed = de.find("ssd:Annotations/ssc:Annotation/osp:Algorithm/osp:FixedStepAlgorithm", NS)
    step = float(fixed.get("baseStepSize")) if fixed is not None else None
    return step, (float(stop) if stop is not None else None)


#: Signals the metrics read, by the model identifier of the component holding them.
_METRIC_SIGNALS = {"Dashpot": {"controller_force": "tractor_control_force",
                               "corrective_force": "tractor_control_force"},
                   "ProofMassActuator": {"controller_force": "generator_force",
                                         "stroke": "stroke"},
                   "Operator": {"command": "drive_acceleration"},
                   "InputShaper": {"shaped_command": "shaped_acceleration"},
                   "LumpedPlant": {"deflection_rate": "deflection_rate"},
                   "ContinuousPlant": {"deflection_rate": "deflection_rate"}}


def run_ssp(ssp_path: str | Path, system: str | None = None, parameter_set: str | None = None,
            step_size: float | None = None, stop_time: float | None = None,
            input_extrapolation: bool = True, algorithm: str = "gauss-seidel"):
    """Run one SSD of an archive with one parameter set; a :class:`cosim.variants.Run`.

    Step and stop time default to the SSD's DefaultExperiment.
    """
    from mastsway.configure import operator_from_parameters

    from .metrics import compute_metrics
    from .variants import PLANTS, Run, sway_reference

    loaded = load_system(ssp_path, system, parameter_set)
    try:
        step = step_size if step_size is not None else (loaded.step_size or DEFAULT_STEP)
        stop = stop_time if stop_time is not None else (loaded.stop_time or DEFAULT_STOP)
        result = cosimulate(loaded.system, step, stop, input_extrapolation=input_extrapolation,
                            algorithm=algorithm)
    finally:
        loaded.close()
    signals, manoeuvre, plant = {}, None, ("LumpedPlant", {})
    for spec in loaded.system.components:
        model = spec.fmu.stem
        if model == "Operator":
            manoeuvre, _ = operator_from_parameters(spec.parameters)
        if model in PLANTS:
            plant = (model, spec.parameters)
        for key, variable in _METRIC_SIGNALS.get(model, {}).items():
            signals[key] = result[f"{spec.name}.{variable}"]
    if manoeuvre is None:
        from mastsway.manoeuvre import Manoeuvre
        manoeuvre = Manoeuvre()
    metrics = compute_metrics(result.time, result["plant.deflection"],
                              signals.pop("deflection_rate"),
                              sway_reference(plant[0], plant[1], manoeuvre), **signals)
    return Run(loaded.name, result, metrics)


def describe(ssp_path: str | Path) -> str:
    """Text listing of an archive: its variants, components, connections, sets."""
    lines = []
    for name in archive_variants(Path(ssp_path)):
        loaded = load_system(ssp_path, None if name == "SystemStructure" else name)
        loaded.close()
        title = f"{name}.ssd" + (f" (variant {loaded.name})" if name == "SystemStructure" else "")
        lines.append(title)
        for c in loaded.system.components:
            lines.append(f"  component {c.name}: {c.fmu.name}")
        for c in loaded.system.connections:
            lines.append(f"  connection {c.source} -> {c.target}")
        lines.append(f"  parameter sets: {', '.join(loaded.parameter_sets)}")
        if loaded.step_size:
            lines.append(f"  default experiment: step {loaded.step_size:g} s, stop "
                         f"{loaded.stop_time:g} s")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m cosim.ssp",
                                     description="write the SSP archives of every variant")
    parser.add_argument("--build", type=Path, default=DEFAULT_BUILD_DIR,
                        help="folder of the FMUs, where the archives go")
    parser.add_argument("--heights", type=parse_numbers, metavar="IN,IN,...",
                        help="with --loads: also a parameter set at every scheduled grid point, "
                             "fork heights in inches (180 to 360)")
    parser.add_argument("--loads", type=parse_numbers, metavar="LB,LB,...",
                        help="loads in pounds (0 to 3000)")
    args = parser.parse_args(argv)
    if (args.heights is None) != (args.loads is None):
        parser.error("--heights and --loads go together")
    try:
        points = None
        if args.heights is not None:
            points = table_a2_points() + grid_points(args.heights, args.loads)
        for path in write_all(args.build, points):
            print(f"wrote {path}")
    except (CosimError, ParameterError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
