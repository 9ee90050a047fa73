"""``runtime.spin_slice``: both executors hand a published message to its callback within a slice, and slicing
keeps nothing on the future it waits for (one per slice would grow without bound in a node running for hours)."""
from __future__ import annotations

import pytest

from rosutil import require_ros  # noqa: E402

require_ros()

pytestmark = pytest.mark.ros

SLICES = 200                   # slices per executor (as many as 10 s of the logger's main loop)
SLICE_S = 0.005
DELIVERY_SLICES = 400          # a message published to a matched reader arrives within this many slices


@pytest.mark.parametrize("kind", ["events", "python"])
def test_spin_slice_delivers_and_keeps_nothing(kind):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.experimental import EventsExecutor
    from std_msgs.msg import Float64
    from cvt_sim.ros import runtime
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        node = rclpy.create_node(f"spin_slice_{kind}", namespace="/spin_slice", context=ctx)
        ex = EventsExecutor(context=ctx) if kind == "events" else SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        got = []
        node.create_subscription(Float64, "x", lambda m: got.append(m.data), 10)
        pub = node.create_publisher(Float64, "x", 10)
        for _ in range(DELIVERY_SLICES):
            if pub.get_subscription_count():
                break
            runtime.spin_slice(ex, SLICE_S)
        pub.publish(Float64(data=1.5))
        for _ in range(DELIVERY_SLICES):
            runtime.spin_slice(ex, SLICE_S)
            if got:
                break
        assert got == [1.5]
        for _ in range(SLICES):
            runtime.spin_slice(ex, 0.0)
        if runtime._NEVER is not None:
            assert not getattr(runtime._NEVER, "_callbacks", []), "spin_slice left callbacks on its future"
        ex.shutdown()
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)
