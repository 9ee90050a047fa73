# The product's main run: spin-up, a ratio sweep under torque, a torque step (tcu_node plays it on
# simulated time; cvt-sim ros up / ros2 launch cvt_sim cvt.launch.xml start it by default).
# The load is a dynamometer / road load: load_torque + load_damping * omega_secondary, so the
# torque-driven drive line settles at omega_s = input_torque * ratio * efficiency / load_damping.
name: default
description: Spin-up to 20 N m, ratio sweep 1.0 -> 1.25 -> 0.8 -> 1.0 under torque, torque step 20 -> 30 N m
channels:
  ratio: {unit: "-", interpolation: linear}
  input_torque: {unit: "N*m", interpolation: linear}
  load_torque: {unit: "N*m", interpolation: linear}
  load_damping: {unit: "N*m*s/rad", interpolation: step}
table:
  #  t [s]  ratio  input_torque  load_torque  load_damping
  - [0.0,   1.0,   0.0,          0.0,         0.25]    # spin-up: torque ramps in over 1 s
  - [1.0,   1.0,   20.0,         0.0,         0.25]
  - [3.0,   1.0,   20.0,         0.0,         0.25]    # ratio sweep under 20 N m at 0.05 /s: the converged
  - [8.0,   1.25,  20.0,         0.0,         0.25]    # plant shifts at most ~0.1 /s (self-locking wedge,
  - [17.0,  0.8,   20.0,         0.0,         0.25]    # README "ROS 2"), so this sweep can be followed
  - [21.0,  1.0,   20.0,         0.0,         0.25]
  - [23.0,  1.0,   20.0,         0.0,         0.25]    # torque step
  - [23.001, 1.0,  30.0,         0.0,         0.25]
  - [26.0,  1.0,   30.0,         0.0,         0.25]
