"""ROS 2 adapters on top of the core (``sim_node``, ``tcu_node``, the ``cvt-sim ros`` bring-up).

Nothing below this package imports it; the interface contract lives in ``cvt_msgs_py``.
"""
