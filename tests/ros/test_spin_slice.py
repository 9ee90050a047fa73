"""``runtime.spin_slice``: both executors hand a published message to its callback within a slice, and slicing
keeps nothing on the future it waits for (one per slice would grow without bound in a node running for hours)."""
from __future__ import annotations

import contextlib

import pytest

from rosutil import require_ros  # noqa: E402

require_ros()

pytestmark = pytest.mark.ros

SLICES = 200                   # slices per executor (as many as 10 s of the logger's main loop)
SLICE_S = 0.005
DELIVERY_SLICES = 400          # a message published to a matched reader arrives within this many slices


@contextlib.contextmanager
def _spun(kind: str, make_node):
    """``(node, executor)`` in a context of their own: ``make_node(context)`` served by the events or the Python
    executor; the executor, the node and the context end with the block."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.experimental import EventsExecutor
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    try:
        node = make_node(ctx)
        ex = EventsExecutor(context=ctx) if kind == "events" else SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        yield node, ex
        ex.shutdown()
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)


@pytest.mark.parametrize("kind", ["events", "python"])
def test_spin_slice_delivers_and_keeps_nothing(kind):
    import rclpy
    from std_msgs.msg import Float64
    from cvt_sim.ros import runtime
    with _spun(kind, lambda ctx: rclpy.create_node(f"spin_slice_{kind}", namespace="/spin_slice",
                                                   context=ctx)) as (node, ex):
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


@pytest.mark.parametrize("kind", ["events", "python"])
def test_a_polled_node_leaves_its_subscriptions_to_the_owner_in_arrival_order(kind):
    """``runtime.polled_node``: the executor serves the node (its other subscription's callback runs) but
    never takes from a polled subscription; ``take_in_arrival_order`` then returns every sample of two
    topics published alternately in the order they were received, with DDS's reception times."""
    import time
    from std_msgs.msg import Float64
    from cvt_sim.ros import runtime
    with _spun(kind, lambda ctx: runtime.polled_node(f"polled_{kind}", namespace="/spin_slice",
                                                     context=ctx)) as (node, ex):
        served = []
        node.create_subscription(Float64, "served", lambda m: served.append(m.data), 10)
        subs = {name: runtime.polled_subscription(node, Float64, name, 10) for name in ("a", "b")}
        assert {s.topic_name for s in node._subscriptions} >= {"/spin_slice/a", "/spin_slice/b"}
        pubs = {name: node.create_publisher(Float64, name, 10) for name in ("a", "b", "served")}
        for _ in range(DELIVERY_SLICES):
            if all(p.get_subscription_count() for p in pubs.values()) and all(s.get_publisher_count() for s in subs.values()):
                break
            runtime.spin_slice(ex, SLICE_S)
        t0 = time.time_ns()
        sent = [("a", 0.0), ("b", 1.0), ("a", 2.0), ("b", 3.0), ("a", 4.0)]
        for name, v in sent:
            pubs[name].publish(Float64(data=v))
            time.sleep(0.002)                      # distinct reception times
        pubs["served"].publish(Float64(data=9.0))
        got = []
        for _ in range(DELIVERY_SLICES):
            runtime.spin_slice(ex, SLICE_S)        # the executor runs: it must not take a polled sample
            got += runtime.take_in_arrival_order(subs)
            if len(got) == len(sent) and served:
                break
        from rclpy.serialization import deserialize_message
        assert [(k, deserialize_message(raw, Float64).data) for _, k, raw in got] == sent
        stamps = [t for t, _, _ in got]
        assert stamps == sorted(stamps) and t0 <= stamps[0] <= time.time_ns()
        assert served == [9.0]
        assert runtime.take_in_arrival_order(subs) == []
