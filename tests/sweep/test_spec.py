"""Sweep specs: validation before anything runs, point identity (the resume key)."""
from __future__ import annotations

import pytest
import yaml

from cvt_sim.cli import main
from cvt_sim.sweep import SpecError, build_spec, load_spec, point_key
from cvt_sim.sweep.metrics import unit_of

BASE = {"config": "physical_involute", "grid": {"ratio": [0.9, 1.1], "load_torque_Nm": [10, 20]},
        "protocol": {"warmup_s": 0.01, "window_s": 0.02}}


def spec(**changes):
    raw = {k: (dict(v) if isinstance(v, dict) else v) for k, v in BASE.items()}
    raw.update(changes)
    return build_spec(raw, "test.yaml")


def test_grid_is_the_cartesian_product_in_order():
    s = spec(points=[{"ratio": 1.0, "chain.base_radius_m": 0.0}])
    assert len(s.points) == 5
    assert [(p["ratio"], p["load_torque_Nm"]) for p in s.points[:4]] == [(0.9, 10), (0.9, 20), (1.1, 10), (1.1, 20)]
    assert s.points[4]["set"] == {"chain.base_radius_m": 0.0}
    assert len({p["point_id"] for p in s.points}) == 5


@pytest.mark.parametrize("change, words", [
    ({"grid": {}}, "no points"),
    ({"grid": {"ratio": []}}, "grid.ratio: empty"),
    ({"grid": {"ratio": [1.0], "chain.no_such_field": [1]}}, "chain.no_such_field: unknown field"),
    ({"grid": {"ratio": [1.0], "chain.mass_kg": [-1.0]}}, "chain.mass"),
    ({"grid": {"ratio": [5.0]}}, "grid.ratio[0]: ratio 5.0 outside"),
    ({"protocol": {"window": 0.1}}, "protocol: unknown key(s) ['window']"),
    ({"protocol": {"method": "euler"}}, "protocol.method: 'euler'"),
    ({"metrics": ["efficiency", "magic"]}, "unknown metric(s) ['magic']"),
    ({"clamp": {"strategy": "max"}}, "clamp.strategy: 'max'"),
    ({"clamp": {"safety_factor": 0.5}}, "safety_factor: must be >= 1"),
    ({"colour": "red"}, "unknown top-level key(s) ['colour']"),
    ({"config": "no_such_set"}, "config: no_such_set"),
    ({"grid": {"ratio": [1.0], "load_torque_Nm": [1], "input_torque_Nm": [2]}}, "not both"),
    ({"grid": {"protocol.method": ["rk4", "leapfrog"]}}, "grid.protocol.method[1]: protocol.method: 'leapfrog'"),
    ({"grid": {"protocol.colour": [1]}}, "unknown protocol key 'colour'"),
    ({"set": {"ratio": 1.0}}, "are point axes"),
    ({"points": [{"ratio": 1.0, "drive.load_torque_Nm": 5, "load_torque_Nm": 5}]}, "both set the load"),
])
def test_bad_spec_is_one_clear_error(change, words):
    with pytest.raises(SpecError) as exc:
        spec(**change)
    msg = str(exc.value)
    assert words in msg and msg.startswith("test.yaml") and "\n" not in msg


def test_bad_spec_on_the_command_line(tmp_path, capsys):
    f = tmp_path / "bad.yaml"
    f.write_text(yaml.safe_dump({"config": "physical_involute", "grid": {"chain.masss_kg": [0.03]}}))
    assert main(["sweep", str(f), "--out", str(tmp_path / "out"), "--serial"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("cvt-sim: error: ") and "chain.masss_kg" in err and str(f) in err
    assert len(err.splitlines()) == 1
    assert not (tmp_path / "out").exists()          # nothing ran, nothing written
    assert main(["sweep", str(tmp_path / "missing.yaml"), "--out", str(tmp_path / "o")]) == 2


def test_protocol_per_point():
    s = spec(grid={"ratio": [1.0], "protocol.method": ["rk4", "linear_implicit"], "protocol.dt": ["auto", 2e-6]})
    assert [(p["protocol"]["method"], p["protocol"]["dt"]) for p in s.points] == [
        ("rk4", "auto"), ("rk4", 2e-6), ("linear_implicit", "auto"), ("linear_implicit", 2e-6)]
    assert all(p["protocol"]["window_s"] == 0.02 for p in s.points)        # the rest from the spec's protocol


def test_point_key_covers_every_input_but_not_the_file_path(tmp_path):
    a = spec().points[0]
    assert point_key(a) == a["point_id"]
    assert spec().points[0]["point_id"] == a["point_id"]                       # stable
    assert spec(set={"friction.mu_dynamic": 0.08}).points[0]["point_id"] != a["point_id"]   # config value
    assert spec(protocol={"warmup_s": 0.02, "window_s": 0.02}).points[0]["point_id"] != a["point_id"]
    assert spec(clamp={"strategy": "rule"}).points[0]["point_id"] != a["point_id"]
    # the same configuration from a copied file: same values, same key
    from cvt_sim.params import resolve_config_path
    copy = tmp_path / "copy.yaml"
    copy.write_text(resolve_config_path("physical_involute").read_text())
    b = spec(config=str(copy)).points[0]
    assert b["point_id"] == a["point_id"]


def test_spec_file_paths_are_relative_to_the_spec(tmp_path):
    from cvt_sim.params import resolve_config_path
    (tmp_path / "my.yaml").write_text(resolve_config_path("physical_pinned").read_text())
    f = tmp_path / "s.yaml"
    f.write_text(yaml.safe_dump({"config": "my.yaml", "grid": {"ratio": [1.0]}}))
    s = load_spec(f)
    assert s.points[0]["config_name"] == "physical_pinned"


def test_units_from_column_names():
    assert unit_of("loss_friction_W") == "W" and unit_of("clamp_force_secondary_N") == "N"
    assert unit_of("chain.joint_stiffness_N_per_m") == "N/m" and unit_of("input_speed_measured_rad_per_s") == "rad/s"
    assert unit_of("efficiency") == "-" and unit_of("creep_geometric_per_s") == "1/s"
