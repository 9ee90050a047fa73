"""The ROS-free half of ``sim_node``: everything the plant node decides, none of how ROS carries it.

Nothing here imports ``rclpy``, ``cvt_msgs_py`` or a message type, so every rule is unit-tested
without a middleware (``tests/unit/test_plant_*.py``):

* :mod:`.settings` -- the node's parameter table (types, ranges, read-only flags) and the rate rules;
* :mod:`.commands` -- command limits (the range check), the latest valid value of each command,
  staleness and the safe action;
* :mod:`.pacing` -- realtime deadlines, lateness, overruns and re-anchoring;
* :mod:`.diagnostics` -- the ``/diagnostics`` level, message and values from the loop's counters;
* :mod:`.records` -- the ``status`` record and the ``chain/elements`` columns from the core's records;
* :mod:`.stepper` -- the stepping loop (modes, lockstep handshake, reset, pause, faults) that owns the
  simulator; the node hands it hooks that publish.

``cvt_sim.ros.sim_node`` wires these to ROS; ``cvt_sim.ros.messages`` turns records into messages.
"""
