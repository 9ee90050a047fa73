# The product's main run (tcu_node plays it on simulated time; cvt-sim ros up / ros2 launch cvt_sim
# cvt.launch.xml / cvt-sim session start it by default): a launch, an upshift, a kickdown and a tip-out.
# The load dynamometer runs in speed mode, as a test bench holds the vehicle speed:
# load = load_damping * (omega_s - load_speed), stiffness 2 N m s/rad; the vehicle speeds up through the
# launch and the upshift, and holds through the kickdown and the tip-out.
name: default
description: Launch at 1.5, upshift ramp to 0.5 at 0.3 /s, kickdown 0.5 -> 2.0, tip-out and upshift back to 1.0
channels:
  ratio: {unit: "-", interpolation: linear}
  input_torque: {unit: "N*m", interpolation: linear}
  load_torque: {unit: "N*m", interpolation: linear}
  load_damping: {unit: "N*m*s/rad", interpolation: step}
  load_speed: {unit: "rad/s", interpolation: linear}
table:
  #  t [s]    ratio  input_torque  load_torque  load_damping  load_speed
  - [0.0,     1.0,   0.0,          0.0,         2.0,          39.4]     # the settled plant: 1:1 at 39.4 rad/s
  - [1.5,     1.5,   10.0,         0.0,         2.0,          39.4]     # to the launch ratio, torque coming in
  - [2.0,     1.5,   40.0,         0.0,         2.0,          39.4]
  - [4.0,     1.5,   40.0,         0.0,         2.0,          80.0]     # launch: the vehicle speeds up in low
  - [7.3333,  0.5,   25.0,         0.0,         2.0,          160.0]    # upshift ramp at 0.3 /s while accelerating
  - [9.0,     0.5,   20.0,         0.0,         2.0,          160.0]    # cruise in overdrive
  - [9.001,   2.0,   60.0,         0.0,         2.0,          160.0]    # kickdown
  - [11.5,    2.0,   60.0,         0.0,         2.0,          160.0]
  - [11.501,  2.0,   0.0,          0.0,         2.0,          160.0]    # tip-out: the driver lifts off
  - [14.8333, 1.0,   0.0,          0.0,         2.0,          160.0]    # and the TCU upshifts at 0.3 /s
  - [16.0,    1.0,   0.0,          0.0,         2.0,          160.0]
