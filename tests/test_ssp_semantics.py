"""What the archives mean to an engine that reads them as SSP 1.0 says.

SSP 1.0 (section 5.3.2 ParameterBindings): a component's bindings apply in
document order, a value bound later overriding one bound earlier.
OMSimulator does exactly that; libcosim applies only the first binding and
ecos only a set it is asked for by name. So that all of them run the same
thing, each SSD binds exactly one parameter set: the default SSD of every
variant ``seed_default``, and every other operating point its own SSD
``<variant>-<set>.ssd`` (cosim/README_ssp.md).

The reader here is independent of cosim.ssp: it applies every binding in
document order, and the expected values come from the parameter source
(mastsway.configure.parameter_sets) and the variant files, not from the
archives. OMSimulator's annotation is checked the way OMSimulator reads it
(OpenModelica/OMSimulator, src/OMSimulatorLib: Model.cpp getSystemType,
SystemWC.cpp importFromSSD_SimulationInformation, ComRef.cpp re_ident):
prefixed element names matched literally, description ``oms-ma`` for the
fixed-step master, variant names ``[a-zA-Z][a-zA-Z0-9_]*`` (before v3.0.0-131;
``[a-zA-Z][a-zA-Z0-9_-]*`` after it), and an SSV of a variant only at
``resources/<its file name>`` (oms_activateVariant, Model.cpp; issue 23).
"""

import posixpath
import re
import zipfile

import pytest
from lxml import etree

from cosim.fmu import CosimError
from cosim.ssp import find_ssd, load_system
from cosim.variants import load_variant, variant_names
from mastsway.configure import parameter_sets

SSD = "http://ssp-standard.org/SSP1/SystemStructureDescription"
SSC = "http://ssp-standard.org/SSP1/SystemStructureCommon"
SSV = "http://ssp-standard.org/SSP1/SystemStructureParameterValues"
OSP = "http://opensimulationplatform.com/SSP/OSPAnnotations"
OMS = "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd"
NS = {"ssd": SSD, "ssc": SSC, "ssv": SSV, "osp": OSP, "oms": OMS}
SETS = parameter_sets()


def variant_of(archive_variant: str):
    """The variant a system of our archives is, read from the variant files."""
    if archive_variant.endswith("_continuous"):
        return load_variant(archive_variant.removesuffix("_continuous")).with_plant(
            "ContinuousPlant")
    return load_variant(archive_variant)


def expected_values(variant, set_name: str) -> dict[str, dict]:
    """Component -> the values an engine must apply: the set's values for the
    component's FMU, with the variant file's own parameters."""
    return {name: {**SETS[set_name].get(model, {}), **params}
            for name, model, params in variant.components}


def typed_value(typed):
    kind, text = etree.QName(typed).localname, typed.get("value")
    return {"Real": float, "Integer": int, "Boolean": lambda t: t == "true"}.get(
        kind, str)(text)


def standard_reading(z: zipfile.ZipFile, member: str) -> dict[str, dict]:
    """Component -> values, every binding applied in document order, last wins."""
    root = etree.fromstring(z.read(member))
    base = posixpath.dirname(member)
    out = {}
    for comp in root.iterfind("ssd:System/ssd:Elements/ssd:Component", NS):
        values = {}
        for binding in comp.iterfind("ssd:ParameterBindings/ssd:ParameterBinding", NS):
            if binding.get("source") is not None:
                ssv = etree.fromstring(z.read(posixpath.normpath(
                    posixpath.join(base, binding.get("source")))))
            else:
                ssv = binding.find("ssd:ParameterValues/ssv:ParameterSet", NS)
            for p in ssv.iterfind("ssv:Parameters/ssv:Parameter", NS):
                values[p.get("name")] = typed_value(p[0])
        out[comp.get("name")] = values
    return out


def expected_ssds(archive: str) -> dict[str, tuple[str, str]]:
    """SSD file -> (variant, parameter set) that our archives promise (README_ssp.md)."""
    if archive == "variants":
        held = sorted(variant_names()) + CONTINUOUS
        first = "open_loop"
    else:
        held, first = [archive], archive
    out = {}
    for variant in held:
        out["SystemStructure.ssd" if variant == first else f"{variant}.ssd"] = \
            (variant, "seed_default")
        for set_name in SETS:
            if set_name != "seed_default":
                out[f"{variant}__{set_name}.ssd"] = (variant, set_name)
    return out


#: The continuous twins the archives hold: every variant's but the reach plant's.
CONTINUOUS = [f"{v}_continuous" for v in sorted(variant_names())
              if load_variant(v).plant_model() != "ReachPlant"]


@pytest.mark.parametrize("archive", sorted(variant_names()) + CONTINUOUS + ["variants"])
def test_every_operating_point_reads_the_same_in_document_order(archives, archive):
    with zipfile.ZipFile(archives[archive]) as z:
        ssds = {n for n in z.namelist() if n.endswith(".ssd") and "/" not in n}
        promised = expected_ssds(archive)
        assert ssds == set(promised)  # one SSD per variant and operating point, no other
        for member, (variant_name, set_name) in promised.items():
            read = standard_reading(z, member)
            expected = expected_values(variant_of(variant_name), set_name)
            # every parameter of the set, with the set's value, and nothing else bound
            assert read == expected, f"{archive}.ssp/{member}"
            root = etree.fromstring(z.read(member))
            assert root.find("ssd:System", NS).get("name") == variant_name
            # a single binding per component: first-binding engines (libcosim) agree
            for comp in root.iterfind("ssd:System/ssd:Elements/ssd:Component", NS):
                assert len(comp.findall("ssd:ParameterBindings/ssd:ParameterBinding", NS)) == 1
    # our master picks the same SSD for each (variant, set)
    for member, (variant_name, set_name) in promised.items():
        assert find_ssd(archives[archive], variant_name, set_name).member == member


def test_the_standard_reading_would_have_caught_the_old_archives(archives, tmp_path):
    # The archives before issue 13 bound all 13 sets to each component,
    # seed_default first. Read as the standard says, the last set wins.
    work = tmp_path / "old"
    with zipfile.ZipFile(archives["dashpot"]) as z:
        z.extractall(work)
    ssd = work / "SystemStructure.ssd"
    root = etree.parse(str(ssd))
    for comp in root.iterfind("ssd:System/ssd:Elements/ssd:Component", NS):
        bindings = comp.find("ssd:ParameterBindings", NS)
        for set_name in list(SETS)[1:]:
            etree.SubElement(bindings, f"{{{SSD}}}ParameterBinding",
                             type="application/x-ssp-parameter-set",
                             source=f"resources/dashpot__{set_name}__{comp.get('name')}.ssv")
    root.write(str(ssd), xml_declaration=True, encoding="UTF-8")
    old = tmp_path / "old.ssp"
    with zipfile.ZipFile(old, "w") as z:
        for f in sorted(work.rglob("*")):
            if f.is_file():
                z.write(f, f.relative_to(work).as_posix())
    with zipfile.ZipFile(old) as z:
        read = standard_reading(z, "SystemStructure.ssd")
    assert read != expected_values(variant_of("dashpot"), "seed_default")
    assert read == expected_values(variant_of("dashpot"), "h180in_load3000lb")
    # our master reads it the same way now: the last binding wins
    loaded = load_system(old)
    loaded.close()
    plant = loaded.system.components[0].parameters
    assert plant == expected_values(variant_of("dashpot"), "h180in_load3000lb")["plant"]


@pytest.mark.parametrize("set_name", ["seed_default", "h300in_load750lb", "h180in_load3000lb"])
def test_our_master_loads_the_values_of_the_point_it_is_asked_for(archives, set_name):
    for archive, variant in (("pma_active", None), ("variants", "pma_passive_continuous")):
        loaded = load_system(archives[archive], variant, set_name)
        loaded.close()
        name = variant or archive
        assert loaded.parameter_sets == [set_name]
        assert {c.name: c.parameters for c in loaded.system.components} == \
            expected_values(variant_of(name), set_name)


def test_unknown_points_and_variants_are_refused_with_what_there_is(archives):
    with pytest.raises(CosimError, match=r"dashpot.ssp: no parameter set 'h999in_load0lb' for "
                       r"variant dashpot \(has seed_default, h360in_load0lb, "):
        load_system(archives["dashpot"], parameter_set="h999in_load0lb")
    with pytest.raises(CosimError, match=r"variants.ssp: no variant 'nope' \(has open_loop, "):
        load_system(archives["variants"], "nope")


# OMSimulator's ComRef.cpp re_ident before v3.0.0-131 (the later one adds '-'): every
# version takes these names
OMS_IDENT = re.compile(r"^[a-zA-Z][a-zA-Z0-9_]*$")


def test_every_ssv_is_where_omsimulators_variants_look_for_it(archives):
    # oms_activateVariant takes a binding's SSV from resources/<the SSV's file name>: so
    # every SSV is directly in resources/, its file name unique in the archive, and every
    # binding's source is that path.
    for path in archives.values():
        with zipfile.ZipFile(path) as z:
            ssvs = [n for n in z.namelist() if n.endswith(".ssv")]
            assert ssvs and all(posixpath.dirname(n) == "resources" for n in ssvs), path.name
            names = [posixpath.basename(n) for n in ssvs]
            assert len(names) == len(set(names)), path.name
            assert all(OMS_IDENT.match(n[:-4]) for n in names), path.name
            for member in (n for n in z.namelist() if n.endswith(".ssd")):
                root = etree.fromstring(z.read(member))
                for binding in root.iter(f"{{{SSD}}}ParameterBinding"):
                    source = binding.get("source")
                    assert source == "resources/" + posixpath.basename(source), source
                    assert source in ssvs, (path.name, member, source)


def test_every_system_carries_omsimulators_fixed_step_master(archives):
    checked = 0
    for path in archives.values():
        with zipfile.ZipFile(path) as z:
            names = []
            for member in (n for n in z.namelist() if n.endswith(".ssd")):
                text = z.read(member).decode()
                # OMSimulator (pugixml) matches prefixed names literally
                assert f'xmlns:oms="{OMS}"' in text
                root = etree.fromstring(text.encode())
                names.append(root.get("name"))
                assert OMS_IDENT.match(root.get("name")), root.get("name")
                system = root.find("ssd:System", NS)
                annotations = system.findall("ssd:Annotations/ssc:Annotation", NS)
                assert [a.get("type") for a in annotations] == ["org.openmodelica"]
                masters = annotations[0].findall(
                    "oms:Annotations/oms:SimulationInformation/oms:FixedStepMaster", NS)
                assert len(masters) == 1
                assert "<oms:FixedStepMaster " in text
                assert masters[0].get("description") == "oms-ma"
                step = root.find("ssd:DefaultExperiment/ssd:Annotations/ssc:Annotation/"
                                 "osp:Algorithm/osp:FixedStepAlgorithm", NS)
                assert float(masters[0].get("stepSize")) == float(step.get("baseStepSize"))
                assert float(masters[0].get("relativeTolerance")) > 0
                checked += 1
            # OMSimulator keys the SSDs of an archive (its variants) by name
            assert len(names) == len(set(names)), path.name
    n = len(variant_names()) + len(CONTINUOUS)  # the variants and their continuous twins
    assert checked == n * 13 + n * 13  # per-variant archives, and variants.ssp again


def test_ecos_route_makes_the_chosen_ssd_the_default_of_a_copy(archives, tmp_path):
    from cosim.engines import ecos_path, libcosim_path

    entry = find_ssd(archives["dashpot"], parameter_set="h240in_load0lb")
    folder = ecos_path(archives["dashpot"], entry, tmp_path / "ecos")
    assert (folder / "SystemStructure.ssd").read_bytes() == \
        zipfile.ZipFile(archives["dashpot"]).read("dashpot__h240in_load0lb.ssd")
    assert (folder / "resources" / "Dashpot.fmu").is_file()
    ssd = libcosim_path(archives["dashpot"], entry, tmp_path / "libcosim")
    assert ssd == tmp_path / "libcosim" / "dashpot__h240in_load0lb.ssd"
    default = find_ssd(archives["dashpot"])
    assert ecos_path(archives["dashpot"], default, tmp_path / "x") == archives["dashpot"]
    assert libcosim_path(archives["dashpot"], default, tmp_path / "x") == archives["dashpot"]
    assert not (tmp_path / "x").exists()  # the archive itself, nothing unpacked
