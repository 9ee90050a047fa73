# Integrator accuracy against converged RK4, on the engine (README, "Integrator accuracy"):
#   cvt-sim sweep docs/sweeps/integrator_accuracy.yaml --out out/accuracy
name: integrator_accuracy
description: Each integrator at its stability limit against RK4 at half its limit, physical set, 60 N m, 40 rad/s
config: physical_involute
points:
  - {input_torque_Nm: 60.0, primary_speed_rad_per_s: 40.0, ratio: 1.0, protocol.method: rk4, protocol.dt: 2.03e-6}
  - {input_torque_Nm: 60.0, primary_speed_rad_per_s: 40.0, ratio: 1.0, protocol.method: rk4}
  - {input_torque_Nm: 60.0, primary_speed_rad_per_s: 40.0, ratio: 1.0, protocol.method: semi_implicit}
  - {input_torque_Nm: 60.0, primary_speed_rad_per_s: 40.0, ratio: 1.0, protocol.method: linear_implicit}
  - {input_torque_Nm: 60.0, primary_speed_rad_per_s: 40.0, ratio: 1.0, protocol.method: linear_implicit_stick}
  - {input_torque_Nm: 60.0, primary_speed_rad_per_s: 40.0, ratio: 1.0, protocol.method: linear_implicit_2d}
  - {input_torque_Nm: 60.0, primary_speed_rad_per_s: 40.0, ratio: 1.4, protocol.method: rk4, protocol.dt: 2.03e-6}
  - {input_torque_Nm: 60.0, primary_speed_rad_per_s: 40.0, ratio: 1.4, protocol.method: rk4}
  - {input_torque_Nm: 60.0, primary_speed_rad_per_s: 40.0, ratio: 1.4, protocol.method: semi_implicit}
  - {input_torque_Nm: 60.0, primary_speed_rad_per_s: 40.0, ratio: 1.4, protocol.method: linear_implicit}
  - {input_torque_Nm: 60.0, primary_speed_rad_per_s: 40.0, ratio: 1.4, protocol.method: linear_implicit_stick}
  - {input_torque_Nm: 60.0, primary_speed_rad_per_s: 40.0, ratio: 1.4, protocol.method: linear_implicit_2d}
set: {}
grid: {}
clamp: {strategy: rule, safety_factor: 1.3}
protocol: {dt: auto, warmup_s: 0.2, window_s: 0.1, record_dt_s: 1.0e-4, steady_tolerance: 0.01}
metrics: all
