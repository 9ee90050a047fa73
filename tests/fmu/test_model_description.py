"""The exported FMU's model description: fmpy's validation, and an interface built from the core's lists."""
from __future__ import annotations

import dataclasses
import math
import zipfile
import xml.etree.ElementTree as ET

import pytest

from cvt_sim.fmu import variables as V
from cvt_sim.params import load_config
from cvt_sim.simulate import SCALAR_RECORD_FIELDS


def _md(fmu):
    with zipfile.ZipFile(fmu) as z:
        return ET.fromstring(z.read("modelDescription.xml"))


def test_fmpy_validation_passes(plant_fmu):
    from fmpy import read_model_description
    from fmpy.validation import validate_fmu
    assert validate_fmu(str(plant_fmu)) == [], "fmpy's validation found problems in the model description"
    md = read_model_description(str(plant_fmu), validate=True)
    assert md.fmiVersion == "3.0" and md.coSimulation is not None and md.modelExchange is None


def test_outputs_are_the_scalar_record_with_units(plant_fmu):
    root = _md(plant_fmu)
    outs = [v for v in root.find("ModelVariables") if v.get("causality") == "output"]
    names = [v.get("name") for v in outs]
    assert names[:len(SCALAR_RECORD_FIELDS)] == list(SCALAR_RECORD_FIELDS), "outputs differ from the record"
    assert names[len(SCALAR_RECORD_FIELDS):] == ["plant_step_s"]
    units = {u.get("name") for u in root.find("UnitDefinitions")}
    for v in outs:
        assert v.get("unit") in units, f"output {v.get('name')}: unit {v.get('unit')!r} is not defined"
    by_name = {v.get("name"): v.get("unit") for v in outs}
    # spot checks of the suffix rule against the list (speeds, torques, radii, forces, powers, efficiency)
    assert by_name["pulley_speed_primary_rad_per_s"] == "rad/s"
    assert by_name["chain_torque_secondary_Nm"] == "N.m"
    assert by_name["running_radius_primary_m"] == "m"
    assert by_name["clamp_force_secondary_N"] == "N"
    assert by_name["pressure_primary_Pa"] == "Pa"
    assert by_name["P_friction_W"] == "W" and by_name["E_in_J"] == "J"
    assert by_name["efficiency"] == "1" and by_name["ratio_speed"] == "1" and by_name["t"] == "s"


def test_model_structure_lists_every_output_as_initial_unknown(plant_fmu):
    """The gap fmpy flags in pythonfmu 0.7.0's FMI 2 descriptions: calculated outputs missing from InitialUnknowns."""
    root = _md(plant_fmu)
    out_vr = {v.get("valueReference") for v in root.find("ModelVariables") if v.get("causality") == "output"}
    ms = root.find("ModelStructure")
    assert {e.get("valueReference") for e in ms.findall("Output")} == out_vr
    assert out_vr <= {e.get("valueReference") for e in ms.findall("InitialUnknown")}


def test_inputs_follow_the_drive_modes(plant_fmu):
    root = _md(plant_fmu)
    ins = {v.get("name"): v.get("unit") for v in root.find("ModelVariables") if v.get("causality") == "input"}
    assert ins == {"primary_torque_Nm": "N.m", "load_torque_Nm": "N.m", "primary_pressure_Pa": "Pa",
                   "secondary_pressure_Pa": "Pa"}
    # the shipped set drives the primary in speed mode: then its input is the speed set point
    cfg = load_config("physical_involute")
    from cvt_sim.model import Inputs
    names = [s.name for s in V.input_specs(cfg, Inputs.from_config(cfg).u)]
    assert names == ["primary_speed_rad_per_s", "load_torque_Nm", "primary_pressure_Pa", "secondary_pressure_Pa"]


def test_parameters_are_the_configuration_with_units_and_sources(plant_fmu, fmu_meta):
    root = _md(plant_fmu)
    params = {v.get("name"): v for v in root.find("ModelVariables") if v.get("causality") == "parameter"}
    cfg = load_config("physical_involute", fmu_meta["overrides"])
    for section in ("chain", "pulleys", "contact", "friction", "sheaves", "drive", "initial", "integrator"):
        for f in dataclasses.fields(getattr(cfg, section)):
            name = f"{section}.{f.name}"
            if name in V.STRUCTURAL_FIELDS or name in V.INPUT_FIELDS:
                assert name not in params, f"{name} is structural or an input, not a parameter"
                continue
            assert name in params, f"configuration field {name} is not an FMU parameter"
            assert params[name].get("variability") == "fixed"
    mass = params["chain.mass_kg"]
    assert mass.get("unit") == "kg" and "Table 5" in mass.get("description")
    assert float(mass.get("start")) == cfg.chain.mass_kg, "start value does not round-trip exactly"
    assert params["pulleys.half_angle_rad"].get("unit") == "rad"
    assert params["contact.hertz_stiffness_N_per_m15"].get("unit") == "N/m1.5"
    assert params["chain.rear_contact_m"].find("Dimension") is not None
    assert params["chain.n_elements"].tag == "Int64" and params["friction.law"].tag == "String"
    # every real parameter's start value is the configuration's value bit for bit (repr round trip)
    for name, v in params.items():
        if v.tag == "Float64" and v.find("Dimension") is None:
            section, field = name.split(".", 1)
            want = getattr(getattr(cfg, section), field)
            want = V.DT_AUTO if want is None else want
            assert float(v.get("start")) == want, name


def test_default_experiment_runs_in_fmpy(plant_fmu, fmu_meta):
    from fmpy import simulate_fmu
    stop = fmu_meta["default_experiment"]["stop_time"]
    root = _md(plant_fmu)
    de = root.find("DefaultExperiment")
    assert float(de.get("stepSize")) == 1e-3 and float(de.get("stopTime")) == stop
    res = simulate_fmu(str(plant_fmu), output=["t", "pulley_speed_primary_rad_per_s", "plant_step_s"])
    assert len(res) == round(stop / 1e-3) + 1
    assert res["t"][-1] == pytest.approx(stop, rel=1e-12)
    assert all(math.isfinite(x) for x in res["pulley_speed_primary_rad_per_s"])


def test_record_units_come_from_the_names():
    assert V.record_unit("cylinder_pressure_primary_Pa") == "Pa"      # a field of issue 16 would flow through
    with pytest.raises(V.InterfaceError, match="valve_opening"):
        V.record_unit("valve_opening")


def test_export_errors_are_one_line(tmp_path, capsys):
    from cvt_sim.cli import main
    assert main(["fmu", "export", "--config", "no_such_set", "--out", str(tmp_path / "x.fmu")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("cvt-sim: error: no_such_set")
    assert main(["fmu", "export", "--config", "physical_involute", "--set", "chain.mass_kg=-1",
                 "--out", str(tmp_path / "x.fmu")]) == 2
    assert "chain.mass" in capsys.readouterr().err
    assert main(["fmu", "export", "--out", str(tmp_path / "x.zip")]) == 2
