"""Scenario files: every shipped one loads; interpolation; one clear error per mistake, naming file and key."""
from __future__ import annotations

import pytest

from cvt_sim.params import ConfigError
from cvt_sim.scenario import load_scenario, shipped_scenarios

GOOD = """
name: t
channels:
  ratio: {unit: "-", interpolation: step}
  input_torque: {unit: "N*m"}
  load_damping: {unit: "N*m*s/rad", interpolation: step}
table:
  - [0.0, 1.0, 0, 0.25]
  - [1.0, 1.3, 20, 0.25]
  - [2.0, 0.8, 20, 0.5]
"""


def _write(tmp_path, text):
    p = tmp_path / "s.yaml"
    p.write_text(text)
    return p


def test_every_shipped_scenario_loads():
    names = shipped_scenarios()
    assert {"default", "ratio_step"} <= set(names)
    for name in names:
        s = load_scenario(name)
        assert s.duration_s > 0 and "ratio" in s.channels and "input_torque" in s.channels


def test_interpolation_and_hold_after_the_end(tmp_path):
    s = load_scenario(_write(tmp_path, GOOD))
    assert s.at(0.5) == {"ratio": 1.0, "input_torque": 10.0, "load_damping": 0.25}    # step / linear / step
    assert s.at(1.0)["ratio"] == 1.3 and s.at(1.5)["load_damping"] == 0.25
    assert s.at(99.0) == {"ratio": 0.8, "input_torque": 20.0, "load_damping": 0.5}
    assert s.at(-1.0)["ratio"] == 1.0


def test_ratio_step_matches_the_tcu_test_windows():
    s = load_scenario("ratio_step")
    # tests/ros/test_tcu.py holds 1.3 over 4.5-6.5 s and 0.8 over 16.5-18.5 s
    assert s.at(0.49)["ratio"] == 1.0 and s.at(0.5)["ratio"] == 1.3 and s.at(6.99)["ratio"] == 1.3
    assert s.at(7.0)["ratio"] == 0.8 and s.at(18.5)["ratio"] == 0.8
    assert {s.at(t)["input_torque"] for t in (0.0, 3.0, 9.0, 18.0)} == {20.0}
    assert s.duration_s == 19.0


def test_units_convert(tmp_path):
    text = GOOD.replace('input_torque: {unit: "N*m"}', 'input_torque: {unit: "N*m"}').replace("time_unit", "")
    text = text.replace("name: t\n", "name: t\ntime_unit: ms\n")
    s = load_scenario(_write(tmp_path, text))
    assert s.duration_s == pytest.approx(2e-3)


@pytest.mark.parametrize("edit, where", [
    (lambda t: t.replace("ratio: {", "ratoi: {"), "channels.ratoi: unknown channel"),
    (lambda t: t.replace('unit: "N*m"}', 'unit: "N*m*s/rad"}', 1), "channels.input_torque.unit"),
    (lambda t: t.replace('unit: "N*m"}', 'unit: "Nm"}', 1), "unknown unit 'Nm'"),
    (lambda t: t.replace("interpolation: step}", "interpolation: cubic}", 1), "channels.ratio.interpolation"),
    (lambda t: t.replace("[1.0, 1.3, 20, 0.25]", "[1.0, 1.3, 20]"), "table[1]"),
    (lambda t: t.replace("[1.0, 1.3, 20, 0.25]", "[0.0, 1.3, 20, 0.25]"), "table[1]: t = 0.0 must be after"),
    (lambda t: t.replace("[2.0, 0.8, 20, 0.5]", "[2.0, 5.0, 20, 0.5]"), "table[2]: ratio = 5 outside"),
    (lambda t: t.replace("[2.0, 0.8, 20, 0.5]", "[2.0, .nan, 20, 0.5]"), "table[2]: ratio"),
    (lambda t: t + "speed: 3\n", "unknown key(s) ['speed']"),
    (lambda t: t.replace("table:", "tabel:"), "unknown key(s) ['tabel']"),
    (lambda t: "[1, 2", "not valid YAML"),
])
def test_one_clear_error_naming_file_and_key(tmp_path, edit, where):
    p = _write(tmp_path, edit(GOOD))
    with pytest.raises(ConfigError) as exc:
        load_scenario(p)
    msg = str(exc.value)
    assert str(p) in msg and where in msg and "\n" not in msg


def test_unknown_scenario_name_lists_the_shipped_ones():
    with pytest.raises(ConfigError, match="shipped: .*ratio_step"):
        load_scenario("no_such_scenario")
