# The TCU's test drive on a dynamometer bench (the four figures of docs "Shifting", tested offline and over
# ROS lockstep): an upshift ramp at 0.3 /s, a kickdown 0.5 -> 2.0 with the torque demand up, back to 1:1, and
# a torque step 20 -> 80 N m at a held ratio.  The load dynamometer runs in speed mode, as a bench holds the
# vehicle speed: load = load_damping * (omega_s - load_speed), stiffness 2 N m s/rad (the secondary within
# about 40 rad/s of its setpoint at 80 N m through 1:1; a stiffer bench, 5 N m s/rad, went unstable through
# the ROS latency of a realtime run on a machine too slow for real time).
name: kickdown
description: Upshift ramp 1.0 -> 0.5 at 0.3 /s, kickdown 0.5 -> 2.0 (20 -> 50 N m), back to 1.0, torque step 20 -> 80 N m
channels:
  ratio: {unit: "-", interpolation: linear}
  input_torque: {unit: "N*m", interpolation: linear}
  load_torque: {unit: "N*m", interpolation: linear}
  load_damping: {unit: "N*m*s/rad", interpolation: step}
  load_speed: {unit: "rad/s", interpolation: linear}
table:
  #  t [s]   ratio  input_torque  load_torque  load_damping  load_speed
  - [0.0,    1.0,   0.0,          0.0,         2.0,          39.4]     # the settled plant: 1:1 at 39.4 rad/s
  - [1.5,    1.0,   20.0,         0.0,         2.0,          100.0]    # spin-up: torque in, bench to 100 rad/s
  - [2.0,    1.0,   20.0,         0.0,         2.0,          100.0]
  - [3.6667, 0.5,   20.0,         0.0,         2.0,          150.0]    # upshift ramp at 0.3 /s, vehicle speeding up
  - [5.0,    0.5,   20.0,         0.0,         2.0,          150.0]    # cruise in overdrive
  - [5.001,  2.0,   50.0,         0.0,         2.0,          150.0]    # kickdown: full ratio range, torque demand up
  - [7.0,    2.0,   50.0,         0.0,         2.0,          150.0]
  - [7.001,  1.0,   20.0,         0.0,         2.0,          150.0]    # back to 1:1
  - [9.0,    1.0,   20.0,         0.0,         2.0,          150.0]
  - [9.001,  1.0,   80.0,         0.0,         2.0,          150.0]    # torque step 20 -> 80 N m at a held ratio
  - [11.0,   1.0,   80.0,         0.0,         2.0,          150.0]
