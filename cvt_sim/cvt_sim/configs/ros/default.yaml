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
    rate_ratio: 100.0                # a convenience for people and plots (the controller reads status)
    rate_status: 1000.0
    rate_chain: 50.0                 # viewers (chain dynamics are analysed from offline recordings)
    publish_clock: true
    primary_mode: torque             # torque (cmd/primary_torque) | speed (held at primary_speed)
    limits.primary_torque: [-500.0, 500.0]        # N m
    limits.load_torque: [-500.0, 500.0]           # N m
    limits.primary_pressure: [0.0, 10.0e6]        # Pa
    limits.secondary_pressure: [0.0, 10.0e6]      # Pa
    command_timeout: 0.5             # s; then safe_action
    safe_action: zero_torque         # zero_torque (torques to zero, pressures held) | hold
    ready_timeout: 1.0               # s wall, lockstep only
    # who writes the outputs, and real-time scheduling of the stepping thread (README "Speed"); for a
    # hardware-in-the-loop rig on Linux e.g. publisher: process, cpu: 1, rt_priority: 80, lock_memory: true
    publisher: inline                # inline | thread | process (a child process writes the outputs)
    cpu: -1                          # run the stepping thread alone on this CPU (-1: no pinning)
    rt_priority: 0                   # SCHED_FIFO priority in realtime mode (0: normal scheduling)
    lock_memory: false               # mlockall (no page faults in a period)

/**/tcu_node:
  ros__parameters:
    # the mock TCU runs on the status stamps and reads no node clock (log stamps are wall time either way):
    # use_sim_time would only subscribe it to /clock at 1 kHz, 0.05 of a core here. Your own controller:
    # use_sim_time: true (docs/ros.md)
    use_sim_time: false
    config: physical_involute        # the clamp rule's friction, sheave angle and piston areas
    mode: realtime                   # the plant's mode; lockstep: answer every period with cmd/ready
    period: 0.001                    # s; the plant's status rate must be at least 1 / period
    scenario: ""                     # '' = follow cmd/ratio and cmd/torque_demand (the launch file sets it)
    ratio: 1.0                       # setpoint until cmd/ratio arrives
    torque_demand: 0.0               # N m, until cmd/torque_demand arrives
    ratio_feedback: geometric        # geometric (pin radii) | speed (omega_p / omega_s)
    safety_factor: 1.3               # clamp rule F = SF T cos(beta) / (2 mu R_p)
    min_clamp_force: 2000.0          # N
    kp: 40.0                         # thrust ratio per unit ratio error (a 1 % error: 0.4 of kappa); tuned offline on
                                     # the lubricated, valve-actuated plant (docs "Shifting": the four TCU figures)
    ki: 20.0                         # 1/s (inside a 0.03 ratio-error zone): trims the feed-forward's error
    rate_feedforward: 8.0            # s: kappa per unit setpoint rate at 100 rad/s (scaled by 100 / omega_p): a ramp
                                     # needs kappa off kappa* by its rate's worth (the shift is an integrator)
    # steady-state thrust ratio F_p / F_s holding each ratio (feed-forward): the kappa the closed loop holds in
    # the offline kickdown run (0.5: 20 N m, 1.0: 20-80 N m, 2.0: 50 N m); the integrator trims the rest
    thrust_ratio.ratios: [0.5, 1.0, 2.0]
    thrust_ratio.values: [2.15, 1.2, 0.85]
    # kappa*(ratio, torque) map identified from the chain model (cvt-sim shiftmap --write-kappa-map; docs
    # "Shifting"): auto = configs/tcu/kappa_star_<config>.yaml if it ships (physical_involute), else the table
    # above; '' = the table; or a file / shipped map name.  '' by default: the shipped map's kappa* (zero of the
    # open-loop rate 20-80 ms after a step from a held sheave) lies 8-35 % below the kappa the closed loop holds
    # (1.18 / 1.78 / 0.56 against 1.28 / 2.15 / 0.85 at 1.0 / 0.5 / 2.0), and with it the 0.3 /s ramp lagged 3.7 %
    thrust_ratio.map: ""
    thrust_ratio.limits: [0.1, 10.0] # a kickdown needs kappa far below kappa*: the valves' flow and the 6 MPa
                                     # pressure limit cap the shift speed, not these limits
    pressure.limits: [1.0e5, 6.0e6]  # Pa
    pressure.rate_limit: 5.0e7       # Pa/s

/**/rerun_logger:
  ros__parameters:
    # the plant's publish rates above: a stamped frame missing at these rates counts as missed
    rate_joint_states: 1000.0
    rate_status: 1000.0
    rate_chain: 50.0
