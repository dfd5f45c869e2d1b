"""SSP 1.0 archives of the variants: written by ``make build``, read by our master.

Writing (``python -m cosim.ssp --build build``): for each variant TOML in
``cosim/variants`` an archive ``build/<variant>.ssp`` whose
``SystemStructure.ssd`` is that variant, holding its FMUs in ``resources/``,
and its twin ``build/<variant>_continuous.ssp`` with the continuous plant
swapped in; and ``build/variants.ssp`` holding every variant
(``SystemStructure.ssd`` is ``open_loop``, every other variant's default SSD
is ``<variant>.ssd``), the way SSP provides for tools that support variants.
Every archive carries the named parameter sets of
:func:`mastsway.configure.parameter_sets` (``seed_default`` and one per
Table A2 row, from :mod:`mastsway.schedule`) as
``resources/<variant>__<set>__<component>.ssv`` (:func:`ssv_member`: where
OMSimulator's variants look for them); ``--heights IN,.. --loads LB,..`` adds a
set at every point of that grid of the schedule.

Parameter sets (details and the route per engine: ``cosim/README_ssp.md``):
SSP 1.0 applies all of a component's bindings in document order, a later
value overriding an earlier one, so each SSD binds exactly one set. A
variant's default SSD binds ``seed_default``; every other set has its own
SSD ``<variant>__<set>.ssd`` (:func:`point_ssd_name`), the same system with
that set bound. Each set holds a component's complete values (the variant's
own parameters included). Every SSD's name is unique in its archive.

Written so that every engine reads them the same way:

* the SSP 1.0 namespaces with the prefixes ``ssd``, ``ssc`` and ``ssv``
  (ecos and libcosim match element names with these prefixes literally);
* one flat system; components in Gauss-Seidel order (our master's order);
* a type and, for Real, an SI unit on every connector, taken from the FMU's
  model description; identical units at both ends of every connection,
  checked when writing; ``factor`` and ``offset`` both written on any linear
  transformation (ecos reads a missing factor as 0);
* one parameter binding per component (above): libcosim applies the first,
  OMSimulator all in order, ecos the set it is asked for by name;
* the step size as a libcosim ``osp:FixedStepAlgorithm`` annotation on the
  DefaultExperiment, and as OMSimulator's ``oms:FixedStepMaster`` vendor
  annotation (type ``org.openmodelica``) on the system, which OMSimulator
  needs to accept it.

Reading (:func:`load_system`): picks the SSD of the variant and parameter
set asked for (:func:`find_ssd`), validates it against the XSD schema that
fmpy ships, then checks every FMU, connector, connection, unit and parameter
against the FMUs' model descriptions before anything is simulated, and
applies the bindings in document order; each problem is a
:class:`cosim.fmu.CosimError` with one line naming it.
"""

from __future__ import annotations

import argparse
import functools
import math
import posixpath
import sys
import zipfile
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

from lxml import etree

from mastsway.configure import parameter_sets
from mastsway.interfaces import UNITS
from mastsway.parameters import OperatingPoint, ParameterError
from mastsway.schedule import table_a2_points

from .archive import SafeArchive, _short, extraction_budget, remove_folder, run_folder
from .checks import check_conversion, check_feedthrough_loops
from .fmu import CosimError, check_model_description
from .master import ComponentSpec, Connection, System, cosimulate
from .variants import (
    DEFAULT_BUILD_DIR,
    PLANTS,
    Variant,
    grid_points,
    load_variant,
    parse_heights,
    parse_loads,
    variant_names,
)

NS = {
    "ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
    "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
    "ssv": "http://ssp-standard.org/SSP1/SystemStructureParameterValues",
    "osp": "http://opensimulationplatform.com/SSP/OSPAnnotations",
    # OMSimulator's vendor namespace, the URI it writes itself (it matches the prefix literally).
    "oms": "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd",
}
DEFAULT_SET = "seed_default"
#: File name of an archive's default SSD (SSP 1.0).
DEFAULT_SSD = "SystemStructure.ssd"
#: Joins variant and parameter set in the name of an operating point's SSD
#: (``dashpot__h300in_load750lb``), and those and the component in an SSV's file
#: name: no variant, set or component name holds two underscores in a row, and
#: every OMSimulator takes it in a variant's name (``[a-zA-Z][a-zA-Z0-9_]*``
#: before v3.0.0-131 refused the ``-`` used before).
POINT_SEPARATOR = "__"
#: OMSimulator's relative tolerance by default (it is passed to fmi2SetupExperiment).
OMS_RELATIVE_TOLERANCE = 1e-4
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
    from .fmu import read_description

    out = {}
    for _, model, _ in variant.components:
        path = build_dir / f"{model}.fmu"
        if not path.is_file():
            raise CosimError(f"{path} does not exist: build the FMUs first (make build)")
        out[model] = read_description(path)
    return out


def _units_element(parent, tag_prefix: str, names) -> None:
    units = etree.SubElement(parent, _q(tag_prefix, "Units"))
    for name in sorted(names):
        unit = etree.SubElement(units, _q("ssc", "Unit"), name=name)
        exponents = UNITS[name]
        etree.SubElement(
            unit,
            _q("ssc", "BaseUnit"),
            {k: str(exponents[k]) for k in _BASE_UNIT_ORDER if k in exponents},
        )


def point_ssd_name(variant: str, set_name: str) -> str:
    """Name (and file stem) of the SSD that runs ``variant`` at parameter set ``set_name``."""
    return f"{variant}{POINT_SEPARATOR}{set_name}"


def ssv_member(variant: str, set_name: str, component: str) -> str:
    """Where one component's values of a set are: ``resources/<variant>__<set>__<component>.ssv``.

    Directly in ``resources/`` and with a file name unique in the archive:
    OMSimulator's variants (``oms_activateVariant``) find an SSV only at
    ``resources/<its file name>``.
    """
    return f"resources/{variant}{POINT_SEPARATOR}{set_name}{POINT_SEPARATOR}{component}.ssv"


def ssd_xml(
    variant: Variant,
    descriptions: dict,
    set_name: str = DEFAULT_SET,
    name: str | None = None,
    step_size: float = DEFAULT_STEP,
    stop_time: float = DEFAULT_STOP,
) -> bytes:
    """One SSD of a variant, binding exactly one parameter set.

    ``name``: the SSD's name (default the variant's); the system inside is
    always named after the variant. Each component binds its own .ssv of
    ``set_name``, so that an engine applying every binding in document order
    (SSP 1.0) and one applying only the first run the same values.
    """
    root = etree.Element(
        _q("ssd", "SystemStructureDescription"), nsmap=NS, version="1.0", name=name or variant.name
    )
    system = etree.SubElement(
        root, _q("ssd", "System"), name=variant.name, description=variant.description
    )
    elements = etree.SubElement(system, _q("ssd", "Elements"))
    used_units: set[str] = set()
    variables = {}
    for comp_name, model, _ in variant.components:
        md = descriptions[model]
        variables[comp_name] = {v.name: v for v in md.modelVariables}
        comp = etree.SubElement(
            elements,
            _q("ssd", "Component"),
            name=comp_name,
            type="application/x-fmu-sharedlibrary",
            source=f"resources/{model}.fmu",
        )
        connectors = etree.SubElement(comp, _q("ssd", "Connectors"))
        for v in md.modelVariables:
            if v.causality not in ("input", "output") or v.type != "Real":
                continue
            c = etree.SubElement(connectors, _q("ssd", "Connector"), name=v.name, kind=v.causality)
            etree.SubElement(c, _q("ssc", "Real"), unit=v.unit)
            used_units.add(v.unit)
        bindings = etree.SubElement(comp, _q("ssd", "ParameterBindings"))
        etree.SubElement(
            bindings,
            _q("ssd", "ParameterBinding"),
            type="application/x-ssp-parameter-set",
            source=ssv_member(variant.name, set_name, comp_name),
        )
    connections = etree.SubElement(system, _q("ssd", "Connections"))
    for conn in variant.connections:
        (src, out), (dst, inp) = conn.split()
        a, b = variables[src].get(out), variables[dst].get(inp)
        if a is None or b is None:
            raise CosimError(
                f"variant {variant.name}: connection {conn.source} -> {conn.target} "
                "names a variable the FMU does not have"
            )
        if a.unit != b.unit:
            raise CosimError(
                f"variant {variant.name}: connection {conn.source} -> {conn.target} "
                f"joins unit {a.unit} to {b.unit}"
            )
        element = etree.SubElement(
            connections,
            _q("ssd", "Connection"),
            startElement=src,
            startConnector=out,
            endElement=dst,
            endConnector=inp,
        )
        if conn.factor != 1.0 or conn.offset != 0.0:
            etree.SubElement(
                element,
                _q("ssc", "LinearTransformation"),
                factor=_fmt(conn.factor),
                offset=_fmt(conn.offset),
            )
    _oms_system_annotation(system, step_size)
    _units_element(root, "ssd", used_units)
    experiment = etree.SubElement(
        root, _q("ssd", "DefaultExperiment"), startTime="0.0", stopTime=_fmt(stop_time)
    )
    annotations = etree.SubElement(experiment, _q("ssd", "Annotations"))
    annotation = etree.SubElement(
        annotations, _q("ssc", "Annotation"), type="com.opensimulationplatform"
    )
    algorithm = etree.SubElement(annotation, _q("osp", "Algorithm"))
    etree.SubElement(algorithm, _q("osp", "FixedStepAlgorithm"), baseStepSize=_fmt(step_size))
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)


def _oms_system_annotation(system, step_size: float) -> None:
    """OMSimulator's vendor annotation on a system: a fixed-step master.

    OMSimulator (1.0 SSDs) takes a system's type from
    ``ssc:Annotation[@type="org.openmodelica"]/oms:Annotations/
    oms:SimulationInformation``; ``oms:FixedStepMaster`` with description
    ``oms-ma`` makes it a weakly coupled (co-simulation) system stepping at
    ``stepSize``. Without it OMSimulator refuses the system.
    """
    annotations = etree.SubElement(system, _q("ssd", "Annotations"))
    annotation = etree.SubElement(annotations, _q("ssc", "Annotation"), type="org.openmodelica")
    oms = etree.SubElement(annotation, _q("oms", "Annotations"))
    info = etree.SubElement(oms, _q("oms", "SimulationInformation"))
    etree.SubElement(
        info,
        _q("oms", "FixedStepMaster"),
        description="oms-ma",
        stepSize=_fmt(step_size),
        relativeTolerance=_fmt(OMS_RELATIVE_TOLERANCE),
    )


def ssv_xml(
    set_name: str, values: dict, variables: dict, what: str | None = None, validate: bool = False
) -> bytes:
    """One component's parameter set, with units.

    Each value must be of its variable's type (a finite number for a Real, a whole
    number for an Integer, a bool, text), else one CosimError naming ``what``
    (default: the set) and the parameter; ``validate`` also checks the document
    against the SSP 1.0 schema before it is returned.
    """
    what = what or f"parameter set {set_name}"
    root = etree.Element(
        _q("ssv", "ParameterSet"),
        nsmap={k: NS[k] for k in ("ssc", "ssv")},
        version="1.0",
        name=set_name,
    )
    params = etree.SubElement(root, _q("ssv", "Parameters"))
    units = set()
    for name, value in values.items():
        var = variables.get(name)
        if var is None or var.causality != "parameter":
            raise CosimError(f"{what}: {name!r} is not a parameter of the FMU")
        number = isinstance(value, (int, float)) and not isinstance(value, bool)
        shown = repr(value) if len(repr(value)) <= 40 else repr(value)[:40] + "..."
        p = etree.SubElement(params, _q("ssv", "Parameter"), name=name)
        if var.type == "Real":
            if not (number and math.isfinite(value)):
                raise CosimError(f"{what}: {name} = {shown}: a Real needs a finite number")
            etree.SubElement(p, _q("ssv", "Real"), value=_fmt(float(value)), unit=var.unit)
            units.add(var.unit)
        elif var.type == "Integer":
            if not (number and math.isfinite(value) and value == int(value)):
                raise CosimError(f"{what}: {name} = {shown}: an Integer needs a whole number")
            etree.SubElement(p, _q("ssv", "Integer"), value=str(int(value)))
        elif var.type == "Boolean":
            if not isinstance(value, bool):
                raise CosimError(f"{what}: {name} = {shown}: a Boolean needs true or false")
            etree.SubElement(p, _q("ssv", "Boolean"), value=_fmt(bool(value)))
        else:
            if not isinstance(value, str):
                raise CosimError(f"{what}: {name} = {shown}: a String needs text")
            etree.SubElement(p, _q("ssv", "String"), value=value)
    if units:
        _units_element(root, "ssv", units)
    if validate:
        try:
            validate_ssv(root)
        except CosimError as error:
            raise CosimError(f"{what}: {error}") from None
    return etree.tostring(root, xml_declaration=True, encoding="UTF-8", pretty_print=True)


def _set_values(variant: Variant, sets: dict) -> dict[str, dict[str, dict]]:
    """set name -> component name -> complete values for that component."""
    out = {}
    for set_name, by_model in sets.items():
        out[set_name] = {
            name: {**by_model.get(model, {}), **params}
            for name, model, params in variant.components
        }
    return out


def write_archive(
    target: Path,
    variants: list[Variant],
    build_dir: Path,
    points: Iterable[OperatingPoint] | None = None,
) -> Path:
    """Write one .ssp holding ``variants`` (the first is SystemStructure.ssd).

    Its parameter sets are :func:`mastsway.configure.parameter_sets` of
    ``points`` (default: the Table A2 rows). Each variant's default SSD
    (``SystemStructure.ssd`` for the first, ``<variant>.ssd`` for the others)
    binds ``seed_default``; every other set has its own SSD,
    ``<variant>__<set>.ssd`` (:func:`point_ssd_name`), binding that set only.
    Every SSD's name is unique in the archive (OMSimulator keys variants by it).
    """
    sets = parameter_sets(points)
    fmus: set[str] = set()
    files: dict[str, bytes] = {}
    for i, variant in enumerate(variants):
        descriptions = _model_descriptions(variant, build_dir)
        files[DEFAULT_SSD if i == 0 else f"{variant.name}.ssd"] = ssd_xml(variant, descriptions)
        for set_name in sets:
            if set_name != DEFAULT_SET:
                name = point_ssd_name(variant.name, set_name)
                files[f"{name}.ssd"] = ssd_xml(variant, descriptions, set_name, name)
        for set_name, by_component in _set_values(variant, sets).items():
            for name, model, _ in variant.components:
                variables = {v.name: v for v in descriptions[model].modelVariables}
                path = ssv_member(variant.name, set_name, name)
                files[path] = ssv_xml(set_name, by_component[name], variables)
        fmus.update(model for _, model, _ in variant.components)
    from .outputs import atomic_file

    with (
        atomic_file(target, "wb") as handle,
        zipfile.ZipFile(handle, "w", zipfile.ZIP_DEFLATED) as z,
    ):
        for name, content in files.items():
            z.writestr(name, content)
        for model in sorted(fmus):
            z.write(build_dir / f"{model}.fmu", f"resources/{model}.fmu")
    return target


#: The parameter set of an archive written for one scenario (cosim export).
SCENARIO_SET = "scenario"


def write_scenario_archive(
    target: Path,
    variant: Variant,
    build_dir: Path,
    overrides: dict,
    step_size: float = DEFAULT_STEP,
    stop_time: float = DEFAULT_STOP,
) -> Path:
    """One variant's archive for one scenario (``cosim export``).

    Its only SSD, ``SystemStructure.ssd``, binds the parameter set
    :data:`SCENARIO_SET`: for every component the variant file's values with
    ``overrides`` (``instance.parameter``: the scenario's values, mode
    switches and a manoeuvre table included, and ``--set``) on top, so that
    every engine that reads the archive runs the same scenario. The default
    experiment is ``step_size`` and ``stop_time``.
    """
    by_instance: dict[str, dict] = {name: dict(p) for name, _, p in variant.components}
    for key, value in overrides.items():
        instance, dot, parameter = key.partition(".")
        if not dot or instance not in by_instance:
            raise CosimError(f"parameter override {key!r}: no component {instance!r}")
        by_instance[instance][parameter] = value
    descriptions = _model_descriptions(variant, Path(build_dir))
    files = {
        DEFAULT_SSD: ssd_xml(
            variant, descriptions, SCENARIO_SET, step_size=step_size, stop_time=stop_time
        )
    }
    for name, model, _ in variant.components:
        variables = {v.name: v for v in descriptions[model].modelVariables}
        files[ssv_member(variant.name, SCENARIO_SET, name)] = ssv_xml(
            SCENARIO_SET, by_instance[name], variables, f"component {name}", validate=True
        )
    target = Path(target)
    from .outputs import atomic_file

    with (
        atomic_file(target, "wb") as handle,
        zipfile.ZipFile(handle, "w", zipfile.ZIP_DEFLATED) as z,
    ):
        for member, content in files.items():
            z.writestr(member, content)
        for model in sorted({m for _, m, _ in variant.components}):
            z.write(Path(build_dir) / f"{model}.fmu", f"resources/{model}.fmu")
    return target


def write_all(
    build_dir: Path = DEFAULT_BUILD_DIR, points: Iterable[OperatingPoint] | None = None
) -> list[Path]:
    """Every variant's archive and the all-variants archive, into ``build_dir``.

    ``points``: the operating points of the parameter sets (besides
    ``seed_default``); default the Table A2 rows.
    """
    build_dir = Path(build_dir)
    variants = [load_variant(n) for n in variant_names()]
    variants.sort(key=lambda v: (v.name != "open_loop", v.name))
    # Every variant also with the continuous plant swapped in (same controllers).
    variants += [
        v.with_plant("ContinuousPlant") for v in list(variants) if v.plant_model() in PLANTS
    ]
    points = None if points is None else tuple(points)
    paths = [write_archive(build_dir / f"{v.name}.ssp", [v], build_dir, points) for v in variants]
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
    except Exception as error:  # noqa: BLE001  fmpy raises a plain Exception with the log
        first = str(error).splitlines()[1:2] or [str(error)]
        raise CosimError(
            f"{kind} does not conform to the SSP 1.0 schema: {first[0].strip()}"
        ) from None


@dataclass(frozen=True)
class SsdEntry:
    """One SSD of an archive, as :func:`archive_index` finds it.

    ``member``: its file in the archive; ``name``: its own name (unique in
    our archives); ``system``: the name of the system in it (the variant);
    ``parameter_sets``: the names of the sets it binds, in document order
    (one in our archives); ``default``: whether it is the system's default
    SSD (``SystemStructure.ssd``, or the SSD named after the system).
    """

    member: str
    name: str
    system: str
    parameter_sets: tuple[str, ...]
    default: bool

    @property
    def parameter_set(self) -> str | None:
        """The one set it binds (None if it binds none or several)."""
        return self.parameter_sets[0] if len(self.parameter_sets) == 1 else None


@dataclass
class SspSystem:
    """An SSD read from an archive, checked and ready for :func:`cosim.master.cosimulate`.

    ``name`` is the system's (the variant's); ``ssd`` the file it came from;
    ``parameter_sets`` the sets it binds, applied in that order;
    ``variants`` the systems of the archive; ``workdir`` the run folder the
    FMUs it uses were extracted to (:mod:`cosim.archive`).
    """

    name: str
    system: System
    parameter_sets: list[str]
    step_size: float | None
    stop_time: float | None
    variants: list[str] = field(default_factory=list)
    workdir: Path | None = None
    ssd: str = DEFAULT_SSD

    def close(self) -> None:
        """Remove the extracted FMUs."""
        remove_folder(self.workdir)
        self.workdir = None


def _open_archive(ssp_path: Path, limit: int | None = None) -> SafeArchive:
    """The archive through :class:`cosim.archive.SafeArchive` (one-line errors)."""
    ssp_path = Path(ssp_path)
    if not ssp_path.is_file():
        raise CosimError(f"{ssp_path}: no such SSP file")
    return SafeArchive(ssp_path, ssp_path.name, limit, kind="SSP archive")


def _check_description_size(fmu: Path, what: str) -> None:
    """Refuse an FMU whose modelDescription.xml is too large to parse safely."""
    from .fmu import MAX_DESCRIPTION

    try:
        with zipfile.ZipFile(fmu) as z:
            size = z.getinfo("modelDescription.xml").file_size
    except (zipfile.BadZipFile, KeyError, OSError, ValueError):
        return  # fmpy's reading names what is wrong
    if size > MAX_DESCRIPTION:
        raise CosimError(
            f"{what}: its modelDescription.xml is {size / 2**20:.1f} MiB, more than "
            f"{MAX_DESCRIPTION / 2**20:g} MiB"
        )


#: Largest SSD or SSV read, bytes: ours are a few kB; a manoeuvre table of 100 000 rows
#: in an SSV is about 4 MB.
MAX_XML = 32 * 2**20


def _parse_bytes(data: bytes, what: str):
    parser = etree.XMLParser(
        resolve_entities=False, no_network=True, huge_tree=False, load_dtd=False
    )
    try:
        root = etree.fromstring(data, parser)
    except (etree.XMLSyntaxError, ValueError) as error:
        raise CosimError(f"{what}: not readable XML ({error})") from None
    if root is None:
        raise CosimError(f"{what}: not readable XML (empty document)")
    return root


def archive_index(ssp_path: str | Path) -> list[SsdEntry]:
    """Every SSD in the root of an archive: SystemStructure.ssd first, then in archive order.

    Reads only the SSDs and the names of the parameter sets they bind;
    :func:`load_system` checks the rest. The index of a file is kept while
    the file stays the same (device, inode, size and modification time), so
    that listing or loading the variants of one archive reads it once.
    """
    ssp_path = Path(ssp_path)
    try:
        stat = ssp_path.stat()
    except OSError:
        stat = None
    if stat is None or not ssp_path.is_file():
        return _read_index(ssp_path)  # its error message
    key = (str(ssp_path.resolve()), stat.st_dev, stat.st_ino, stat.st_size, stat.st_mtime_ns)
    return list(_cached_index(key, ssp_path))


@functools.lru_cache(maxsize=64)
def _cached_index(key: tuple, ssp_path: Path) -> tuple[SsdEntry, ...]:
    return tuple(_read_index(ssp_path))


def _read_index(ssp_path: Path) -> list[SsdEntry]:
    entries = []
    with _open_archive(ssp_path) as archive:
        ssds = [n for n in archive.names() if n.endswith(".ssd") and "/" not in n]
        ssds.sort(key=lambda n: n != DEFAULT_SSD)
        for member in ssds:
            what = f"{ssp_path.name}/{member}"
            root = _parse_bytes(archive.read(member, MAX_XML), what)
            system = root.find("ssd:System", NS)
            if system is None:
                raise CosimError(f"{what}: no ssd:System")
            sets: list[str] = []
            for binding in system.iterfind(
                "ssd:Elements/ssd:Component/ssd:ParameterBindings/ssd:ParameterBinding", NS
            ):
                name = _binding_set_name(archive, binding, what)
                if name is not None and name not in sets:
                    sets.append(name)
            stem = member[:-4]
            default = stem in (system.get("name"), "SystemStructure")
            entries.append(
                SsdEntry(
                    member, root.get("name", stem), system.get("name", stem), tuple(sets), default
                )
            )
    if not entries:
        raise CosimError(f"{ssp_path.name}: holds no .ssd file: not an SSP archive")
    return entries


def _binding_set_name(archive: SafeArchive, binding, what: str) -> str | None:
    """The name of the parameter set a binding applies (inline or in an .ssv file)."""
    source = binding.get("source")
    if source is None:
        set_el = binding.find("ssd:ParameterValues/ssv:ParameterSet", NS)
        return None if set_el is None else set_el.get("name")
    path = posixpath.normpath(source)
    if path.startswith(("../", "/")) or not archive.has(path):
        return None  # reported by load_system, with the component's name
    return _parse_bytes(archive.read(path, MAX_XML), f"{what}: {source}").get("name")


def archive_variants(ssp_path: str | Path) -> list[str]:
    """Names of the systems (variants) in an archive, the default system first."""
    names: list[str] = []
    for entry in archive_index(ssp_path):
        if entry.system not in names:
            names.append(entry.system)
    return names


def selectable_sets(
    ssp_path: str | Path, variant: str | None = None, index: list[SsdEntry] | None = None
) -> list[str]:
    """The parameter sets ``variant`` can run at, one SSD each; the default first."""
    index = archive_index(ssp_path) if index is None else index
    default = find_ssd(ssp_path, variant, index=index)
    points = [
        e.parameter_set for e in index if e.system == default.system and e.parameter_set is not None
    ]
    points.sort(key=lambda name: name != default.parameter_set)
    return list(dict.fromkeys(points))


def find_ssd(
    ssp_path: str | Path,
    variant: str | None = None,
    parameter_set: str | None = None,
    index: list[SsdEntry] | None = None,
) -> SsdEntry:
    """The SSD of an archive that runs ``variant`` with ``parameter_set``.

    ``variant``: a system's name, or an SSD's file stem (default: the system
    of SystemStructure.ssd). ``parameter_set``: the one set the SSD binds
    (default: the system's default SSD, whatever it binds). Raises
    :class:`CosimError` naming what the archive has instead.
    """
    ssp_path = Path(ssp_path)
    index = archive_index(ssp_path) if index is None else index
    if variant is None:
        variant = index[0].system
    candidates = [e for e in index if e.system == variant]
    if not candidates:
        by_file = [e for e in index if e.member == f"{variant}.ssd"]
        if not by_file:
            systems = ", ".join(dict.fromkeys(e.system for e in index))
            raise CosimError(f"{ssp_path.name}: no variant {variant!r} (has {systems})")
        variant = by_file[0].system
        candidates = [e for e in index if e.system == variant]
        if parameter_set is None:
            return by_file[0]
    if parameter_set is None:
        return next((e for e in candidates if e.default), candidates[0])
    matches = [e for e in candidates if e.parameter_sets == (parameter_set,)]
    if not matches:
        sets = ", ".join(
            dict.fromkeys(e.parameter_set for e in candidates if e.parameter_set is not None)
        )
        raise CosimError(
            f"{ssp_path.name}: no parameter set {parameter_set!r} for variant "
            f"{variant} (has {sets or 'none'})"
        )
    return next((e for e in matches if e.default), matches[0])


#: Longest variant (``--system``) name accepted.
MAX_VARIANT_NAME = 200


def _check_variant_name(name: str) -> None:
    if (
        not name
        or len(name) > MAX_VARIANT_NAME
        or "/" in name
        or "\\" in name
        or "\x00" in name
        or name in (".", "..")
    ):
        shown = name if len(name) <= 60 else name[:60] + "..."
        raise CosimError(
            f"--system {shown!r}: not the name of an SSD in the archive's top "
            f"folder (no '/', at most {MAX_VARIANT_NAME} characters)"
        )


def load_system(
    ssp_path: str | Path,
    variant: str | None = None,
    parameter_set: str | None = None,
    limit: int | None = None,
) -> SspSystem:
    """Read, validate and check the SSD that runs ``variant`` with ``parameter_set``.

    The SSD is chosen by :func:`find_ssd` (default: SystemStructure.ssd).
    Its parameter bindings are applied as SSP 1.0 says: every binding of a
    component in document order, a later value overriding an earlier one.
    The archive is read through :class:`cosim.archive.SafeArchive`: every
    ``source`` must lie inside it, and only the FMUs the SSD uses are
    extracted (at most ``limit`` bytes, :func:`cosim.archive.extraction_limit`).
    """
    from fmpy import read_model_description

    ssp_path = Path(ssp_path)
    if variant is not None:
        _check_variant_name(variant)
    index = archive_index(ssp_path)
    entry = find_ssd(ssp_path, variant, parameter_set, index)
    work = run_folder("ssp")
    try:
        with _open_archive(ssp_path, limit) as archive:
            root = _parse_bytes(
                archive.read(entry.member, MAX_XML), f"{ssp_path.name}/{entry.member}"
            )
            validate_ssd(root)
            system_el = root.find("ssd:System", NS)
            components, sets_bound, descriptions, extracted = [], [], {}, {}
            for comp in system_el.findall("ssd:Elements/ssd:Component", NS):
                name = comp.get("name")
                source = comp.get("source", "")
                fmu_member = archive.resolve(source, "", f"component {name}: FMU")
                if fmu_member not in extracted:
                    extracted[fmu_member] = archive.extract(fmu_member, work)
                fmu = extracted[fmu_member]
                _check_description_size(fmu, f"component {name}: {source}")
                try:
                    md = read_model_description(str(fmu))
                except Exception as error:  # noqa: BLE001  fmpy raises plain exceptions
                    text = " ".join(str(error).replace(str(work), "").split())[:300]
                    raise CosimError(
                        f"component {name}: {source} is not a valid FMU ({text})"
                    ) from None
                check_model_description(md, f"component {name}: {source}")
                variables = {v.name: v for v in md.modelVariables}
                descriptions[name] = (variables, md)
                for c in comp.findall("ssd:Connectors/ssd:Connector", NS):
                    _check_connector(name, c, variables)
                values, names = _bound_parameters(name, comp, archive, variables)
                sets_bound += [n for n in names if n not in sets_bound]
                components.append(ComponentSpec(name, fmu, values))
        connections = []
        declared = {
            c.get("name"): {x.get("name") for x in c.findall("ssd:Connectors/ssd:Connector", NS)}
            for c in system_el.findall("ssd:Elements/ssd:Component", NS)
        }
        for c in system_el.findall("ssd:Connections/ssd:Connection", NS):
            src, out = c.get("startElement"), c.get("startConnector")
            dst, inp = c.get("endElement"), c.get("endConnector")
            for element, connector in ((src, out), (dst, inp)):
                if element not in declared:
                    raise CosimError(
                        f"connection {src}.{out} -> {dst}.{inp}: no component {element!r}"
                    )
                if connector not in declared[element]:
                    raise CosimError(
                        f"connection {src}.{out} -> {dst}.{inp}: component "
                        f"{element} has no connector {connector!r}"
                    )
            a, b = descriptions[src][0][out], descriptions[dst][0][inp]
            t = c.find("ssc:LinearTransformation", NS)
            factor = _number(t.get("factor", "1.0"), "factor") if t is not None else 1.0
            offset = _number(t.get("offset", "0.0"), "offset") if t is not None else 0.0
            if a.type != b.type:
                raise CosimError(
                    f"connection {src}.{out} -> {dst}.{inp}: type {a.type} does not match {b.type}"
                )
            check_conversion(
                f"connection {src}.{out} -> {dst}.{inp}",
                a,
                descriptions[src][1],
                b,
                descriptions[dst][1],
                factor,
                offset,
            )
            connections.append(Connection(f"{src}.{out}", f"{dst}.{inp}", factor, offset))
        check_feedthrough_loops(
            {n: d[1] for n, d in descriptions.items()},
            [(c.split()[0], c.split()[1]) for c in connections],
        )
        step, stop = _default_experiment(root)
        variants = list(dict.fromkeys(e.system for e in index))
        return SspSystem(
            entry.system,
            System(tuple(components), tuple(connections)),
            sets_bound,
            step,
            stop,
            variants,
            work,
            entry.member,
        )
    except BaseException:
        remove_folder(work)
        raise


def _number(text: str, what: str) -> float:
    try:
        value = float(text)
    except (TypeError, ValueError):
        raise CosimError(f"{what} {text!r}: not a number") from None
    if not math.isfinite(value):
        raise CosimError(f"{what} {text!r}: must be finite")
    return value


def _check_connector(component: str, connector, variables: dict) -> None:
    name, kind = connector.get("name"), connector.get("kind")
    var = variables.get(name)
    if var is None:
        raise CosimError(f"component {component}: connector {name!r} is not a variable of its FMU")
    if kind in ("input", "output") and var.causality != kind:
        raise CosimError(
            f"component {component}: connector {name} is declared {kind} but the "
            f"FMU's variable is {var.causality}"
        )
    for type_name in ("Real", "Integer", "Boolean", "String"):
        typed = connector.find(f"ssc:{type_name}", NS)
        if typed is not None:
            if type_name != var.type:
                raise CosimError(
                    f"component {component}: connector {name} is {type_name} but "
                    f"the FMU's variable is {var.type}"
                )
            unit = typed.get("unit")
            if unit is not None and unit != (var.unit or ""):
                raise CosimError(
                    f"component {component}: connector {name} has unit {unit} but "
                    f"the FMU's variable has {var.unit}"
                )


#: The one parameter-binding type SSP 1.0 defines (the default when absent).
SSV_TYPE = "application/x-ssp-parameter-set"


def _refuse_unread_binding_parts(component: str, binding) -> None:
    """Refuse, in one line, the parts of a binding this master does not apply.

    A parameter mapping (SSM), a ``prefix``, ``sourceBase="component"`` or
    another ``type`` would change which values reach which variable; running
    without them would give a run that is not the one the archive describes.
    """
    what = f"component {component}: a ParameterBinding"
    if binding.find("ssd:ParameterMapping", NS) is not None:
        raise CosimError(f"{what} has a ParameterMapping: parameter mappings are not supported")
    if binding.get("prefix"):
        raise CosimError(
            f"{what} has prefix={_short(binding.get('prefix'))}: prefixes are not supported"
        )
    if binding.get("sourceBase", "SSD") != "SSD":
        raise CosimError(
            f"{what} has sourceBase={_short(binding.get('sourceBase'))}: only SSD is supported"
        )
    if binding.get("type", SSV_TYPE) != SSV_TYPE:
        raise CosimError(
            f"{what} has type={_short(binding.get('type'))}: only {SSV_TYPE} is supported"
        )


def _bound_parameters(
    component: str, element, archive: SafeArchive, variables: dict
) -> tuple[dict, list[str]]:
    """A component's values from all its bindings, and the names of the sets bound.

    SSP 1.0: the bindings apply in document order, a later value of a
    parameter overriding an earlier one.
    """
    values, names = {}, []
    for binding in element.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS):
        _refuse_unread_binding_parts(component, binding)
        source = binding.get("source")
        if source is not None:
            member = archive.resolve(source, "", f"component {component}: parameter file")
            set_el = _parse_bytes(archive.read(member, MAX_XML), f"{component}: {source}")
            validate_ssv(set_el)
        else:
            set_el = binding.find("ssd:ParameterValues/ssv:ParameterSet", NS)
            if set_el is None:
                continue
        names.append(set_el.get("name"))
        for p in set_el.findall("ssv:Parameters/ssv:Parameter", NS):
            name = p.get("name")
            var = variables.get(name)
            if var is None:
                raise CosimError(
                    f"component {component}: parameter set {set_el.get('name')}: "
                    f"unknown parameter {name!r}"
                )
            if var.causality not in ("parameter", "input"):
                raise CosimError(
                    f"component {component}: {name} is an {var.causality}, not a parameter"
                )
            typed = next(iter(p))
            kind = etree.QName(typed).localname
            if kind != var.type:
                raise CosimError(
                    f"component {component}: parameter {name} given as {kind}, the "
                    f"FMU's variable is {var.type}"
                )
            unit = typed.get("unit")
            if unit is not None and unit != (var.unit or ""):
                raise CosimError(
                    f"component {component}: parameter {name} in {unit}, the FMU expects {var.unit}"
                )
            text = typed.get("value")
            try:
                values[name] = (
                    float(text)
                    if kind == "Real"
                    else int(text)
                    if kind == "Integer"
                    else text.lower() == "true"
                    if kind == "Boolean"
                    else text
                )
            except (TypeError, ValueError):
                raise CosimError(
                    f"component {component}: parameter {name} = {text!r}: not a {kind}"
                ) from None
    return values, names


def _default_experiment(root) -> tuple[float | None, float | None]:
    de = root.find("ssd:DefaultExperiment", NS)
    if de is None:
        return None, None
    stop = de.get("stopTime")
    fixed = de.find("ssd:Annotations/ssc:Annotation/osp:Algorithm/osp:FixedStepAlgorithm", NS)
    step = (
        _number(fixed.get("baseStepSize"), "baseStepSize")
        if fixed is not None and fixed.get("baseStepSize") is not None
        else None
    )
    stop_time = _number(stop, "stopTime") if stop is not None else None
    # 0 or less is not a step or a stop an engine can run (it was taken for "not given")
    if step is not None and not step > 0:
        raise CosimError(f"DefaultExperiment baseStepSize = {step!r}: must be > 0 s")
    if stop_time is not None and not stop_time > 0:
        raise CosimError(f"DefaultExperiment stopTime = {stop_time!r}: must be > 0 s")
    return step, stop_time


#: Signals the metrics read, by the model identifier of the component holding them.
_METRIC_SIGNALS = {
    "Dashpot": {
        "controller_force": "tractor_control_force",
        "corrective_force": "tractor_control_force",
    },
    "ProofMassActuator": {"controller_force": "generator_force", "stroke": "stroke"},
    "Operator": {"command": "drive_acceleration"},
    "InputShaper": {"shaped_command": "shaped_acceleration"},
    "TractionDrive": {"corrective_acceleration": "corrective_acceleration"},
    "LumpedPlant": {"deflection_rate": "deflection_rate"},
    "ContinuousPlant": {"deflection_rate": "deflection_rate"},
}


def component_models(ssp_path: str | Path, system: str | None, parameters: str | None) -> dict:
    """Component name -> the model (FMU stem) of the variant SSD that
    (``system``, ``parameters``) selects in the archive."""
    loaded = load_system(ssp_path, system, parameters)
    loaded.close()
    return {c.name: c.fmu.stem for c in loaded.system.components}


def run_ssp(
    ssp_path: str | Path,
    system: str | None = None,
    parameter_set: str | None = None,
    step_size: float | None = None,
    stop_time: float | None = None,
    input_extrapolation: bool = False,
    algorithm: str = "jacobi",
):
    """Run one SSD of an archive with one parameter set; a :class:`cosim.variants.Run`.

    Step and stop time default to the SSD's DefaultExperiment. The coupling
    defaults to the SSP engines' (libcosim, ecos): Jacobi with the inputs held
    over each step, so that an archive gives the same numbers here as there;
    ``algorithm="gauss-seidel"`` and ``input_extrapolation=True`` give this
    master's more accurate coupling (cosim/README_ssp.md: how much they differ).
    """
    from mastsway.configure import operator_from_parameters

    from .metrics import compute_metrics
    from .variants import (
        PLANT_MODELS,
        Run,
        driver_command,
        plant_command,
        sway_reference,
        tractor_record,
    )

    with extraction_budget():  # the archive and every component's FMU: one limit
        loaded = load_system(ssp_path, system, parameter_set)
        try:
            step = step_size if step_size is not None else (loaded.step_size or DEFAULT_STEP)
            stop = stop_time if stop_time is not None else (loaded.stop_time or DEFAULT_STOP)
            result = cosimulate(
                loaded.system,
                step,
                stop,
                input_extrapolation=input_extrapolation,
                algorithm=algorithm,
            )
        finally:
            loaded.close()
    signals: dict = {}
    manoeuvre = None
    plant: tuple[str, dict] = ("LumpedPlant", {})
    for spec in loaded.system.components:
        model = spec.fmu.stem
        if model == "Operator":
            manoeuvre, _ = operator_from_parameters(spec.parameters)
        if model in PLANT_MODELS:
            plant = (model, spec.parameters)
        for key, variable in _METRIC_SIGNALS.get(model, {}).items():
            signals[key] = result[f"{spec.name}.{variable}"]
    if manoeuvre is None:
        from mastsway.manoeuvre import Manoeuvre

        manoeuvre = Manoeuvre()
    models = {spec.name: spec.fmu.stem for spec in loaded.system.components}
    metrics = compute_metrics(
        result.time,
        result["plant.deflection"],
        signals.pop("deflection_rate"),
        sway_reference(plant[0], plant[1], manoeuvre),
        plant_command=plant_command(models, loaded.system.connections, result),
        driver_command=driver_command(models, loaded.system.connections, result),
        **tractor_record(models, result),
        **signals,
    )
    return Run(loaded.name, result, metrics)


def describe(ssp_path: str | Path) -> str:
    """Text listing of an archive: every variant's default SSD, its components,
    connections, parameter set and default experiment, and its other
    operating points (one SSD each)."""
    index = archive_index(ssp_path)
    lines = []
    for variant in dict.fromkeys(e.system for e in index):
        loaded = load_system(ssp_path, variant)
        loaded.close()
        lines.append(f"{loaded.ssd} (variant {variant})")
        for c in loaded.system.components:
            lines.append(f"  component {c.name}: {c.fmu.name}")
        for connection in loaded.system.connections:
            lines.append(f"  connection {connection.source} -> {connection.target}")
        lines.append(f"  parameter set: {', '.join(loaded.parameter_sets) or 'none'}")
        if loaded.step_size:
            lines.append(
                f"  default experiment: step {loaded.step_size:g} s, stop {loaded.stop_time:g} s"
            )
        points = selectable_sets(ssp_path, variant, index)
        lines.append(f"  operating points ({len(points)}, one SSD each): {', '.join(points)}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    from .helpformat import PlainHelpFormatter

    parser = argparse.ArgumentParser(
        prog="python -m cosim.ssp",
        description="write the SSP archives of every variant",
        formatter_class=PlainHelpFormatter,
    )
    parser.add_argument(
        "--build",
        type=Path,
        default=DEFAULT_BUILD_DIR,
        help="folder of the FMUs, where the archives go (default: build/ of this checkout)",
    )
    parser.add_argument(
        "--heights",
        type=parse_heights,
        metavar="H,H,...",
        help="with --loads: also a parameter set at every scheduled grid point, "
        "fork heights (180 to 360 in) with their unit (290in) or bare in inches",
    )
    parser.add_argument(
        "--loads",
        type=parse_loads,
        metavar="L,L,...",
        help="loads (0 to 3000 lb) with their unit (1000lb) or bare in pounds",
    )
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
