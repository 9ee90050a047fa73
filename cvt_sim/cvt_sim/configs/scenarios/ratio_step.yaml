# Short ratio-step run for tests and demos: 1.0 -> 1.3 -> 0.8 under a constant 20 N m input torque,
# dynamometer load 0.25 N m s/rad (tests/ros/test_tcu.py asserts tracking within 2 % and a 2 s hold).
# The converged plant shifts at most ~0.1 /s (self-locking wedge, README "ROS 2"): the upshift is
# within 2 % after ~3 s, the downshift after ~6 s; each hold window starts ~1-3 s after that.
name: ratio_step
description: Ratio steps 1.0 -> 1.3 (t = 0.5 s) -> 0.8 (t = 7 s) under a constant 20 N m
channels:
  ratio: {unit: "-", interpolation: step}
  input_torque: {unit: "N*m", interpolation: step}
  load_torque: {unit: "N*m", interpolation: step}
  load_damping: {unit: "N*m*s/rad", interpolation: step}
table:
  #  t [s]  ratio  input_torque  load_torque  load_damping
  - [0.0,   1.0,   20.0,         0.0,         0.25]
  - [0.5,   1.3,   20.0,         0.0,         0.25]
  - [7.0,   0.8,   20.0,         0.0,         0.25]
  - [19.0,  0.8,   20.0,         0.0,         0.25]
