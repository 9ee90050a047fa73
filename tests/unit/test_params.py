"""Configuration loading and validation: every shipped set loads; every kind of mistake is a clear error."""
from __future__ import annotations

import math
import re
from pathlib import Path

import pytest
import yaml

from cvt_sim.params import CONFIG_DIR, ConfigError, load_config, shipped_configs

SHIPPED = ["physical_involute", "physical_pinned", "thesis_involute", "thesis_pinned"]


def test_all_shipped_sets_load():
    assert shipped_configs() == SHIPPED
    for name in SHIPPED:
        cfg = load_config(name)
        assert cfg.chain.n_elements == 75
        assert math.isclose(cfg.pulleys.half_angle_rad, math.radians(11))
        assert (cfg.chain.base_radius_m == 0.0) == name.endswith("pinned")


def test_every_value_cites_a_source_or_assumption():
    for path in CONFIG_DIR.glob("*.yaml"):
        raw = yaml.safe_load(path.read_text())
        for section, body in raw.items():
            if not isinstance(body, dict):
                continue
            for key, val in body.items():
                if isinstance(val, dict):
                    assert "source" in val or "assumption" in val, f"{path.name}: {section}.{key}"


def _write(tmp_path: Path, mutate) -> Path:
    raw = yaml.safe_load((CONFIG_DIR / "thesis_involute.yaml").read_text())
    mutate(raw)
    p = tmp_path / "bad.yaml"
    p.write_text(yaml.safe_dump(raw))
    return p


@pytest.mark.parametrize("mutate, pattern", [
    (lambda r: r["chain"].update(masss=r["chain"]["mass"]), r"chain: unknown key\(s\) \['masss'\]"),
    (lambda r: r["chain"].pop("mass"), r"chain: missing key\(s\) \['mass'\]"),
    (lambda r: r["chain"]["mass"].update(value=-0.031), r"chain.mass_kg.*must be > 0"),
    (lambda r: r["chain"]["mass"].update(value="heavy"), r"chain.mass: expected a number"),
    (lambda r: r["chain"]["mass"].update(unit="m"), r"chain.mass: unit 'm' has the wrong dimension"),
    (lambda r: r["pulleys"]["half_angle"].update(value=50), r"pulleys.half_angle: beta must lie in \(0, 45\)"),
    (lambda r: r["pulleys"]["half_angle"].update(value=0), r"pulleys.half_angle"),
    (lambda r: r["contact"].update(law="quadratic"), r"contact.law: 'quadratic' is not one of"),
    (lambda r: r["chain"]["n_elements"].update(value=7.5), r"chain.n_elements: expected an integer"),
    (lambda r: r["friction"]["mu_dynamic"].update(value=0.5), r"mu_dynamic <= mu_static"),
    (lambda r: r.update(extra={}), r"unknown top-level key"),
    (lambda r: r["chain"]["mass"].pop("source"), r"chain.mass: cite a 'source'"),
])
def test_bad_config_names_file_and_key(tmp_path, mutate, pattern):
    p = _write(tmp_path, mutate)
    with pytest.raises(ConfigError) as exc:
        load_config(p)
    assert str(p) in str(exc.value)
    assert re.search(pattern, str(exc.value)), str(exc.value)


def test_overrides_are_validated():
    cfg = load_config("thesis_involute", {"friction.mu_static": "0.3"})
    assert cfg.friction.mu_static == 0.3
    with pytest.raises(ConfigError, match="unknown field"):
        load_config("thesis_involute", {"friction.mu": "0.3"})
    with pytest.raises(ConfigError, match="mass_kg.*must be > 0"):
        load_config("thesis_involute", {"chain.mass_kg": "-1"})


def test_unit_conversion():
    cfg = load_config("thesis_involute")
    assert cfg.chain.pitch_m == pytest.approx(9.33e-3, rel=1e-15)
    assert cfg.drive.secondary_pressure_Pa == pytest.approx(243 * 6894.757293168361)
    assert cfg.sheaves.piston_area_secondary_m2 == pytest.approx(60e-4)
    assert cfg.integrator.dt_s is None


@pytest.mark.parametrize("key, value, pattern", [
    ("integrator.method", "euler", r"integrator.method: 'euler' is not one of"),
    ("friction.law", "sticky", r"friction.law: 'sticky' is not one of"),
    ("integrator.dt_s", "-1e-6", r"integrator.dt: must be > 0"),
    ("chain.n_elements", "7.5", r"expected an integer"),
])
def test_bad_overrides_name_the_key(key, value, pattern):
    with pytest.raises(ConfigError, match=pattern):
        load_config("thesis_involute", {key: value})


def test_numeric_string_overrides_in_exponent_form():
    cfg = load_config("thesis_involute", {"integrator.dt_s": "1e-6", "chain.joint_stiffness_N_per_m": "3e9"})
    assert cfg.integrator.dt_s == 1e-6 and cfg.chain.joint_stiffness_N_per_m == 3e9
