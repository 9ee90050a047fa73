"""The kappa*(ratio, torque) feed-forward map: loader errors, bilinear interpolation, the TCU using it."""
from __future__ import annotations

import math

import pytest
import yaml

from cvt_sim.control import ClampRule, RatioController, RatioControllerParams
from cvt_sim.kappa_map import (FORMAT, MAP_DIR, KappaMap, KappaMapError, load_kappa_map, resolve_map_path)
from cvt_sim.params import ConfigError, load_config

EXACT = 1e-12               # interpolation of exact binary fractions: rounding only

GOOD = {"format": FORMAT,
        "axes": {"ratio": {"unit": "-", "values": [0.5, 1.0, 2.0]},
                 "input_torque": {"unit": "N*m", "values": [20.0, 80.0]}},
        "kappa_star": [[1.5, 2.0], [1.0, 1.25], [0.5, 0.75]]}


def _write(tmp_path, doc, name="map.yaml"):
    p = tmp_path / name
    p.write_text(yaml.safe_dump(doc) if isinstance(doc, dict) else doc)
    return p


def _variant(**kw):
    import copy
    d = copy.deepcopy(GOOD)
    for k, v in kw.items():
        d[k] = v
    return d


def test_good_file_loads_and_interpolates_bilinearly(tmp_path):
    m = load_kappa_map(_write(tmp_path, GOOD))
    assert m.ratios == (0.5, 1.0, 2.0) and m.torques_Nm == (20.0, 80.0)
    assert m.at(1.0, 20.0) == 1.0 and m.at(2.0, 80.0) == 0.75             # the nodes
    assert m.at(0.75, 20.0) == pytest.approx(1.25, abs=EXACT)             # along ratio
    assert m.at(1.0, 50.0) == pytest.approx(1.125, abs=EXACT)             # along torque
    # the cell centre: the mean of its four nodes
    assert m.at(1.5, 50.0) == pytest.approx((1.0 + 1.25 + 0.5 + 0.75) / 4, abs=EXACT)
    assert m.at(1.0, -50.0) == m.at(1.0, 50.0)                            # |torque|


def test_interpolation_holds_the_edge_values_beyond_the_axes(tmp_path):
    m = load_kappa_map(_write(tmp_path, GOOD))
    assert m.at(0.3, 0.0) == 1.5 and m.at(3.0, 500.0) == 0.75
    assert m.at(0.3, 50.0) == pytest.approx(1.75, abs=EXACT)
    single = KappaMap((1.0,), (20.0,), ((1.1,),), source="x")
    assert single.at(0.4, 90.0) == 1.1


def test_missing_file_names_it(tmp_path):
    p = tmp_path / "nope.yaml"
    with pytest.raises(KappaMapError, match=r"nope\.yaml: kappa\* map file not found"):
        load_kappa_map(p)
    with pytest.raises(KappaMapError, match=r"nope\.yaml: kappa\* map file not found"):
        resolve_map_path(str(p), "physical_involute")
    with pytest.raises(KappaMapError, match="no such kappa\\* map file or shipped map"):
        resolve_map_path("kappa_star_no_such_set", "physical_involute")
    assert issubclass(KappaMapError, ConfigError)          # the CLI's one-line error path


@pytest.mark.parametrize("doc, message", [
    (_variant(kappa_star=[[1.5, 2.0], [1.0, 1.25]]), r"kappa_star has 2 rows of 2/2 values, expected 3 rows \(ratios\) of 2 values"),
    (_variant(kappa_star=[[1.5], [1.0], [0.5]]), r"kappa_star has 3 rows of 1/1/1 values, expected 3 rows"),
    (_variant(kappa_star=[[1.5, 2.0], [1.0, ".nan"], [0.5, 0.75]]),
     r"kappa_star\[1\]\[1\] \(ratio 1, torque 80 N m\) must be a finite number > 0"),
    (_variant(kappa_star=[[1.5, 2.0], [1.0, -1.0], [0.5, 0.75]]), r"kappa_star\[1\]\[1\] .* > 0, got -1.0"),
    (_variant(axes={"ratio": {"unit": "-", "values": [0.5, 2.0, 1.0]},
                    "input_torque": {"unit": "N*m", "values": [20.0, 80.0]}}),
     r"axes\.ratio\.values must increase strictly, got \[0\.5, 2\.0, 1\.0\]"),
    (_variant(axes={"ratio": {"unit": "-", "values": [0.5, 1.0, 2.0]},
                    "input_torque": {"unit": "N*m", "values": [80.0, 80.0]}}),
     r"axes\.input_torque\.values must increase strictly"),
    (_variant(axes={"ratio": {"unit": "-", "values": [0.5, 1.0, 2.0]},
                    "input_torque": {"unit": "kN*m", "values": [20.0, 80.0]}}),
     r"axes\.input_torque\.unit must be 'N\*m', got 'kN\*m'"),
    (_variant(format="something else"), r"format must be 'cvt_sim kappa-star map, version 1'"),
    (_variant(kappa_star="1.0"), r"kappa_star must be a list of rows"),
    ({"format": FORMAT, "kappa_star": [[1.0]]}, r"missing 'axes'"),
])
def test_malformed_file_is_one_line_naming_file_and_fault(tmp_path, doc, message):
    p = _write(tmp_path, doc)
    if "'.nan'" in str(doc) or ".nan" in str(doc):       # a real YAML NaN, not the string
        p.write_text(p.read_text().replace("'.nan'", ".nan"))
    with pytest.raises(KappaMapError, match=message) as ei:
        load_kappa_map(p)
    msg = str(ei.value)
    assert str(p) in msg and "\n" not in msg


def test_not_yaml_names_the_file(tmp_path):
    p = _write(tmp_path, "axes: [unclosed\n")
    with pytest.raises(KappaMapError, match=r"kappa\* map: .*map\.yaml: not valid YAML"):
        load_kappa_map(p)


def test_shipped_map_loads_and_auto_finds_it_only_for_its_config():
    shipped = MAP_DIR / "kappa_star_physical_involute.yaml"
    assert resolve_map_path("auto", "physical_involute") == shipped
    assert resolve_map_path("auto", "thesis_involute") is None           # the thesis sets keep the table
    assert resolve_map_path("", "physical_involute") is None
    m = load_kappa_map(shipped)
    doc = yaml.safe_load(shipped.read_text())
    assert doc["config"]["name"] == "physical_involute" and doc["command"].startswith("cvt-sim shiftmap")
    assert all(0.1 < v < 10 for row in m.values for v in row)
    assert len(m.ratios) >= 3 and len(m.torques_Nm) >= 2


def _rule():
    return ClampRule(mu=0.09, half_angle_rad=math.radians(11), piston_area_secondary_m2=60e-4,
                     piston_area_primary_m2=60e-4)


def test_ratio_controller_feeds_forward_from_the_map_at_setpoint_and_torque(tmp_path):
    m = load_kappa_map(_write(tmp_path, GOOD))
    ctl = RatioController(_rule(), RatioControllerParams(kp=0.0, ki_per_s=0.0, thrust_ratio_map=m,
                                                         thrust_ratio_min=0.1, thrust_ratio_max=10.0))
    # no error, no integrator: the command is the feed-forward at (setpoint, torque demand)
    cmd = ctl.update(1e-3, 1.5, 1.5, 50.0, 0.05)
    assert cmd.thrust_ratio_feedforward == pytest.approx(m.at(1.5, 50.0), abs=EXACT)
    assert cmd.thrust_ratio_command == pytest.approx(m.at(1.5, 50.0), rel=1e-9)
    table = RatioController(_rule(), RatioControllerParams(kp=0.0, ki_per_s=0.0, thrust_ratio_values=(1.0,)))
    assert table.update(1e-3, 1.5, 1.5, 50.0, 0.05).thrust_ratio_feedforward == 1.0    # the table path is kept


def test_tcu_law_reads_thrust_ratio_map_parameter(tmp_path):
    from cvt_sim.sil import tcu_parameters
    from cvt_sim.tcu import TcuLaw
    cfg = load_config("physical_involute")
    p = tcu_parameters()
    assert p["thrust_ratio.map"] == ""                   # shipped default: the closed-loop table (docs "Shifting")
    assert TcuLaw.from_parameters(cfg, p).ctl.params.thrust_ratio_map is None
    auto = dict(p, **{"thrust_ratio.map": "auto"})
    assert TcuLaw.from_parameters(cfg, auto).ctl.params.thrust_ratio_map is not None   # physical_involute's shipped map
    assert TcuLaw.from_parameters(load_config("thesis_involute"), auto).ctl.params.thrust_ratio_map is None
    good = _write(tmp_path, GOOD)
    assert TcuLaw.from_parameters(cfg, dict(p, **{"thrust_ratio.map": str(good)})).ctl.params.thrust_ratio_map.at(
        1.0, 20.0) == 1.0
    with pytest.raises(KappaMapError, match="missing.yaml: kappa\\* map file not found"):
        TcuLaw.from_parameters(cfg, dict(p, **{"thrust_ratio.map": str(tmp_path / "missing.yaml")}))


def test_cvt_sim_run_scenario_with_a_missing_map_is_one_error_line(tmp_path, capsys):
    from cvt_sim.cli import main
    missing = tmp_path / "gone.yaml"
    rc = main(["run", "--scenario", "default", "--tcu-set", f"thrust_ratio.map={missing}", "--duration", "0.01"])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert err == f"cvt-sim run: error: {missing}: kappa* map file not found"
