"""Build the project's FMUs into ``build/``.

``python -m fmubuild --out build`` builds every FMU with pythonfmu, then
replaces pythonfmu's model description with a complete one written from
:mod:`mastsway.interfaces`:

* a unit on every Real variable and UnitDefinitions with SI base-unit
  exponents (pythonfmu writes no units);
* a description on every variable, min and max where physics demands them;
* a DefaultExperiment;
* a correct ModelStructure: Outputs with their direct input dependencies
  and the InitialUnknowns that FMI 2.0 requires (pythonfmu 0.7 omits them).

Each FMU bundles the physics package :mod:`mastsway` and the slave glue
:mod:`mastsway_fmi` in its resources, so it needs nothing from this
repository at run time, only a Python with numpy and scipy (README); the
runtime imports them, and pythonfmu's copy, from the FMU's own folder with
``resources/mastsway_bundle.py`` (:mod:`fmubuild.bundle_loader`).
"""

from __future__ import annotations

import importlib.util
import os
import shlex
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from dataclasses import dataclass
from pathlib import Path

from mastsway.interfaces import UNITS, FmuInterface, all_interfaces

SRC = Path(__file__).resolve().parent.parent
#: Packages copied into every FMU's resources folder.
BUNDLED_PACKAGES = (SRC / "mastsway", SRC / "mastsway_fmi")
#: What the runtime runs to import them (and pythonfmu's, which its builder bundles)
#: from the FMU's own folder, whole, without sys.path (bundle_loader.py): the loader
#: and the names, in import order.
BUNDLE_LOADER = Path(__file__).resolve().parent / "bundle_loader.py"
BUNDLED_NAMES = ("pythonfmu", "mastsway", "mastsway_fmi")
#: The FMI runtime (C) that replaces pythonfmu's binary, see fmu_src/fmi_runtime/README.md:
#: the FMI layer, the value buffer and the dispatcher of a model's native step, in every
#: FMU's binary; ``native_model.h`` there is a native step's contract.
RUNTIME_DIR = SRC / "fmi_runtime"
RUNTIME_SOURCES = (RUNTIME_DIR / "mastsway_fmi2.c", RUNTIME_DIR / "python_loader.c")
#: How every C source of a binary is compiled (the native steps' as the runtime's):
#: -ffp-contract=off, no fused multiply-add, so that a native step gives the numbers of
#: the slave's Python to the bit.
C_FLAGS = ("-O2", "-std=c11", "-ffp-contract=off", "-D_GNU_SOURCE", "-Wall", "-Wextra",
           "-Werror", "-fPIC", "-fvisibility=hidden", f"-I{RUNTIME_DIR}")
#: The oldest glibc the runtime runs with (manylinux2014's baseline).
GLIBC_BASELINE = "2.17"


@dataclass(frozen=True)
class FmuSource:
    """Where one FMU's slave lives, and its native step's C if it has one.

    Attributes
    ----------
    model_identifier : str
        The FMU's model identifier.
    script : Path
        The slave's module (``fmu_src/<model>/mastsway_<model>.py``).
    native : tuple of Path
        The C sources of the model's native step, linked into this FMU's binary
        alone: one of them defines the table ``mastsway_native_step``
        (``fmu_src/fmi_runtime/native_model.h``). Empty: the binary is the runtime
        alone, and every step is Python's.
    """

    model_identifier: str
    script: Path
    native: tuple[Path, ...] = ()


#: The lumped plant's native step, beside the Python it mirrors (LinearPlantSlave); its
#: linear step (linear_plant_step.h there) is the continuous plant's too.
LINEAR_PLANT_NATIVE = SRC / "mastsway_fmi" / "native_linear_plant.c"

def model_folder(model_identifier: str, folder: str,
                 native: tuple[Path, ...] | None = None) -> FmuSource:
    """The FMU whose slave and native step live in ``fmu_src/<folder>/`` by the
    convention: ``mastsway_<folder>.py`` and ``native_<folder>.c`` (``native``: other
    C instead). Adding a model means adding such a folder and a line here."""
    here = SRC / folder
    return FmuSource(model_identifier, here / f"mastsway_{folder}.py",
                     (here / f"native_{folder}.c",) if native is None else native)


#: Every FMU the project builds: model identifier and its folder.
FMU_SOURCES = (
    model_folder("LumpedPlant", "lumped_plant", native=(LINEAR_PLANT_NATIVE,)),
    model_folder("Operator", "operator"),
    model_folder("Dashpot", "dashpot"),
    model_folder("ProofMassActuator", "proof_mass"),
    model_folder("ContinuousPlant", "continuous_plant"),
    model_folder("InputShaper", "input_shaper"),
    model_folder("TractionDrive", "traction_drive"),
    model_folder("Accelerometer", "accelerometer"),
    model_folder("WheelEncoder", "wheel_encoder"),
    model_folder("SwayObserver", "sway_observer"),
    model_folder("ReachPlant", "reach_plant", native=(LINEAR_PLANT_NATIVE,)),
    model_folder("ReachRam", "reach_ram"),
    model_folder("ReachLqg", "reach_lqg"),
)

_BASE_UNIT_ORDER = ("kg", "m", "s", "A", "K", "mol", "cd", "rad")


def build_all(out_dir: Path) -> list[Path]:
    """Build every FMU into ``out_dir``; return the paths written."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    interfaces = all_interfaces()
    with tempfile.TemporaryDirectory(prefix="fmubuild_runtime_") as tmp:
        binaries = compile_binaries(FMU_SOURCES, Path(tmp))
        return [build_one(source, interfaces[source.model_identifier], out_dir,
                          binaries[source.model_identifier])
                for source in FMU_SOURCES]


def runtime_compiler() -> list[str]:
    """The command that compiles the runtime for glibc :data:`GLIBC_BASELINE`.

    Zig's C compiler (the ``ziglang`` package) targets any glibc version;
    ``MASTSWAY_FMU_CC`` names another compiler command instead (its binary
    then needs the glibc of the machine that built it).
    """
    override = os.environ.get("MASTSWAY_FMU_CC")
    if override:
        return shlex.split(override)
    if importlib.util.find_spec("ziglang") is None:
        raise RuntimeError("the ziglang package is missing (pip install ziglang): it compiles "
                           f"the FMU runtime for glibc {GLIBC_BASELINE}; or set MASTSWAY_FMU_CC "
                           "to a C compiler command")
    # -P: the folder the build runs in is not on sys.path (a ziglang.py there is not run)
    return [sys.executable, "-P", "-m", "ziglang", "cc", "-target",
            f"x86_64-linux-gnu.{GLIBC_BASELINE}"]


def compile_binaries(sources, folder: Path) -> dict[str, Path]:
    """Compile each FMU's binary into ``folder``: model identifier -> shared library.

    A binary is the FMI runtime (:data:`RUNTIME_SOURCES`) and the FMU's own native
    step (:attr:`FmuSource.native`), no other model's. Every C source is compiled once
    into an object (the runtime's and a native step two FMUs share), and each FMU's
    objects are linked into its library. The library links no libpython: it finds
    and loads a Python when an FMU is instantiated (fmu_src/fmi_runtime/README.md). No
    Python headers are needed: the C API it uses is declared in ``python_api.h``.
    """
    folder = Path(folder)
    objects: dict[Path, Path] = {}

    def object_of(source: Path) -> Path:
        if source not in objects:
            target = folder / f"{len(objects)}_{source.stem}.o"
            _compile([*C_FLAGS, "-c", str(source), "-o", str(target)], f"compiling {source.name}")
            objects[source] = target
        return objects[source]

    runtime = [object_of(source) for source in RUNTIME_SOURCES]
    binaries = {}
    for fmu in sources:
        target = folder / f"{fmu.model_identifier}.so"
        # the compile flags at the link too: Zig then links the libraries it built for them
        linked = [*runtime, *map(object_of, fmu.native)]
        _compile([*C_FLAGS, "-shared", *map(str, linked), "-o", str(target), "-ldl", "-lpthread"],
                 f"linking {fmu.model_identifier}'s binary")
        binaries[fmu.model_identifier] = target
    return binaries


def _compile(arguments: list[str], what: str) -> None:
    """Run :func:`runtime_compiler` with ``arguments``; its words on failure."""
    command = [*runtime_compiler(), *arguments]
    try:
        done = subprocess.run(command, capture_output=True, text=True)
    except OSError as exc:
        raise RuntimeError(f"cannot run the C compiler {command[0]!r}: {exc}") from None
    if done.returncode != 0:
        raise RuntimeError(f"{what} failed:\n{' '.join(command)}\n{done.stderr}")


def build_one(source: FmuSource, interface: FmuInterface, out_dir: Path,
              binary: Path) -> Path:
    """Build one FMU with pythonfmu, put in its binary, write the model description."""
    from pythonfmu import FmuBuilder  # build-time dependency only

    with tempfile.TemporaryDirectory(prefix="fmubuild_") as tmp:
        raw = FmuBuilder.build_FMU(
            source.script,
            dest=Path(tmp),
            project_files=[str(p) for p in BUNDLED_PACKAGES],
        )
        raw = Path(raw)
        if raw.stem != interface.model_identifier:
            raise RuntimeError(f"{source.script.name} built {raw.name}, expected "
                               f"{interface.model_identifier}.fmu")
        target = out_dir / raw.name
        _assemble(raw, target, interface, binary)
    return target


def _assemble(raw: Path, target: Path, interface: FmuInterface, binary: Path) -> None:
    """Copy pythonfmu's FMU, swapping in our binary and the full model description."""
    identifier = interface.model_identifier
    # a fresh exclusive name beside the target (never a planted file or link), renamed
    # into place whole
    fd, name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".part", dir=target.parent)
    tmp_target = Path(name)
    try:
        with zipfile.ZipFile(raw) as zin, os.fdopen(fd, "wb") as handle, \
                zipfile.ZipFile(handle, "w", zipfile.ZIP_DEFLATED) as zout:
            generated = ET.fromstring(zin.read("modelDescription.xml"))
            _check_matches_interface(generated, interface)
            xml = model_description_xml(interface, generated)
            for item in zin.infolist():
                # pythonfmu's binaries are replaced by ours (linux64 only); a native
                # step's C in a bundled package is in the binaries that link it
                name = item.filename
                if name == "modelDescription.xml" or name.startswith("binaries/") or \
                        (name.startswith("resources/") and name.endswith((".c", ".h"))):
                    continue
                zout.writestr(item, zin.read(item.filename))
            zout.write(binary, f"binaries/linux64/{identifier}.so")
            zout.writestr("resources/slaveclass.txt", identifier + "\n")
            zout.write(BUNDLE_LOADER, "resources/mastsway_bundle.py")
            zout.writestr("resources/mastsway_bundle.txt", "\n".join(BUNDLED_NAMES) + "\n")
            # The runtime refuses an fmi2Instantiate whose GUID is not this build's.
            zout.writestr("resources/mastsway_guid.txt", generated.get("guid") + "\n")
            # The build's Python environment: the runtime's second choice in a
            # non-Python host, after MASTSWAY_FMU_PYTHON (fmi_runtime/README.md).
            zout.writestr("resources/mastsway_python.txt", sys.executable + "\n")
            zout.writestr("modelDescription.xml", xml)
        os.chmod(tmp_target, 0o644)
        os.replace(tmp_target, target)
    finally:
        tmp_target.unlink(missing_ok=True)


def _check_matches_interface(generated: ET.Element, interface: FmuInterface) -> None:
    """pythonfmu's value references must be the interface order."""
    names = [sv.get("name") for sv in generated.iter("ScalarVariable")]
    refs = [int(sv.get("valueReference")) for sv in generated.iter("ScalarVariable")]
    expected = [v.name for v in interface.variables]
    if names != expected or refs != list(range(len(expected))):
        raise RuntimeError(f"{interface.model_identifier}: slave variables {names} do not match "
                           f"the interface {expected}")


def _fmt(value) -> str:
    if isinstance(value, str):
        return value
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    return repr(float(value))  # shortest repr that round-trips a double


def model_description_xml(interface: FmuInterface, generated: ET.Element) -> bytes:
    """The complete modelDescription.xml for ``interface``.

    ``generated`` is pythonfmu's description, from which the GUID, the
    generation stamp and the CoSimulation capabilities are kept.
    """
    root = ET.Element("fmiModelDescription", {
        "fmiVersion": "2.0",
        "modelName": interface.model_identifier,
        "guid": generated.get("guid"),
        "description": interface.description,
        "author": generated.get("author", ""),
        "version": generated.get("version", ""),
        "license": generated.get("license", ""),
        "generationTool": f"{generated.get('generationTool')} + mastsway fmubuild",
        "generationDateAndTime": generated.get("generationDateAndTime"),
        "variableNamingConvention": "structured",
    })
    cosim = dict(generated.find("CoSimulation").attrib)
    cosim["canInterpolateInputs"] = "true" if interface.can_interpolate_inputs else "false"
    # Every slave saves its whole state (mastsway_fmi.snapshot).
    cosim["canGetAndSetFMUstate"] = "true"
    cosim["canSerializeFMUstate"] = "true"
    ET.SubElement(root, "CoSimulation", cosim)

    used_units = sorted({v.unit for v in interface.variables if v.type == "Real"})
    units = ET.SubElement(root, "UnitDefinitions")
    for name in used_units:
        unit = ET.SubElement(units, "Unit", {"name": name})
        exponents = UNITS[name]
        ET.SubElement(unit, "BaseUnit",
                      {k: str(exponents[k]) for k in _BASE_UNIT_ORDER if k in exponents})

    categories = generated.find("LogCategories")
    if categories is not None:
        root.append(categories)

    start, stop, step = interface.default_experiment
    ET.SubElement(root, "DefaultExperiment",
                  {"startTime": _fmt(start), "stopTime": _fmt(stop), "stepSize": _fmt(step)})

    variables = ET.SubElement(root, "ModelVariables")
    for vr, var in enumerate(interface.variables):
        attrs = {"name": var.name, "valueReference": str(vr), "description": var.description,
                 "causality": var.causality, "variability": var.effective_variability}
        if var.causality == "calculatedParameter":
            attrs["initial"] = "calculated"
        sv = ET.SubElement(variables, "ScalarVariable", attrs)
        type_attrs = {}
        if var.type == "Real":
            type_attrs["unit"] = var.unit
        if var.min is not None:
            type_attrs["min"] = _fmt(var.min)
        if var.max is not None:
            type_attrs["max"] = _fmt(var.max)
        if var.start is not None:
            type_attrs["start"] = _fmt(var.start)
        ET.SubElement(sv, var.type, type_attrs)

    index = {v.name: i + 1 for i, v in enumerate(interface.variables)}  # 1-based, as FMI
    parameters = [index[v.name] for v in interface.variables if v.causality == "parameter"]
    structure = ET.SubElement(root, "ModelStructure")
    outputs = ET.SubElement(structure, "Outputs")
    for name in interface.names("output"):
        deps = sorted(index[d] for d in interface.feedthrough.get(name, ()))
        ET.SubElement(outputs, "Unknown", _unknown(index[name], deps))
    initial = ET.SubElement(structure, "InitialUnknowns")
    for var in interface.variables:
        if var.causality in {"output", "calculatedParameter"}:
            deps = sorted(parameters + [index[d] for d in interface.feedthrough.get(var.name, ())])
            ET.SubElement(initial, "Unknown", _unknown(index[var.name], deps))

    ET.indent(root, space="  ")
    return ET.tostring(root, encoding="UTF-8", xml_declaration=True)


def _unknown(index: int, dependencies: list[int]) -> dict[str, str]:
    return {"index": str(index),
            "dependencies": " ".join(str(d) for d in dependencies),
            "dependenciesKind": " ".join("dependent" for _ in dependencies)}
