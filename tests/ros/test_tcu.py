"""tcu_node + sim_node in lockstep playing the ``kickdown`` bench scenario (upshift ramp at 0.3 /s, kickdown
0.5 -> 2.0, back to 1:1, torque step 20 -> 80 N m): the four TCU figures of the offline test
(``tests/validation/test_tcu_figures.py``) hold over ROS, and the ratio trace is the one of the ROS-free
software-in-the-loop run (``cvt-sim run --scenario kickdown``: the same controller code and plant), bit for
bit."""
from __future__ import annotations

import math
import signal

import numpy as np
import pytest

from rosutil import require_ros  # noqa: E402

require_ros()

from rosutil import Client, NodeProcess  # noqa: E402

pytestmark = pytest.mark.ros

SCENARIO = "kickdown"
CONTROL_PERIOD_S = 0.001            # the shipped TCU's period (the offline figures are measured at it)
OBSERVER_DEPTH = 1000               # writers' and observer's history: a second of periods (see the fixture)
RUN_WALL_TIMEOUT_S = 900.0          # 11 000 lockstep round trips on a loaded 2-core machine
KICKDOWN_SETTLE_MAX_S = 1.5         # issue: 0.5 -> 2.0 within 2 % in <= 1.5 s
RAMP_TRACK_TOL = 0.03               # issue: a 0.3 /s upshift ramp tracked within 3 %
TORQUE_HOLD_TOL = 0.01              # issue: held within 1 % through 20 -> 80 N m
SLIP_TOL = 0.02                     # issue: speed ratio within 2 % of the geometric ratio
RISING_BELOW_RULE_MAX = 0.01        # records below the clamp rule while the rate limit raises the pressures:
                                    # the torque steps' rises, 12 of 11 001 records measured
# SIL vs ROS: both run TcuLaw on the same plant code with the same times (sil.stamped) and float64 values
# carried exactly by DDS, so the traces are bit-identical. (A fresh-clone CI run once found them apart from the
# first period, and the test bounded it at 2 %: this process had compiled the kernel and sim_node loaded it from
# numba's cache, which ran different copies of its callees. cvt_sim.kernel now binds every compiled function to
# its own copies (tests/unit/test_jit_linking.py); a fresh-clone CI run since gives the same bits.)


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import PointCloud2
    from cvt_msgs_py import convert as C
    from cvt_msgs_py import topics as T
    d = tmp_path_factory.mktemp("tcu")
    # the run starts when both tcu_node and this observer read status (a late observer missed the first 245 periods)
    # the writers keep OBSERVER_DEPTH samples and the observer takes them in batches, as the logger does
    # (rosutil.Recorder): with the contract's 10, or with a Python callback per message, a pause of this
    # process (it shares the two cores with both nodes) lost records (CI runs: 142, then 129 status records)
    sim = NodeProcess("sim_node", {"mode": "lockstep", "rate_chain": 0.0, "ready_timeout": 5.0,
                                   "control_period": CONTROL_PERIOD_S, "wait_for_subscribers": 2,
                                   "qos_depth": OBSERVER_DEPTH}, log=d / "sim.log")
    from cvt_sim.ros import bringup            # the tcu gets the launch file's parameter file
    _, nodes = bringup.read_launch(bringup.launch_file_path(), {"mode": "lockstep", "scenario": SCENARIO})
    tcu_spec = next(n for n in nodes if n.executable == "tcu_node")
    tcu = NodeProcess("tcu_node", extra=["--params-file", tcu_spec.param_files[0], "-p", "mode:=lockstep",
                                         "-p", f"scenario:={SCENARIO}", "-p", f"period:={CONTROL_PERIOD_S}",
                                         "-p", f"qos_depth:={OBSERVER_DEPTH}"],
                      log=d / "tcu.log")
    client = Client("tcu_test_observer")
    q = QoSProfile(depth=OBSERVER_DEPTH, reliability=ReliabilityPolicy.RELIABLE)
    rec = client.recorder({T.STATUS: PointCloud2, T.TCU_STATUS: PointCloud2}, q)
    from cvt_sim.scenario import load_scenario
    sc = load_scenario(SCENARIO)
    end_ns = C.stamp_ns(sc.duration_s)
    try:
        client.spin_until(lambda: rec.take().last_ns[T.TCU_STATUS] >= end_ns, timeout=RUN_WALL_TIMEOUT_S,
                          what=f"{sc.duration_s:g} s of simulated time", proc=sim)
        rec.take()
        status = rec.decoded(T.STATUS, lambda m: C.status_from_msg(m).values)
        tcu_status = rec.decoded(T.TCU_STATUS, lambda m: C.tcu_status_from_msg(m).values)
        assert tcu.alive(), tcu.log_text()[-3000:]
        yield sc, status, tcu_status
    finally:
        client.close()
        rc_tcu = tcu.stop(signal.SIGTERM)
        rc_sim = sim.stop(signal.SIGTERM)
        assert rc_tcu == 0 and rc_sim == 0, (rc_tcu, rc_sim, tcu.log_text()[-2000:], sim.log_text()[-2000:])


@pytest.fixture(scope="module")
def series(run):
    """The run's traces on the control grid, as the offline run names them (cvt_sim.sil.SERIES)."""
    sc, status, tcu_status = run
    ks = sorted(k for k in tcu_status if k in status)
    missing = sorted(set(tcu_status) - set(status))
    assert not missing, f"{len(missing)} periods without a status record: {missing[:5]}"
    st = [status[k] for k in ks]
    tc = [tcu_status[k] for k in ks]
    return {"t": np.array(ks) * 1e-9, "ratio_setpoint": np.array([v["ratio_setpoint"] for v in tc]),
            "ratio_measured": np.array([v["ratio_measured"] for v in tc]),
            "ratio_geometric": np.array([v["ratio_geometric"] for v in st]),
            "ratio_speed": np.array([v["ratio_speed"] for v in st])}


@pytest.fixture(scope="module")
def figures(run, series):
    from cvt_sim.sil import shift_figures
    return shift_figures(series, run[0])


def test_every_period_was_answered(run):
    # the lockstep plant does not step past a period the controller has not answered (cmd/ready), and this
    # observer keeps every record it was sent: one record a period, on the grid, none missing
    sc, status, tcu_status = run
    ks = np.array(sorted(tcu_status))
    period = int(round(CONTROL_PERIOD_S * 1e9))
    assert np.all(ks % period == 0), "a controller record off the control grid"
    missing = sorted(set(range(0, int(ks[-1]) + 1, period)) - set(ks.tolist()))
    assert not missing, f"{len(missing)} of {ks[-1] // period + 1} periods without a controller record: {missing[:10]}"


def test_the_kickdown_settles_within_2_percent_in_1_5_s(figures):
    kd = [s for s in figures.ratio_steps if s["from"] <= 0.5 and s["to"] >= 2.0]
    assert kd, figures.ratio_steps
    assert all(s["settling_time_s"] <= KICKDOWN_SETTLE_MAX_S for s in figures.ratio_steps), figures.ratio_steps


def test_the_upshift_ramp_is_tracked_within_3_percent(figures):
    judged = [r for r in figures.ramps if r["judged"]]
    assert judged, figures.ramps
    assert all(r["error_max_rel"] <= RAMP_TRACK_TOL for r in judged), judged


def test_the_ratio_is_held_within_1_percent_through_the_torque_step(figures):
    assert figures.torque_steps, "no torque step at a held ratio"
    assert all(s["error_max_rel"] <= TORQUE_HOLD_TOL for s in figures.torque_steps), figures.torque_steps


def test_no_gross_slip(figures):
    assert figures.slip_max_rel <= SLIP_TOL, figures.slip_max_rel


def test_the_ros_session_gives_the_trace_of_the_ros_free_run(run, series):
    """``cvt-sim run --scenario`` of the same scenario and parameters: the same controller on the same plant."""
    from cvt_sim.params import load_config
    from cvt_sim.sil import run_scenario, tcu_parameters
    sc = run[0]
    sil = run_scenario(load_config("physical_involute"), sc, tcu_parameters({"period": CONTROL_PERIOD_S}),
                       period_s=CONTROL_PERIOD_S)
    t_sil = np.rint(sil.series["t"] * 1e9).astype(np.int64)
    t_ros = np.rint(series["t"] * 1e9).astype(np.int64)
    common, i_sil, i_ros = np.intersect1d(t_sil, t_ros, return_indices=True)
    assert len(common) >= 0.99 * len(t_sil)
    a, b = sil.series["ratio_geometric"][i_sil], series["ratio_geometric"][i_ros]
    diff = np.abs(a - b) / b
    worst = int(np.argmax(diff))
    assert a.tobytes() == b.tobytes(), (f"ratio differs by up to {diff.max():.3e} (at t = {common[worst] * 1e-9:.3f} s; "
                                        f"first difference at t = {common[np.argmax(a != b)] * 1e-9:.3f} s): the plant "
                                        "or the controller computes differently over ROS")


def test_controller_clamps_at_least_the_slip_safe_force(run):
    """Both pulleys are clamped at least with the rule's force F = SF T cos(beta) / (2 mu R_p), except while
    the pressure rate limit raises them to it (after a torque step; the engine torque is capped meanwhile to
    what the acting clamps carry) or a pressure is saturated.

    Every record is checked: a below-rule record must have a higher secondary pressure than the record
    before it.  (Checking every 50th record only, the rule failed when the grid fell on a rise: the
    records the test's reader received decide the grid.)"""
    from cvt_sim.control import ClampRule
    from cvt_sim.params import load_config
    _, status, tcu_status = run
    rule = ClampRule.from_config(load_config("physical_involute"))
    a_p, a_s = rule.piston_area_primary_m2, rule.piston_area_secondary_m2
    prev = None
    rising = 0
    for ns, v in sorted(tcu_status.items()):
        f_min = rule.secondary_force_N(v["clamp_torque_Nm"], v["primary_radius_m"]) * (1 - 1e-9)
        below = v["secondary_pressure_Pa"] * a_s < f_min or v["primary_pressure_Pa"] * a_p < f_min
        if below and v["saturated"] != 1.0 and prev is not None:
            assert v["secondary_pressure_Pa"] > prev["secondary_pressure_Pa"], (
                f"t = {ns * 1e-9:.4f} s: clamps {v['secondary_pressure_Pa'] * a_s:.0f} / "
                f"{v['primary_pressure_Pa'] * a_p:.0f} N below the rule's {f_min:.0f} N and not rising")
            rising += 1
        assert math.isfinite(v["integrator"])
        prev = v
    assert rising <= RISING_BELOW_RULE_MAX * len(tcu_status), \
        f"{rising} of {len(tcu_status)} records below the rule while rising"
