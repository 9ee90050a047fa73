# Thesis set, involute chain: reproduces the thesis's dynamic runs (model-spec §8).
# Fixed sheaves (z0 = 3 mm), the listing's reduced linear pin stiffness and element
# inertia, Leine friction.  Values marked "assumption" are not given by the thesis.
name: thesis_involute
description: Thesis reproduction set, involute inter-element contact (GCI, Rb = 56.2327 mm)
chain:
  n_elements: {value: 75, unit: "-", source: "Table 5 / listing n_links = 75"}
  pitch: {value: 9.33, unit: mm, source: "Table 5, chain pitch (uncurved)"}
  mass: {value: 0.031, unit: kg, source: "Table 5, chain element mass"}
  inertia: {value: 1.195e-3, unit: "kg*m^2", source: "Appendix 2 listing I_link (thesis set only; freezes rotation)"}
  rear_contact: {value: [-3.7152, -1.5371], unit: mm, source: "Appendix 2 listing A_b; model-spec §2"}
  front_contact: {value: [5.6149, -1.5371], unit: mm, source: "Appendix 2 listing B_b; model-spec §2"}
  pulley_contact: {value: [-5.5269, 0.0], unit: mm, source: "Appendix 2 listing A_bc; model-spec §2"}
  base_radius: {value: 56.2327, unit: mm, source: "Appendix 1 listing Rb (GCI involute)"}
  joint_stiffness: {value: 2.0761e9, unit: N/m, source: "Appendix 2 listing K_b; equals the link-plate term 8EA/L of Appendix 3 alone"}
  joint_damping: {value: 310, unit: "N*s/m", source: "listing C_b = 1e4 on momenta x 31 g (model-spec §3)"}
pulleys:
  centre_distance: {value: 167.99, unit: mm, source: "Appendix 2 listing c2c (Nissan 2L CVT)"}
  half_angle: {value: 11, unit: deg, source: "Appendix 2 listing pulley_beta; Table 4"}
  pin_half_length: {value: 15, unit: mm, source: "listing w_link = 0.030/2"}
  z0_ref: {value: 3.0, unit: mm, source: "listing z0 = 0.0030 (fixed sheaves)"}
  inertia: {value: 0.028, unit: "kg*m^2", source: "listing J_pulley"}
  bearing_damping: {value: 0.01, unit: "N*m*s/rad", assumption: "small bearing loss, not given by the thesis"}
contact:
  law: linear
  linear_stiffness: {value: 5.0e5, unit: N/m, source: "listing K_link reduced x100 'to make the equations less stiff', reconstructed (model-spec §4)"}
  hertz_stiffness: {value: 8.0e10, unit: "N/m^1.5", assumption: "pin crown radius 0.30 m (listing r_pin), steel on steel (model-spec §4)"}
  pin_modulus: {value: 206.8427, unit: GPa, source: "Appendix 3 E = 2.068427e11 Pa"}
  pin_area: {value: 30, unit: "mm^2", source: "Appendix 3 pin section B x A = 3 mm x 10 mm"}
  pin_length: {value: 15, unit: mm, assumption: "half the pin length is compressed by each sheave face"}
  damping: {value: 20, unit: "N*s/m", assumption: "about 10 % of critical for K_link and half an element mass"}
friction:
  law: leine
  mu_static: {value: 0.21, unit: "-", source: "Table 5"}
  mu_dynamic: {value: 0.20, unit: "-", source: "Table 5"}
  stick_velocity: {value: 0.1, unit: m/s, source: "Fig. 26 / listing DV = 0.1 m/s"}
  stick_time_constant: {value: 5.0e-5, unit: s, assumption: "tau_s >= 4 dt (model-spec §5) at the 5 us RK4 step"}
  tangential_stiffness: {value: 2.0e7, unit: N/m, assumption: "elastoplastic only; unused in this set"}
  tangential_damping: {value: 200, unit: "N*s/m", assumption: "elastoplastic only; unused in this set"}
sheaves:
  mode: fixed
  mass: {value: 1.5, unit: kg, assumption: "movable sheave mass; unused with fixed sheaves"}
  damping: {value: 2000, unit: "N*s/m", assumption: "hydraulic damping; unused with fixed sheaves"}
  travel_min: {value: -4, unit: mm, assumption: "travel stops; unused with fixed sheaves"}
  travel_max: {value: 4, unit: mm, assumption: "travel stops; unused with fixed sheaves"}
  stop_stiffness: {value: 1.0e8, unit: N/m, assumption: "stiff end stops"}
  piston_area_primary: {value: 60, unit: "cm^2", assumption: "not in the thesis; 243 psi x 60 cm^2 = 10 kN clamp"}
  piston_area_secondary: {value: 60, unit: "cm^2", assumption: "not in the thesis; 243 psi x 60 cm^2 = 10 kN clamp"}
hydraulics:
  # The thesis has no hydraulics: the commanded pressure acts on the piston at once (model-spec §6).
  mode: ideal
drive:
  primary_mode: speed
  secondary_mode: torque
  primary_torque: {value: 0, unit: "N*m", source: "no transmitted torque (thesis Figs. 30-34)"}
  load_torque: {value: 0, unit: "N*m", source: "no transmitted torque (thesis Figs. 30-34)"}
  primary_speed: {value: 39.4, unit: rad/s, source: "chain speed 2.34 m/s (Table 5) at the 59.4 mm pin radius"}
  secondary_speed: {value: 39.4, unit: rad/s, assumption: "only used in speed mode"}
  speed_gain: {value: 20, unit: "N*m*s/rad", assumption: "speed-holding loop on the primary (model-spec §6)"}
  speed_integral_gain: {value: 400, unit: "N*m/rad", assumption: "speed-holding loop on the primary"}
  primary_pressure: {value: 243, unit: psi, source: "Table 5 equivalent secondary pressure (unused with fixed sheaves)"}
  secondary_pressure: {value: 243, unit: psi, source: "Table 5 equivalent secondary pressure"}
initial:
  ratio: {value: 1.0, unit: "-", source: "chain_init: 1:1 ratio"}
  chain_speed: {value: 2.34, unit: m/s, source: "Table 5 linear chain speed"}
  settle_time: {value: 0.01, unit: s, source: "listing t_end = 1e-2 s (minimum; then until stationary)"}
  settle_window: {value: 0.05, unit: s, assumption: "stationarity window: twelve pitch passes at 2.34 m/s and two periods of the 25 Hz span-tension oscillation of the physical set"}
  settle_tolerance: {value: 0.01, unit: "-", assumption: "span tensions and held sheave force: mean of the last two windows within 1 % of the two before"}
  settle_max_time: {value: 1.0, unit: s, assumption: "about ten arc transits; settling reports if it is not stationary by then"}
integrator:
  method: rk4
  dt: {value: auto, unit: s, source: "stability limit from the settled state (model-spec §7); thesis used 5 us"}
  step_safety: {value: 0.9, unit: "-", source: "model-spec §7"}
