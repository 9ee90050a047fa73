# Physical set, pinned chain (Rb = 0): the thesis chain with physical values (model-spec §8).
# Element inertia from its geometry, Hertz contact in series with the pin, clamp-
# pressure-driven sheaves, elastoplastic friction.  Benchmarks and the ROS node use it.
name: physical_pinned
description: Physical set, pinned inter-element contact (Rb = 0)
chain:
  n_elements: {value: 75, unit: "-", source: "Table 5"}
  pitch: {value: 9.33, unit: mm, source: "Table 5"}
  mass: {value: 0.031, unit: kg, source: "Table 5"}
  inertia: {value: 4.832e-7, unit: "kg*m^2", source: "M (p^2 + h^2) / 12 with h = 10 mm link height (Appendix 3 A = 0.010 m)"}
  rear_contact: {value: [-3.7152, -1.5371], unit: mm, source: "listing A_b; model-spec §2"}
  front_contact: {value: [5.6149, -1.5371], unit: mm, source: "listing B_b; model-spec §2"}
  pulley_contact: {value: [-5.5269, 0.0], unit: mm, source: "listing A_bc; model-spec §2"}
  base_radius: {value: 0.0, unit: mm, source: "thesis footnote 2: pinned = same geometry with Rb = 0"}
  joint_stiffness: {value: 2.0761e9, unit: N/m, source: "listing K_b (= 8EA/L link-plate term, Appendix 3)"}
  joint_damping: {value: 310, unit: "N*s/m", source: "model-spec §3 effective damping"}
pulleys:
  centre_distance: {value: 167.99, unit: mm, source: "listing c2c"}
  half_angle: {value: 11, unit: deg, source: "listing pulley_beta"}
  pin_half_length: {value: 15, unit: mm, source: "listing w_link"}
  z0_ref: {value: 3.45, unit: mm, assumption: "half-gap at zero travel: pins at the 1:1 pin radius (59.42 mm) just touch"}
  inertia: {value: 0.028, unit: "kg*m^2", source: "listing J_pulley"}
  bearing_damping: {value: 0.01, unit: "N*m*s/rad", assumption: "small bearing loss"}
contact:
  law: hertz_series
  linear_stiffness: {value: 5.0e5, unit: N/m, source: "listing (unused with hertz_series)"}
  hertz_stiffness: {value: 8.0e10, unit: "N/m^1.5", assumption: "pin crown radius 0.30 m (listing r_pin), steel on steel (model-spec §4)"}
  pin_modulus: {value: 206.8427, unit: GPa, source: "Appendix 3 E"}
  pin_area: {value: 30, unit: "mm^2", source: "Appendix 3 pin section 3 mm x 10 mm"}
  pin_length: {value: 15, unit: mm, assumption: "half the pin length is compressed by each sheave face"}
  damping: {value: 100, unit: "N*s/m", assumption: "about 5 % of critical at the working contact stiffness"}
friction:
  law: elastoplastic
  # Lubricated (model-spec §11): a production chain CVT runs in CVT fluid, boundary-lubricated steel on steel.
  # Table 5's 0.21 / 0.20 lie above tan 11 deg = 0.194 and self-lock the wedge; the thesis sets keep them.
  mu_static: {value: 0.09, unit: "-", assumption: "documented typical value, not a measurement: metal-metal friction in CVT fluid 0.09-0.12 (model-spec §11; the order reported for CVT fluids by Narita, Lubricants 2 (2014) 11-20, and Narita & Priest, Proc. IMechE J 221 (2007) 11-26, not a value read from their tables); lower band edge, below tan beta = 0.194. Equal to mu_dynamic: CVT fluids are formulated so that friction does not fall with sliding speed (no stick-slip)"}
  mu_dynamic: {value: 0.09, unit: "-", assumption: "documented typical value, see mu_static"}
  stick_velocity: {value: 0.01, unit: m/s, assumption: "karnopp/leine only"}
  stick_time_constant: {value: 5.0e-5, unit: s, assumption: "leine only"}
  tangential_stiffness: {value: 2.0e7, unit: N/m, assumption: "tangential contact + pin bending compliance, ~20 um at 400 N; keeps the friction mode far below the joint frequency"}
  tangential_damping: {value: 200, unit: "N*s/m", assumption: "about 25 % of critical for the pin-point effective mass"}
sheaves:
  mode: pressure
  mass: {value: 1.5, unit: kg, assumption: "movable sheave mass of a 2 L CVT pulley"}
  damping: {value: 3000, unit: "N*s/m", assumption: "hydraulic damping of the piston chamber"}
  travel_min: {value: -8, unit: mm, assumption: "travel stops: pin radius up to 78 mm (thesis range) needs -7.2 mm"}
  travel_max: {value: 10, unit: mm, assumption: "travel stops: pin radius down to 34.9 mm needs +9.5 mm"}
  stop_stiffness: {value: 1.0e8, unit: N/m, assumption: "stiff end stops"}
  piston_area_primary: {value: 60, unit: "cm^2", assumption: "not in the thesis; 243 psi x 60 cm^2 = 10 kN clamp"}
  piston_area_secondary: {value: 60, unit: "cm^2", assumption: "not in the thesis; 243 psi x 60 cm^2 = 10 kN clamp"}
hydraulics:
  # Clamp actuation per pulley (model-spec §11): proportional valve (first-order lag), orifice-fed and
  # flow-limited filling from the supply, compressible cylinder.  Not in the thesis: typical values of
  # chain-CVT hydraulics (model-spec §11), stated as assumptions.  mode: ideal applies the commanded
  # pressure at once (model-spec §6; the validation cases and V8 use it).
  mode: valve
  valve_bandwidth: {value: 20, unit: Hz, assumption: "proportional pressure valve, typical 10-50 Hz (model-spec §11); tau_v = 8 ms"}
  discharge_coefficient: {value: 0.65, unit: "-", assumption: "sharp-edged metering orifice, typical 0.6-0.7 (model-spec §11)"}
  valve_area: {value: 5, unit: "mm^2", assumption: "fully open metering area: passes the rated 10 L/min at about a 1 MPa drop"}
  oil_density: {value: 850, unit: "kg/m^3", assumption: "ATF / CVT fluid (model-spec §11)"}
  bulk_modulus: {value: 1.0, unit: GPa, assumption: "effective, with entrained air and hoses, typical 0.7-1.5 GPa (model-spec §11)"}
  dead_volume: {value: 75, unit: "cm^3", assumption: "cylinder and line volume with the sheave at its open stop, typical 50-100 cm^3 (model-spec §11)"}
  supply_pressure: {value: 6.5, unit: MPa, assumption: "line pressure of chain CVTs, about 60-70 bar (model-spec §11); above the commanded 243 psi and the TCU's 6 MPa limit"}
  max_flow: {value: 10, unit: "L/min", assumption: "valve flow available for shifting per pulley, typical 5-15 L/min (model-spec §11): 28 mm/s of sheave speed on 60 cm^2"}
  laminar_pressure: {value: 0.05, unit: MPa, assumption: "numerical: the orifice law is linearised below this pressure drop (finite slope at zero drop; flow within 2.5 % of the orifice law at 1 MPa)"}
drive:
  primary_mode: speed
  secondary_mode: torque
  primary_torque: {value: 0, unit: "N*m", assumption: "speed mode on the primary"}
  load_torque: {value: 20, unit: "N*m", assumption: "moderate load so the chain circulates under torque"}
  primary_speed: {value: 39.4, unit: rad/s, source: "chain speed 2.34 m/s (Table 5)"}
  secondary_speed: {value: 39.4, unit: rad/s, assumption: "only used in speed mode"}
  speed_gain: {value: 20, unit: "N*m*s/rad", assumption: "speed-holding loop on the primary"}
  speed_integral_gain: {value: 400, unit: "N*m/rad", assumption: "speed-holding loop on the primary"}
  primary_pressure: {value: 243, unit: psi, assumption: "equal to the secondary at 1:1"}
  secondary_pressure: {value: 243, unit: psi, source: "Table 5 equivalent secondary pressure"}
initial:
  ratio: {value: 1.0, unit: "-", source: "1:1"}
  chain_speed: {value: 2.34, unit: m/s, source: "Table 5"}
  settle_time: {value: 0.05, unit: s, assumption: "minimum settling: past the first sheave transient; then until stationary"}
  settle_window: {value: 0.05, unit: s, assumption: "stationarity window: twelve pitch passes at 2.34 m/s and two periods of the 25 Hz span-tension oscillation of the physical set"}
  settle_tolerance: {value: 0.01, unit: "-", assumption: "span tensions and held sheave force: mean of the last two windows within 1 % of the two before"}
  settle_max_time: {value: 1.0, unit: s, assumption: "about ten arc transits; settling reports if it is not stationary by then"}
integrator:
  method: linear_implicit_2d    # second order (Newmark joints, synchronised rates): meets the accuracy goal at real time (README "Fidelity")
  dt: {value: auto, unit: s, source: "stability limit of the explicit forces at the settled state (model-spec §7; joints implicit)"}
  step_safety: {value: 0.9, unit: "-", source: "model-spec §7"}
