"""The variants as SSP 1.0 archives: schema-valid, readable the same way by
three engines, and refused with one clear line when broken.

References: the SSP 1.0 XSD schemas that fmpy ships (validation); libcosim
(libcosimpy) and ecos (ecospy), two independent engines, for the results.
Our master's Jacobi mode is their algorithm, so they must agree to rounding
(1e-9 m). Our default Gauss-Seidel differs from Jacobi by one step of delay on
the plant-to-controller connections; the bound for that is derived in
cosim.analysis.jacobi_delay_bound and checked here.
"""

import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest
from lxml import etree

from cosim.engines import gauss_seidel_against_jacobi, run_ecos, run_fmpy, run_libcosim
from cosim.fmu import CosimError
from cosim.master import cosimulate
from cosim.ssp import (NS, archive_variants, load_system, main, selectable_sets, validate_ssd,
                       validate_ssv, write_archive)
from cosim.variants import load_variant, run_variant, variant_names
from mastsway.configure import parameter_sets
from mastsway.parameters import TABLE_A2
from mastsway.schedule import operating_point, operating_points, table_a2_points
from mastsway.units import in_to_m, lb_to_kg

SETS = ["seed_default", "h300in_load750lb", "h180in_load3000lb"]
SIGNALS = ["plant.deflection", "plant.tractor_velocity", "plant.tip_velocity",
           "plant.tip_acceleration", "plant.deflection_rate"]


#: Every variant on the continuous mast too, but those on the reach plant (its ram's
#: input no other plant has: Variant.with_plant refuses them).
CONTINUOUS = [f"{v}_continuous" for v in variant_names()
              if load_variant(v).plant_model() != "ReachPlant"]


def test_an_archive_per_variant_and_one_with_all(archives):
    assert set(archives) == set(variant_names()) | set(CONTINUOUS) | {"variants"}
    held = archive_variants(archives["variants"])
    assert held[0] == "open_loop"  # its SystemStructure.ssd
    assert sorted(held) == sorted(variant_names() + CONTINUOUS)
    for name in variant_names() + CONTINUOUS:
        loaded = load_system(archives["variants"], name)
        loaded.close()
        assert loaded.name == name
        assert loaded.ssd == ("SystemStructure.ssd" if name == "open_loop" else f"{name}.ssd")


def test_continuous_twin_swaps_only_the_plant(archives):
    lumped, continuous = (load_system(archives[n]) for n in ("pma_active", "pma_active_continuous"))
    lumped.close()
    continuous.close()
    assert [c.fmu.name for c in continuous.system.components] == \
        ["ContinuousPlant.fmu", "Operator.fmu", "ProofMassActuator.fmu"]
    assert continuous.system.connections == lumped.system.connections
    assert continuous.system.components[2].parameters == lumped.system.components[2].parameters


def test_every_ssd_and_ssv_passes_the_schema(archives):
    count = 0
    for path in archives.values():
        with zipfile.ZipFile(path) as z:
            for member in z.namelist():
                if member.endswith(".ssd"):
                    validate_ssd(etree.fromstring(z.read(member)))
                    count += 1
                elif member.endswith(".ssv"):
                    validate_ssv(etree.fromstring(z.read(member)))
                    count += 1
    assert count > 100


def test_schema_validation_rejects_a_broken_ssd(archives):
    root = etree.fromstring(zipfile.ZipFile(archives["dashpot"]).read("SystemStructure.ssd"))
    root.find("ssd:System", NS).tag = "{%s}Sys" % NS["ssd"]
    with pytest.raises(CosimError, match="SSP 1.0 schema"):
        validate_ssd(root)


def test_written_the_way_every_engine_reads(archives):
    text = zipfile.ZipFile(archives["pma_active"]).read("SystemStructure.ssd").decode()
    for prefix in ("ssd", "ssc", "ssv"):
        assert f'xmlns:{prefix}="{NS[prefix]}"' in text
    root = etree.fromstring(text.encode())
    units = {u.get("name") for u in root.findall("ssd:Units/ssc:Unit", NS)}
    for connector in root.iter("{%s}Connector" % NS["ssd"]):
        typed = list(connector)
        assert len(typed) == 1 and etree.QName(typed[0]).localname == "Real"
        assert typed[0].get("unit") in units
    fixed = root.find("ssd:DefaultExperiment/ssd:Annotations/ssc:Annotation/osp:Algorithm/"
                      "osp:FixedStepAlgorithm", NS)
    assert float(fixed.get("baseStepSize")) == 1e-3
    assert len(root.findall("ssd:System/ssd:Elements/ssd:Component", NS)) == 3


def test_parameter_sets_are_the_seed_default_and_table_a2(archives):
    loaded = load_system(archives["dashpot"])
    loaded.close()
    assert loaded.parameter_sets == ["seed_default"]  # the default SSD binds it alone
    assert selectable_sets(archives["dashpot"]) == ["seed_default"] + [p.name for p in TABLE_A2]
    ssv = etree.fromstring(zipfile.ZipFile(archives["dashpot"]).read(
        "resources/dashpot__h180in_load3000lb__plant.ssv"))
    values = {p.get("name"): p[0] for p in ssv.findall("ssv:Parameters/ssv:Parameter", NS)}
    assert float(values["natural_frequency"].get("value")) == pytest.approx(1.2750, rel=1e-12)
    assert values["payload_mass"].get("unit") == "kg"
    assert float(values["payload_mass"].get("value")) == pytest.approx(3000 * 0.45359)


def test_an_archive_with_a_grid_of_scheduled_sets(build_dir, tmp_path):
    # `python -m cosim.ssp --heights 270 --loads 1000` adds such sets; the set's
    # plant follows the schedule between Table A2's rows.
    grid = operating_points([in_to_m(270.0)], [lb_to_kg(1000.0)])
    path = write_archive(tmp_path / "dashpot.ssp", [load_variant("dashpot")], build_dir,
                         table_a2_points() + grid)
    loaded = load_system(path, parameter_set="h270in_load1000lb")
    loaded.close()
    assert loaded.ssd == "dashpot__h270in_load1000lb.ssd"
    assert selectable_sets(path)[-1] == "h270in_load1000lb"
    plant = loaded.system.components[0].parameters
    f_n, zeta = operating_point(in_to_m(270.0), lb_to_kg(1000.0))
    assert plant["natural_frequency"] == pytest.approx(f_n, rel=1e-12)
    assert plant["damping_ratio"] == pytest.approx(zeta, rel=1e-12)
    for set_name in selectable_sets(path):
        validate_ssv(etree.fromstring(zipfile.ZipFile(path).read(
            f"resources/dashpot__{set_name}__plant.ssv")))


@pytest.mark.parametrize("argv,code,message", [
    (["--heights", "100", "--loads", "0"], 1, "--heights: 100 in is outside"),
    (["--heights", "270", "--loads", "3001"], 1, "--loads: 3001 lb is outside"),
    (["--heights", "270"], 2, "--heights and --loads go together"),
    (["--heights", "2x0", "--loads", "0"], 2, "'2x0': expected numbers")])
def test_grid_arguments_outside_the_schedule_are_refused(argv, code, message, build_dir,
                                                        tmp_path, capsys):
    # With the real FMUs, so that only the grid can be what is refused.
    build = tmp_path / "build"
    shutil.copytree(build_dir, build)
    before = sorted(build.iterdir())
    try:
        result = main(["--build", str(build)] + argv)
    except SystemExit as stop:  # argparse's usage errors
        result = stop.code
    assert result == code
    assert message in capsys.readouterr().err
    assert sorted(build.iterdir()) == before  # nothing written


def test_ssp_run_equals_the_variant_run(archives, build_dir):
    # The default SSD binds the parameter source's default: same as the TOML variant.
    loaded = load_system(archives["pma_active"])
    try:
        from_ssp = cosimulate(loaded.system, 1e-2, 10.0, input_extrapolation=True)
    finally:
        loaded.close()
    from_toml = run_variant("pma_active", 1e-2, 10.0, build_dir).result
    assert np.array_equal(from_ssp["plant.deflection"], from_toml["plant.deflection"])


def test_a_parameter_set_changes_the_plant(archives):
    loaded = load_system(archives["open_loop"], parameter_set="h180in_load0lb")
    loaded.close()
    plant = loaded.system.components[0].parameters
    expected = parameter_sets()["h180in_load0lb"]["LumpedPlant"]
    assert plant == pytest.approx(expected)


#: Variants whose controller reads sensors (tests/test_onboard.py).
WITH_SENSORS = {"observer_lqg", "observer_dashpot"}
#: Variants that damp the sway through the reach ram (their own sensors, ReachRam.fmu).
REACH = {"reach_lqg", "reach_absorber"}
ENGINE_VARIANTS = sorted(variant_names()) + ["dashpot_continuous", "pma_active_continuous"]
#: make test: every variant at one of the three sets in turn (so every set runs), 2.5 s
#: (the acceleration and its end: every component's outputs change, every coupling acts);
#: make test-long: every variant at every set, 10 s (the braking too).
ENGINE_CASES = [pytest.param(v, SETS[i % len(SETS)], 2.5, id=f"quick-{v}-{SETS[i % len(SETS)]}")
                for i, v in enumerate(ENGINE_VARIANTS)] + [
    pytest.param(v, s, 10.0, id=f"long-{v}-{s}", marks=pytest.mark.long)
    for s in SETS for v in ENGINE_VARIANTS]


@pytest.mark.parametrize("variant,parameter_set,stop", ENGINE_CASES)
def test_three_engines_agree(archives, variant, parameter_set, stop):
    ssp, h = archives[variant], 1e-3
    jacobi = run_fmpy(ssp, parameter_set, h, stop, SIGNALS, algorithm="jacobi")[:, 0]
    libcosim = run_libcosim(ssp, parameter_set, h, stop, ["plant.deflection"])[:, 0]
    ecos = run_ecos(ssp, parameter_set, h, stop, ["plant.deflection"])[:, 0]
    # Same algorithm (fixed-step Jacobi): equal to rounding. libcosim does not show t0.
    assert np.max(np.abs(libcosim[1:] - jacobi[1:])) < 1e-9
    assert np.max(np.abs(ecos - jacobi)) < 1e-9
    # Our Gauss-Seidel: one step less delay on the controller's inputs; the
    # bound comes from the linear closed loop (python-control), the difference
    # from the co-simulations.
    if variant in WITH_SENSORS:
        # no linear model to bound the difference (seeded noise, a time-varying Kalman
        # filter); the observer takes its samples to be of the Gauss-Seidel master's age,
        # so under Jacobi they are a step older than it assumes: measured 0.4-0.7% of the
        # peak deflection at 1 ms (seed default and 180 in / 3000 lb, 2.5 and 10 s)
        gs = run_fmpy(ssp, parameter_set, h, stop, ["plant.deflection"])[:, 0]
        assert np.max(np.abs(gs - jacobi)) <= 0.01 * np.max(np.abs(jacobi))
        return
    if variant in REACH:
        # likewise seeded noise and time-varying gains; the reach controller takes the
        # Jacobi timing (samples a step old, its command applied a step later: its
        # defaults), which the Gauss-Seidel loop beats by a step: measured 0.4-1.5% of
        # the peak deflection for reach_lqg, 2.4-4.1% for reach_absorber (its 50 Hz
        # force loop), at the three sets, 1 ms, 2.5 and 10 s
        gs = run_fmpy(ssp, parameter_set, h, stop, ["plant.deflection"])[:, 0]
        bound = 0.02 if variant == "reach_lqg" else 0.05
        assert np.max(np.abs(gs - jacobi)) <= bound * np.max(np.abs(jacobi))
        return
    difference, bound = gauss_seidel_against_jacobi(ssp, parameter_set, h, stop, jacobi)
    print(f"{variant} {parameter_set}: GS - Jacobi {difference:.2e} m, bound {bound:.2e} m")
    if variant == "open_loop":
        assert difference < 1e-9  # the plant is first: nothing to delay
    elif bound == 0.0:
        pytest.fail("no bound for a variant with a controller")
    else:
        assert 1e-9 < difference <= bound


@pytest.mark.parametrize("variant", ["dashpot_scheduled", "pma_active", "shaper_dashpot"])
def test_the_bounds_impulse_norms_are_python_controls(variant):
    # cosim.analysis.impulse_l1_norms computes the impulse responses the bound
    # integrates by powers of exp(A h) in blocks; python-control's impulse_response
    # steps the same grid one sample at a time. Equal to rounding (1e-12 relative;
    # measured 4e-14), on the grid the bound uses.
    import control

    from cosim.analysis import impulse_l1_norms, interconnected, linear_variant

    times = np.linspace(0.0, 120.0, 120001)
    systems = [interconnected(variant)]
    if variant == "shaper_dashpot":
        systems.append(linear_variant(variant).control_system())
    for system in systems:
        reference = [float(np.trapezoid(np.abs(np.asarray(control.impulse_response(
            system, T=times, input=j).outputs).reshape(-1)), times))
            for j in range(system.ninputs)]
        assert impulse_l1_norms(system, times) == pytest.approx(reference, rel=1e-12)


def broken_copy(source: Path, tmp_path: Path, edit) -> Path:
    """Copy an archive, letting ``edit(workdir)`` change its files."""
    work = tmp_path / "unpacked"
    with zipfile.ZipFile(source) as z:
        z.extractall(work)
    edit(work)
    target = tmp_path / "broken.ssp"
    with zipfile.ZipFile(target, "w") as z:
        for f in sorted(work.rglob("*")):
            if f.is_file():
                z.write(f, f.relative_to(work).as_posix())
    shutil.rmtree(work)
    return target


def replace_in(path: Path, old: str, new: str):
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new, 1))


BROKEN = {
    "missing FMU": (lambda w: (w / "resources" / "Dashpot.fmu").unlink(),
                    "component controller: FMU resources/Dashpot.fmu is missing"),
    "unknown variable": (lambda w: replace_in(w / "SystemStructure.ssd",
                                              'endConnector="tractor_control_force"',
                                              'endConnector="no_such_input"'),
                         "has no connector 'no_such_input'"),
    "type mismatch": (lambda w: replace_in(w / "SystemStructure.ssd",
                                           '<ssd:Connector name="tip_velocity" kind="input">\n'
                                           '            <ssc:Real unit="m/s"/>',
                                           '<ssd:Connector name="tip_velocity" kind="input">\n'
                                           '            <ssc:Integer/>'),
                      "connector tip_velocity is Integer but the FMU's variable is Real"),
    "unit mismatch": (lambda w: replace_in(w / "SystemStructure.ssd",
                                           '<ssd:Connector name="tip_velocity" kind="input">\n'
                                           '            <ssc:Real unit="m/s"/>',
                                           '<ssd:Connector name="tip_velocity" kind="input">\n'
                                           '            <ssc:Real unit="m"/>'),
                      "connector tip_velocity has unit m but the FMU's variable has m/s"),
    "unknown parameter": (lambda w: replace_in(
        w / "resources" / "dashpot__seed_default__plant.ssv",
        'name="payload_mass"', 'name="paylod_mass"'), "unknown parameter 'paylod_mass'"),
}


@pytest.mark.parametrize("case", list(BROKEN))
def test_broken_archives_fail_before_simulating(archives, tmp_path, case):
    edit, message = BROKEN[case]
    broken = broken_copy(archives["dashpot"], tmp_path, edit)
    done = subprocess.run([sys.executable, "-m", "cosim", "run", str(broken), "--out",
                           str(tmp_path / "out")], capture_output=True, text=True, timeout=300)
    assert done.returncode == 1
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), done.stderr
    assert message in lines[0]
    assert not (tmp_path / "out").exists()  # nothing was simulated or written


def test_corrupt_archive(tmp_path):
    bad = tmp_path / "bad.ssp"
    bad.write_bytes(b"PK\x03\x04 truncated")
    with pytest.raises(CosimError, match="not a valid SSP archive"):
        load_system(bad)


def test_list_shows_variants_components_connections_and_what_each_engine_runs(archives):
    done = subprocess.run([sys.executable, "-m", "cosim", "list", str(archives["variants"])],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    for text in ("pma_active.ssd (variant pma_active)",
                 "component actuator: ProofMassActuator.fmu",
                 "connection actuator.tip_force -> plant.tip_force",
                 "operating points (13, one SSD each): seed_default, h360in_load0lb",
                 "variant pma_active: by default pma_active.ssd, parameter set seed_default",
                 "libcosim     CosimExecution.from_ssp_file('<variants.ssp unpacked>/"
                 "pma_active__SET.ssd')",
                 "ecos         ecos simulate --path <variants.ssp unpacked, pma_active__SET.ssd "
                 "copied to SystemStructure.ssd> --parameterSet SET",
                 "fmpy         python -m cosim run variants.ssp --system pma_active "
                 "--parameters SET"):
        assert text in done.stdout
    done = subprocess.run([sys.executable, "-m", "cosim", "list", str(archives["dashpot"])],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    for text in ("variant dashpot: by default SystemStructure.ssd, parameter set seed_default",
                 "fmpy         python -m cosim run dashpot.ssp  (our master)",
                 "libcosim     CosimExecution.from_ssp_file('dashpot.ssp')",
                 "ecos         ecos simulate --path dashpot.ssp --parameterSet seed_default"):
        assert text in done.stdout
    # a folder: one row per variant of every archive, default SSD and set
    from cosim.engines import archives_listing
    rows = [r.split() for r in archives_listing(archives["dashpot"].parent).splitlines()[1:-1]]
    assert len(rows) == 2 * (len(variant_names()) + len(CONTINUOUS))  # archives + variants.ssp
    assert ["variants.ssp", "dashpot", "dashpot.ssd", "(seed_default)", "12",
            "(dashpot__<set>.ssd)"] in rows
    assert all(r[2] == "SystemStructure.ssd" for r in rows if r[0] != "variants.ssp")


def test_engines_command_line(archives, tmp_path, capsys):
    from cosim.engines import main as engines_main

    assert engines_main([str(archives["dashpot"]), "--parameters", "h180in_load3000lb",
                         "--step", "1e-3", "--stop", "2", "--bound",
                         "--out", str(tmp_path / "e.csv")]) == 0
    out = capsys.readouterr().out
    for engine in ("fmpy", "fmpy_jacobi", "libcosim", "ecos"):
        assert f"  {engine} " in out
    assert "bound (cosim.analysis.jacobi_delay_bound)" in out and "% of it" in out
    assert (tmp_path / "e.csv").exists()
    with pytest.raises(SystemExit):  # a folder without --bound is a usage error
        engines_main([str(archives["dashpot"].parent)])
    assert "is a folder" in capsys.readouterr().err
    # a folder with --bound: every archive (variants.ssp left out) at the given set
    assert engines_main([str(archives["dashpot"].parent), "--bound", "--parameters",
                         "seed_default", "--stop", "1"]) == 0
    rows = capsys.readouterr().out.splitlines()[2:]
    assert sorted(r.split()[0] for r in rows) == sorted(f"{n}.ssp" for n in archives
                                                         if n != "variants")
    assert all(r.split()[1] == "seed_default" for r in rows)
    assert engines_main([str(tmp_path), "--bound"]) == 1  # no archives there
    assert "no .ssp archives" in capsys.readouterr().err


def _with_inner_file(ssp: Path, target: Path, fmu: str, member: str, text: str) -> Path:
    """A copy of ``ssp`` whose ``resources/<fmu>`` has ``member`` replaced by ``text``."""
    with zipfile.ZipFile(ssp) as outer, zipfile.ZipFile(target, "w") as out:
        for item in outer.infolist():
            data = outer.read(item)
            if item.filename == f"resources/{fmu}":
                inner_path = target.parent / fmu
                with zipfile.ZipFile(outer.open(item)) as inner, \
                        zipfile.ZipFile(inner_path, "w") as rewritten:
                    for entry in inner.infolist():
                        body = text.encode() if entry.filename == member else inner.read(entry)
                        rewritten.writestr(entry, body)
                data = inner_path.read_bytes()
            out.writestr(item, data)
    return target


@pytest.mark.parametrize("recorder", ["python", "csv"])
def test_ecos_with_an_fmu_that_fails_is_an_error_not_zeros(archives, tmp_path, recorder):
    # ecos logs an FMU's failed fmi2Instantiate at debug level and reports 0 for every
    # value of the instance it does not have; run_ecos must say so instead
    broken = _with_inner_file(archives["dashpot"], tmp_path / "broken.ssp", "LumpedPlant.fmu",
                              "resources/mastsway_guid.txt", "{not-this-build}\n")
    with pytest.raises(CosimError, match=r"ecos: an FMU reported an error, so ecos's numbers "
                                         r"are void: .*LumpedPlant.*GUID"):
        run_ecos(broken, "seed_default", 1e-3, 0.01, ["plant.deflection"], recorder=recorder)
    # the archive itself runs
    data = run_ecos(archives["dashpot"], "seed_default", 1e-3, 0.01, ["plant.deflection"],
                    recorder=recorder)
    assert data.shape == (11, 1) and data[-1, 0] != 0.0
