"""Numbers and arguments read strictly: what Python would accept but a user did not mean.

Python's ``float`` takes ``1_0`` (10), ``nan``, ``inf`` and digits of other
scripts; a manoeuvre row ``0,0_5`` then ran as 5 m/s^2. Every number the
project reads from text (manoeuvre tables in a CSV or in the Operator FMU's
``manoeuvre_table``, ``--set``, the options) is a plain ASCII decimal, and
the Python API refuses arguments of the wrong type in one CosimError naming
the argument. References: the values named in each test.
"""

from __future__ import annotations

import subprocess
import sys

import pytest

from cosim import simulate
from cosim.fmu import CosimError, FmuComponent
from mastsway.manoeuvre import CommandTable
from mastsway.parameters import ParameterError
from mastsway.units import parse_decimal

NOT_PLAIN = ["1_0", "0_5", "nan", "inf", "-inf", "Infinity", "\u0665", "\uff11", "1e999",
             "0x10", "", " ", "1.2.3", "--1", "1e", "e5", "١٠"]


@pytest.mark.parametrize("text", NOT_PLAIN)
def test_a_number_is_a_plain_ascii_decimal(text):
    with pytest.raises(ValueError, match="plain decimal|range of a double"):
        parse_decimal(text)


@pytest.mark.parametrize("text,value", [("0", 0.0), ("-2.5e-1", -0.25), (" 7.", 7.0),
                                        (".5\t", 0.5), ("+1E3", 1000.0)])
def test_plain_decimals_read_as_floats(text, value):
    assert parse_decimal(text) == value


@pytest.mark.parametrize("table", ["0,0_5;10,0", "1_0,0", "0,\u0665", "0,nan", "0,1;1,inf"])
def test_the_operators_manoeuvre_table_refuses_what_is_not_plain(table):
    # 14. The Operator FMU's manoeuvre_table went through float too: "0,0_5" played 5 m/s^2
    with pytest.raises(ParameterError, match="expected 'time,acceleration'"):
        CommandTable.from_text(table)


def test_the_operator_fmu_refuses_such_a_table_when_it_is_set(fmu_paths):
    c = FmuComponent.load(fmu_paths["Operator"], "operator")
    try:
        c.set("manoeuvre_source", 1)
        c.set("manoeuvre_table", "0,0_5;10,0")
        with pytest.raises(CosimError, match=r"manoeuvre table row 1: '0,0_5'") as info:
            c.initialize(0.0, 10.0)
        assert "\n" not in str(info.value)
    finally:
        c.close()


@pytest.mark.parametrize("value", ["nan", "inf", "1_0", "\u0665"])
def test_set_and_export_refuse_a_value_that_is_not_a_finite_decimal(build_dir, tmp_path,
                                                                    value):
    # 17. `cosim export --set plant.payload_mass=nan` wrote an archive no engine reads
    # (the SSP schema refuses 'nan'); `--set` now takes plain finite decimals only
    for command in (["export", "--variant", "dashpot", "--out", str(tmp_path / "x.ssp")],
                    ["run", "--variant", "dashpot", "--out", str(tmp_path / "out")]):
        done = subprocess.run([sys.executable, "-m", "cosim", *command, "--build",
                               str(build_dir), "--set", f"plant.payload_mass={value}"],
                              capture_output=True, text=True, timeout=120)
        lines = done.stderr.strip().splitlines()
        assert done.returncode == 2 and "Traceback" not in done.stderr, done.stderr
        assert "expected instance.parameter=number (a finite decimal number)" in lines[-1]
    assert not (tmp_path / "x.ssp").exists()


def test_export_refuses_a_value_its_schema_or_the_parameter_refuses(build_dir, tmp_path):
    # what reaches the archive writer from Python is checked by the parameter's type and
    # the SSV schema before anything is written
    from cosim.ssp import write_scenario_archive
    from cosim.variants import load_variant

    variant = load_variant("dashpot")
    for bad, message in [({"plant.payload_mass": float("nan")}, "a Real needs a finite"),
                         ({"plant.payload_mass": "heavy"}, "a Real needs a finite"),
                         ({"operator.manoeuvre_source": 1.5}, "an Integer needs a whole"),
                         ({"operator.manoeuvre_table": 3}, "a String needs text")]:
        with pytest.raises(CosimError, match=message) as info:
            write_scenario_archive(tmp_path / "x.ssp", variant, build_dir, bad)
        assert "\n" not in str(info.value)
    assert not (tmp_path / "x.ssp").exists()


@pytest.mark.parametrize("options,message", [
    ({"step": "1e-3"}, "simulate(step='1e-3'): a number of seconds"),
    ({"stop": None}, "simulate(stop=None): a number of seconds"),
    ({"step": True}, "simulate(step=True): a number of seconds"),
    ({"set": [1]}, "simulate(set=[1]): a dict of 'instance.parameter' -> value"),
    ({"set": {3: 1.0}}, "simulate(set={3: 1.0}): its key 3 is not"),
    ({"set": {"plant.payload_mass": "heavy"}},
     "plant.payload_mass = 'heavy': payload_mass is a Real (kg): give a finite number"),
    ({"set": {"plant.payload_mass": float("nan")}}, "payload_mass is a Real (kg)"),
    ({"set": {"operator.manoeuvre_source": 0.5}}, "manoeuvre_source is an Integer"),
    ({"plant": 3}, "simulate(plant=3): text"),
    ({"zero_order_hold": "yes"}, "simulate(zero_order_hold='yes'): True or False"),
    ({"scenario": "seed"}, "simulate(scenario='seed'): a cosim.scenarios.Scenario"),
])
def test_the_api_refuses_wrong_types_naming_the_argument(build_dir, options, message):
    # 16. simulate(step="1e-3"), set={"plant.payload_mass": "heavy"} and set=[1] raised
    # TypeError or ValueError tracebacks that did not name the argument
    with pytest.raises(CosimError) as info:
        simulate("dashpot", **{"build": build_dir, "stop": 0.1, **options})
    assert message in str(info.value) and "\n" not in str(info.value)
