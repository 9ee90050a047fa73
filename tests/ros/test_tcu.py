"""tcu_node + sim_node in lockstep playing the ratio_step scenario: ratio steps 1.0 -> 1.3 -> 0.8
under a constant 20 N m are followed within 2 % and held for 2 s, without gross slip."""
from __future__ import annotations

import signal

import numpy as np
import pytest

from rosutil import require_ros  # noqa: E402

require_ros()

from rosutil import Client, NodeProcess  # noqa: E402

pytestmark = pytest.mark.ros

RATIO_TOL = 0.02                 # issue: steady-state tracking within 2 %
GROSS_SLIP_TOL = 0.05            # speed ratio within 5 % of the geometric ratio: the chain is not slipping grossly
                                 # (a slipping pulley in this model runs away by 100 % and more)
# hold windows of configs/scenarios/ratio_step.yaml: steps at 0.5 s (-> 1.3) and 7 s (-> 0.8), 2 s holds
# (the plant is within 2 % at about 3.6 s and 13 s: the converged plant shifts at most ~0.1 /s)
WINDOWS = ((4.5, 6.5, 1.3), (16.5, 18.5, 0.8))
MIN_SAMPLES = 100                # of 400 status records per window (a slow reader may miss some)
# A 5 ms control period (200 Hz TCU, a common rate for ratio control) keeps the lockstep round trips,
# which a loaded machine makes slow, to 2000 for the run; the physics step is unchanged (dt divides it).
CONTROL_PERIOD_S = 0.005
RATE_HZ = 1.0 / CONTROL_PERIOD_S


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import PointCloud2
    from cvt_msgs_py import convert as C
    from cvt_msgs_py import topics as T
    d = tmp_path_factory.mktemp("tcu")
    sim = NodeProcess("sim_node", {"mode": "lockstep", "rate_chain": 0.0, "ready_timeout": 5.0,
                                   "control_period": CONTROL_PERIOD_S, "rate_status": RATE_HZ,
                                   "rate_joint_states": RATE_HZ, "rate_ratio": RATE_HZ}, log=d / "sim.log")
    from cvt_sim.ros import bringup            # the tcu gets the launch file's parameter file
    _, nodes = bringup.read_launch(bringup.launch_file_path(), {"mode": "lockstep", "scenario": "ratio_step"})
    tcu_spec = next(n for n in nodes if n.executable == "tcu_node")
    tcu = NodeProcess("tcu_node", extra=["--params-file", tcu_spec.param_files[0], "-p", "mode:=lockstep",
                                         "-p", "scenario:=ratio_step", "-p", f"period:={CONTROL_PERIOD_S}"], log=d / "tcu.log")
    client = Client("tcu_test_observer")
    q = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    status: dict[int, dict] = {}
    tcu_status: dict[int, dict] = {}
    client.node.create_subscription(PointCloud2, T.STATUS,
                                    lambda m: status.setdefault(C.stamp_to_ns(m.header.stamp),
                                                                C.status_from_msg(m).values), q)
    client.node.create_subscription(PointCloud2, T.TCU_STATUS,
                                    lambda m: tcu_status.setdefault(C.stamp_to_ns(m.header.stamp),
                                                                    C.tcu_status_from_msg(m).values), q)
    end_ns = int(WINDOWS[-1][1] * 1e9)
    try:
        client.spin_until(lambda: status and max(status) >= end_ns, timeout=900.0, what="18.5 s of simulated time",
                          proc=sim)
        assert tcu.alive(), tcu.log_text()[-3000:]
        yield status, tcu_status
    finally:
        client.close()
        rc_tcu = tcu.stop(signal.SIGTERM)
        rc_sim = sim.stop(signal.SIGTERM)
        assert rc_tcu == 0 and rc_sim == 0, (rc_tcu, rc_sim, tcu.log_text()[-2000:], sim.log_text()[-2000:])


def _window(records: dict[int, dict], t0: float, t1: float) -> list[dict]:
    return [v for ns, v in sorted(records.items()) if t0 * 1e9 <= ns < t1 * 1e9]


@pytest.mark.parametrize("t0, t1, target", WINDOWS)
def test_ratio_setpoint_is_followed_within_2_percent_and_held_for_2_s(run, t0, t1, target):
    status, tcu_status = run
    w = _window(status, t0, t1)
    assert len(w) >= MIN_SAMPLES
    r = np.array([v["ratio_geometric"] for v in w])
    err = np.abs(r / target - 1)
    assert err.max() < RATIO_TOL, (r.min(), r.max())
    slip = np.abs(np.array([v["ratio_speed"] for v in w]) / r - 1)
    assert slip.max() < GROSS_SLIP_TOL, slip.max()
    # constant input torque through the window, and the controller saw the same setpoint
    tw = _window(tcu_status, t0, t1)
    assert len(tw) >= MIN_SAMPLES
    assert {v["torque_demand_Nm"] for v in tw} == {20.0} and {v["ratio_setpoint"] for v in tw} == {target}
    assert all(v["applied_torque_primary_Nm"] == 20.0 for v in w)


def test_controller_clamps_at_least_the_slip_safe_force(run):
    """Both pulleys are clamped at least with the rule's force F = SF T cos(beta) / (2 mu R_p)."""
    import math
    from cvt_sim.control import ClampRule
    from cvt_sim.params import load_config
    status, tcu_status = run
    rule = ClampRule.from_config(load_config("physical_involute"))
    for ns, v in sorted(tcu_status.items())[::50]:
        f_min = rule.secondary_force_N(v["clamp_torque_Nm"], v["primary_radius_m"])
        a_p, a_s = rule.piston_area_primary_m2, rule.piston_area_secondary_m2
        assert v["secondary_pressure_Pa"] * a_s >= f_min * (1 - 1e-9) or v["saturated"] == 1.0
        assert v["primary_pressure_Pa"] * a_p >= f_min * (1 - 1e-9) or v["saturated"] == 1.0
        assert math.isfinite(v["integrator"])
