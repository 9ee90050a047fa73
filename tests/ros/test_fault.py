"""A diverging model: the node stops stepping, reports ERROR with the cause, publishes nothing
non-finite, keeps serving and recovers through ~/reset.

The plant runs in this process (a thread, its own rclpy context) so that the test can poison its
state with a NaN between two periods - the core then raises SimulationDiverged as for a real blow-up;
the observer is a separate context (its own DDS participant).
"""
from __future__ import annotations

import math
import threading

import numpy as np
import pytest

from rosutil import require_ros  # noqa: E402

require_ros()

from rosutil import Client  # noqa: E402

pytestmark = pytest.mark.ros


def test_divergence_is_reported_and_reset_recovers():
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import JointState
    from std_srvs.srv import Trigger
    from cvt_msgs_py import convert as C
    from cvt_msgs_py import topics as T
    from cvt_sim.ros import sim_node as S
    from cvt_sim.ros.plant.settings import specs
    from cvt_sim.ros.runtime import StopFlag, declare

    ctx = rclpy.Context()
    rclpy.init(context=ctx, args=["sim_node", "--ros-args", "-p", "mode:=fast", "-p", "diagnostics_period:=0.2",
                                  "-p", "rate_joint_states:=100.0", "-p", "rate_status:=100.0",
                                  "-p", "rate_ratio:=100.0", "-p", "rate_chain:=20.0"])
    from cvt_sim.ros.runtime import polled_node
    node = polled_node("sim_node", namespace="/cvt", context=ctx)   # as sim_node's main makes it (polled commands)
    stop = StopFlag()
    plant = S.SimNode(node, declare(node, specs()), stop)
    ex = SingleThreadedExecutor(context=ctx)
    ex.add_node(node)

    def spin():
        while not stop:
            ex.spin_once(timeout_sec=0.05)
    threads = [threading.Thread(target=spin, daemon=True), threading.Thread(target=plant.run, daemon=True)]
    for th in threads:
        th.start()
    client = Client("fault_observer")
    joints: list = []
    client.node.create_subscription(JointState, T.PULLEY_JOINT_STATES, lambda m: joints.append(m), 100)
    diag = {}
    client.node.create_subscription(DiagnosticArray, T.DIAGNOSTICS,
                                    lambda m: diag.update(C.diagnostic_values(m) or {}), 10)
    # the NaN goes in on the stepping thread, between two periods (after the period's commands, before its
    # advance): written from this thread it landed inside the compiled advance, which runs without the GIL and
    # could write the coordinate back over it (a CI run saw no fault in 240 s)
    poison = threading.Event()
    stepper = plant.plant
    apply_commands = stepper.apply_commands

    def apply_commands_then_poison():
        apply_commands()
        if poison.is_set():
            poison.clear()
            stepper.sim.state.y[0] = math.nan               # the state stops being finite
    stepper.apply_commands = apply_commands_then_poison
    try:
        client.spin_until(lambda: len(joints) > 3, what="plant running")
        poison.set()
        client.spin_until(lambda: diag.get("fault") == "true", what="fault report")
        # caught by the core (SimulationDiverged) or, first, by the node's finiteness check before publishing
        cause = diag["fault_cause"]
        assert diag["level"] == 2 and ("diverged" in cause or "non-finite" in cause) and "~/reset" in diag["message"]
        t_fault = plant.sim.state.t
        n = len(joints)
        client.spin_for(0.5)
        assert plant.sim.state.t == t_fault                 # stepping stopped
        for m in joints[n - 1:]:
            assert all(math.isfinite(v) for v in (*m.position, *m.velocity, *m.effort))
        assert client.call(Trigger, "/cvt/sim_node/reset", Trigger.Request()).success   # still serving
        client.spin_until(lambda: diag.get("fault") == "false" and plant.sim.state.t > 0.05, what="recovery")
        assert np.all(np.isfinite(plant.sim.state.y))
    finally:
        client.close()
        stop.event.set()
        for th in threads:
            th.join(timeout=10)
        ex.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.shutdown(context=ctx)
