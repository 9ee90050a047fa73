# ROS 2 parameters of the plant (sim_node) and the mock transmission controller (tcu_node).
# One file for both start-up paths, so they cannot drift:
#   Jazzy install:  ros2 launch cvt_sim cvt.launch.xml        (launch/cvt.launch.xml loads this file)
#   pip set-up:     cvt-sim ros up                            (reads the same launch file and this file)
# Times are simulated seconds unless marked "wall"; rates are Hz of simulated time.
/**/sim_node:
  ros__parameters:
    config: physical_involute        # shipped set or YAML file (cvt-sim configs)
    mode: realtime                   # realtime | fast | lockstep
    control_period: 0.001            # s; dt is chosen to divide it (within the stability limit)
    rate_joint_states: 1000.0
    rate_ratio: 1000.0
    rate_status: 1000.0
    rate_chain: 200.0
    publish_clock: true
    primary_mode: torque             # torque (cmd/primary_torque) | speed (held at primary_speed)
    limits.primary_torque: [-500.0, 500.0]        # N m
    limits.load_torque: [-500.0, 500.0]           # N m
    limits.primary_pressure: [0.0, 10.0e6]        # Pa
    limits.secondary_pressure: [0.0, 10.0e6]      # Pa
    command_timeout: 0.5             # s; then safe_action
    safe_action: zero_torque         # zero_torque (torques to zero, pressures held) | hold
    ready_timeout: 1.0               # s wall, lockstep only
