# Design study: involute base radius x ratio -> torque ripple, polygonal span force and efficiency.
#   cvt-sim sweep docs/sweeps/rb_ratio_study.yaml --out out/rb_ratio --plot ratio:chain.base_radius_m:efficiency,torque_ripple_rms_secondary_Nm,polygonal_order1_N
name: rb_ratio_study
description: Physical involute chain, Rb 0 (pinned geometry) to 75 mm, controlled clamping at 60 N m input
config: physical_involute
grid:
  chain.base_radius_m: [0.0, 0.040, 0.0562327, 0.075]
  ratio: [0.7, 1.0, 1.4]
  input_torque_Nm: [60.0]
  primary_speed_rad_per_s: [40.0]
points: []
set: {}
clamp: {strategy: rule, safety_factor: 1.3}
protocol:
  method: rk4               # the converged reference integrator (linear_implicit damps the ripple 20-45 %)
  dt: auto                  # RK4 stability limit at each settled state
  warmup_s: 0.2             # the settled state is a transient for ~0.15 s (span tensions, sheaves)
  window_s: 0.1             # 10 Hz resolution: polygonal order 1 at ~250 Hz resolved
  record_dt_s: 1.0e-4
  steady_tolerance: 0.01
metrics: all
