"""sim_node's ROS-free rules: parameter table and rates, diagnostics levels, the status record, pacing."""
from __future__ import annotations

import pytest

from cvt_sim.ros.plant import diagnostics as D
from cvt_sim.ros.plant import settings as S
from cvt_sim.ros.plant.pacing import Pacer
from cvt_sim.ros.plant.records import EXCLUDED, RENAMED, status_fields, StatusFromRecord
from cvt_sim.ros.runtime import as_double, range_error


def test_every_number_parameter_has_a_range_and_its_default_lies_inside():
    declared = {}
    for s in S.specs():
        if isinstance(s.default, (int, float)) and not isinstance(s.default, bool):
            assert s.range is not None, s.name
            assert range_error(s, s.default, {**declared, "control_period": 1e-3}) is None, s.name
        declared[s.name] = s.default


def test_the_rates_range_is_the_control_rate():
    spec = {s.name: s for s in S.specs()}["rate_status"]
    assert spec.bounds({"control_period": 2e-3}) == (0.0, 500.0)
    assert "must lie in" in range_error(spec, 600.0, {"control_period": 2e-3})


def test_integers_are_doubles_for_double_parameters():
    assert as_double(500) == 500.0 and isinstance(as_double(500), float)
    assert as_double([-5, 5]) == [-5.0, 5.0]
    assert as_double(True) is True and as_double("x") == "x"


@pytest.mark.parametrize("rate,warned", [(1000.0, False), (500.0, False), (100.0, False), (333.0, True),
                                         (300.0, True), (0.0, False)])
def test_a_rate_that_is_not_a_whole_number_of_periods_is_warned_about(rate, warned):
    w = S.rate_rounding("rate_ratio", rate, 1e-3)
    assert (w is not None) == warned
    if warned:
        d = S.rate_divisor(rate, 1e-3)
        assert f"every {d} periods" in w and f"{1.0 / (d * 1e-3):.6g} Hz" in w


def test_validate_names_the_parameter_and_the_reason():
    by = {s.name: s for s in S.specs()}
    p = {s.name: s.default for s in S.specs()}
    assert S.validate({**p, "mode": "warp"}, by, ["mode"], 1e-3).startswith("mode = 'warp'")
    assert "control rate" in S.validate({**p, "rate_status": 5000.0}, by, ["rate_status"], 1e-3)
    assert S.validate({**p, "rate_status": 500.0}, by, ["rate_status"], 1e-3) is None
    assert "unknown" in S.validate(p, by, ["bogus"], 1e-3)


def _assess(mode="realtime", rtf=1.0, reanchors=0, **kw):
    args = dict(stale=False, safe_action="zero_torque", waiting_s=None, ready_timeout=1.0, t=1.0, wrong_types=[],
                dt=1e-5, dt_limit=2e-5, publish_errors=[], paused=False, fault=None)
    args.update(kw)
    return D.assess(mode, D.Window(rtf, reanchors, 1.0), **args)


def test_diagnostics_follow_the_real_time_factor_in_realtime_mode():
    assert _assess(rtf=0.999)[0] == D.OK
    level, msg = _assess(rtf=0.35)
    assert level == D.WARN and "0.350" in msg
    level, msg = _assess(rtf=0.35, reanchors=3)
    assert level == D.ERROR and "re-anchored 3" in msg
    assert _assess(mode="fast", rtf=0.35)[0] == D.OK            # fast and lockstep have no real-time promise
    assert _assess(mode="lockstep", rtf=0.01)[0] == D.OK
    assert _assess(rtf=0.0, paused=True)[0] == D.OK
    assert D.assess("realtime", D.Window(0.0, 0, 0.01), **{k: v for k, v in dict(
        stale=False, safe_action="zero_torque", waiting_s=None, ready_timeout=1.0, t=1.0, wrong_types=[], dt=1e-5,
        dt_limit=2e-5, publish_errors=[], paused=False, fault=None).items()})[0] == D.OK     # too short to judge


def test_diagnostics_warn_when_the_output_process_falls_behind():
    assert _assess(output_lag_s=0.5 * D.OUTPUT_LAG_WARN_S)[0] == D.OK
    level, msg = _assess(output_lag_s=0.3)
    assert level == D.WARN and "300 ms behind" in msg


def test_diagnostics_warn_on_stale_commands_and_a_silent_lockstep_controller_and_error_on_a_fault():
    assert _assess(stale=True)[0] == D.WARN
    level, msg = _assess(mode="lockstep", waiting_s=2.0)
    assert level == D.WARN and "cmd/ready" in msg
    level, msg = _assess(fault="diverged")
    assert level == D.ERROR and "~/reset" in msg


def test_status_fields_start_with_the_contract_and_take_new_core_fields():
    contract = ("ratio_geometric", "primary_pressure_Pa", "power_loss_W", "power_damping_W", "efficiency_instant")
    core = ("t", "ratio_geometric", "pressure_primary_Pa", "P_in_W", "P_out_W", "P_damp_joint_W", "P_damp_contact_W",
            "P_bearing_W", "P_sheave_W", "E_in_J", "cylinder_pressure_primary_Pa")
    names = status_fields(contract, core)
    assert names == contract + ("power_in_W", "power_out_W", "cylinder_pressure_primary_Pa")
    ri = {n: i for i, n in enumerate(core)}
    import numpy as np
    rec = np.arange(len(core), dtype=float) + 1.0
    v = StatusFromRecord(names, ri).values(rec)
    got = dict(zip(names, v))
    assert got["primary_pressure_Pa"] == rec[ri["pressure_primary_Pa"]]
    assert got["power_loss_W"] == rec[ri["P_in_W"]] - rec[ri["P_out_W"]]
    assert got["power_damping_W"] == sum(rec[ri[k]] for k in ("P_damp_joint_W", "P_damp_contact_W", "P_bearing_W",
                                                              "P_sheave_W"))
    assert got["cylinder_pressure_primary_Pa"] == rec[ri["cylinder_pressure_primary_Pa"]]
    assert "t" in EXCLUDED and RENAMED["power_in_W"] == "P_in_W"


def test_a_status_field_with_no_source_is_refused():
    with pytest.raises(KeyError, match="no_such"):
        StatusFromRecord(("no_such", "power_loss_W", "power_damping_W", "efficiency_instant"),
                         {"P_in_W": 0, "P_out_W": 1, "P_damp_joint_W": 2, "P_damp_contact_W": 3, "P_bearing_W": 4,
                          "P_sheave_W": 5})


def test_the_pacer_sleeps_until_the_deadline_and_reanchors_when_far_behind():
    now = [100.0]
    p = Pacer(1e-3, clock=lambda: now[0])
    p.anchor(0.0)
    now[0] = 100.0004
    assert p.after_period(1e-3) == pytest.approx(6e-4)
    now[0] = 100.5                     # half a second behind: 500 periods > REANCHOR_PERIODS
    assert p.after_period(2e-3) == 0.0 and p.late.reanchors == 1
    now[0] = 100.5005
    assert p.after_period(3e-3) == pytest.approx(5e-4)          # from the new anchor
