"""Checks that would have caught the bugs a reviewer planted (issue "Tests that catch what slipped through").

Each test names the physics or the contract it checks, and each was run against its
planted bug (a one-line change, reverted) and failed there:

* every configuration value reaches the kernel's parameter array (planted: the stick
  velocity scaled by 10 on its way into the kernel, ``model.py``);
* a sheave pushed past its travel stop is pushed back (planted: the stop force's sign
  flipped, ``kernel``);
* right after wrapping in pressure mode, the pins' axial force on each pulley equals its
  clamp force ``p A`` (planted: the sign of the initial sheave pre-travel flipped,
  ``initial.py``);
* the free-span tension is the chord component of the joint force, and its difference
  between the spans carries the pulley's chain torque (planted: the tension from the
  wrong projection of the joint force, ``kernel``).
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from cvt_sim.initial import wrapped_state
from cvt_sim.kernel import layout as L
from cvt_sim.model import ChainModel, ChainState, Inputs
from cvt_sim.params import load_config
from cvt_sim.simulate import Simulator, span_tensions

CONFIGS = ("physical_involute", "physical_pinned", "thesis_involute", "thesis_pinned")


# ============================================================================
# every configuration value reaches the kernel's parameter array
# ============================================================================
def _expected_parameters(cfg) -> dict[str, float]:
    """The kernel parameter each configuration value must arrive at, by ``kernel.layout`` name (SI).

    Written from the configuration's meaning (model-spec §8 and the dataclass docs), not copied
    from ``ChainModel.from_config``.
    """
    c, pu, k, f, s, d, h = cfg.chain, cfg.pulleys, cfg.contact, cfg.friction, cfg.sheaves, cfg.drive, cfg.hydraulics
    return {
        "P_M": c.mass_kg, "P_I": c.inertia_kgm2,
        "P_AX": c.rear_contact_m[0], "P_AY": c.rear_contact_m[1],
        "P_BX": c.front_contact_m[0], "P_BY": c.front_contact_m[1],
        "P_CX": c.pulley_contact_m[0], "P_CY": c.pulley_contact_m[1],
        "P_RB": c.base_radius_m, "P_K": c.joint_stiffness_N_per_m, "P_C": c.joint_damping_Ns_per_m,
        "P_CD": pu.centre_distance_m, "P_BETA": pu.half_angle_rad, "P_W": pu.pin_half_length_m,
        "P_Z0REF": pu.z0_ref_m, "P_JP": pu.inertia_kgm2, "P_BP": pu.bearing_damping_Nms_per_rad,
        "P_KLIN": k.linear_stiffness_N_per_m, "P_KH": k.hertz_stiffness_N_per_m15,
        "P_KPIN": k.pin_modulus_Pa * k.pin_area_m2 / k.pin_length_m, "P_CN": k.damping_Ns_per_m,
        "P_MUS": f.mu_static, "P_MUD": f.mu_dynamic, "P_DV": f.stick_velocity_m_per_s,
        "P_TAUS": f.stick_time_constant_s, "P_KT": f.tangential_stiffness_N_per_m,
        "P_CT": f.tangential_damping_Ns_per_m,
        "P_MS": s.mass_kg, "P_CS": s.damping_Ns_per_m, "P_ZMIN": s.travel_min_m, "P_ZMAX": s.travel_max_m,
        "P_KSTOP": s.stop_stiffness_N_per_m, "P_AP": s.piston_area_primary_m2, "P_AS": s.piston_area_secondary_m2,
        "P_KW": d.speed_gain_Nms_per_rad, "P_KI": d.speed_integral_gain_Nm_per_rad,
        "P_FV": h.valve_bandwidth_Hz, "P_CDV": h.discharge_coefficient, "P_AV": h.valve_area_m2,
        "P_RHO": h.oil_density_kg_per_m3, "P_BULK": h.bulk_modulus_Pa, "P_V0": h.dead_volume_m3,
        "P_PS": h.supply_pressure_Pa, "P_QMAX": h.max_flow_m3_per_s, "P_DPLAM": h.laminar_pressure_Pa,
    }


# configuration fields that are not kernel parameters, and where they go instead
NOT_KERNEL_PARAMETERS = {
    "chain.n_elements": "array sizes", "chain.pitch_m": "checked against |B_b - A_b| and the wrap",
    "contact.law": "ip[I_CONTACT]", "friction.law": "ip[I_FRICTION]", "sheaves.mode": "ip[I_SHEAVE]",
    "hydraulics.mode": "ip[I_HYD]",
    "contact.pin_modulus_Pa": "P_KPIN = E A / L", "contact.pin_area_m2": "P_KPIN",
    "contact.pin_length_m": "P_KPIN",
    "drive.primary_mode": "inputs", "drive.secondary_mode": "inputs", "drive.primary_torque_Nm": "inputs",
    "drive.load_torque_Nm": "inputs", "drive.primary_speed_rad_per_s": "inputs",
    "drive.secondary_speed_rad_per_s": "inputs", "drive.primary_pressure_Pa": "inputs",
    "drive.secondary_pressure_Pa": "inputs",
}
NOT_KERNEL_SECTIONS = ("initial", "integrator")      # the initial state and the stepping, not the model


@pytest.mark.parametrize("name", CONFIGS)
def test_every_configuration_value_reaches_the_kernel_parameter_array(name):
    """Each P_* slot holds its configuration value exactly, and every configuration field is accounted for."""
    cfg = load_config(name)
    model = ChainModel.from_config(cfg)
    want = _expected_parameters(cfg)
    slots = {n: getattr(L, n) for n in dir(L) if n.startswith("P_") and isinstance(getattr(L, n), int)}
    assert set(want) == set(slots), f"parameters without a configuration source: {sorted(set(slots) - set(want))}"
    wrong = {n: (float(model.p[slots[n]]), v) for n, v in want.items() if model.p[slots[n]] != v}
    assert not wrong, f"kernel parameter != configuration value (kernel, config): {wrong}"
    # every configuration field either feeds a P_* slot (its value is found there) or is listed
    values = {float(v) for v in want.values()}
    for sec in dataclasses.fields(cfg):
        section = getattr(cfg, sec.name)
        if not dataclasses.is_dataclass(section) or sec.name in NOT_KERNEL_SECTIONS:
            continue
        for fld in dataclasses.fields(section):
            key = f"{sec.name}.{fld.name}"
            v = getattr(section, fld.name)
            if key in NOT_KERNEL_PARAMETERS:
                continue
            vals = v if isinstance(v, tuple) else (v,)
            assert all(float(x) in values for x in vals), f"{key} = {v!r} reaches no kernel parameter"


def test_a_changed_configuration_value_changes_the_kernel_parameter():
    """An override of each kernel-facing value moves exactly its slot (no value is hard-coded or swapped)."""
    base_cfg = load_config("physical_involute")
    base = ChainModel.from_config(base_cfg).p
    for key, slot in (("friction.stick_velocity_m_per_s", L.P_DV), ("friction.tangential_stiffness_N_per_m", L.P_KT),
                      ("friction.mu_dynamic", L.P_MUD), ("sheaves.stop_stiffness_N_per_m", L.P_KSTOP),
                      ("sheaves.piston_area_primary_m2", L.P_AP), ("contact.damping_Ns_per_m", L.P_CN),
                      ("chain.joint_damping_Ns_per_m", L.P_C), ("pulleys.bearing_damping_Nms_per_rad", L.P_BP),
                      ("hydraulics.max_flow_m3_per_s", L.P_QMAX), ("hydraulics.valve_bandwidth_Hz", L.P_FV)):
        section, _, fld = key.partition(".")
        v = getattr(getattr(base_cfg, section), fld)
        p = ChainModel.from_config(base_cfg.with_overrides({key: 0.5 * v})).p
        moved = np.nonzero(p != base)[0]
        assert list(moved) == [slot], f"{key}: moved slots {list(moved)}, expected [{slot}]"
        assert p[slot] == 0.5 * v


# ============================================================================
# a sheave pushed past its travel stop is pushed back
# ============================================================================
STOP_OVERSHOOT_M = 1e-3       # 1 mm past the stop: 100 kN of stop force at 1e8 N/m
STOP_RUN_S = 0.02             # 20 ms: ~26 periods of the 1.3 kHz stop mode, ~40 sheave time constants m/c


def _lone_sheave_sim(travel: float):
    """One held element, no contact: the movable sheaves alone under zero pressure, pressure mode; the ideal
    source (a valve's closed oil column would hold the sheave by itself: the stop is tested alone)."""
    cfg = load_config("physical_involute")
    model = ChainModel.from_config(cfg).fixture(n=1, free=np.array([0]), contact=False, kinematic_pulleys=True,
                                                sheave_mode=L.SHEAVE_PRESSURE, hydraulics=L.HYD_IDEAL)
    st = ChainState(1)
    st.set_poses(np.array([[0.0, 0.2, 0.0]]))
    o = L.state_offsets(1)
    st.y[o["sheave"]] = travel
    st.y[o["sheave"] + 1] = travel
    u = Inputs()
    return Simulator(model, st, u, "rk4", 1e-5), model, o


@pytest.mark.parametrize("side", ["max", "min"])
def test_a_sheave_pushed_past_its_stop_is_pushed_back(side):
    """Past a stop the stop spring accelerates the sheave back at k_stop d / m_s, and it ends inside the travel."""
    cfg = load_config("physical_involute")
    s = cfg.sheaves
    z = s.travel_max_m + STOP_OVERSHOOT_M if side == "max" else s.travel_min_m - STOP_OVERSHOOT_M
    sim, model, o = _lone_sheave_sim(z)
    from cvt_sim.kernel.assembly import deriv
    dy = np.zeros(model.state_size)
    el, gl, ws = np.zeros((1, L.NEL)), np.zeros(L.NG), np.zeros((1, L.NWS))
    deriv(model.p, model.ip, model.free, model.ext, sim.state.y.copy(), sim.state.mode.copy(), sim.inputs.u,
          False, dy, el, gl, ws)
    back = -1.0 if side == "max" else 1.0
    want = back * s.stop_stiffness_N_per_m * STOP_OVERSHOOT_M / s.mass_kg
    for k in range(2):
        assert dy[o["sheave_rate"] + k] == pytest.approx(want, rel=1e-9), (
            f"sheave {k} {STOP_OVERSHOOT_M * 1e3:g} mm past travel_{side}: acceleration "
            f"{dy[o['sheave_rate'] + k]:.6g} m/s^2, the stop spring gives {want:.6g}")
    sim.advance_time(STOP_RUN_S)
    zt = sim.state.sheave_travel_m
    assert np.all((zt >= s.travel_min_m) & (zt <= s.travel_max_m)), (
        f"after {STOP_RUN_S * 1e3:g} ms the sheaves are at {zt * 1e3} mm, outside "
        f"[{s.travel_min_m * 1e3:g}, {s.travel_max_m * 1e3:g}] mm")


# ============================================================================
# right after wrapping in pressure mode, the pins carry the clamp force
# ============================================================================
# The pre-travel is the root of sum(F_n cos b) = p A (1 pm travel tolerance: ~1e-7 of the force at
# the working contact stiffness).  The former per-pin share at the median radius was 9-335 % off
# at ratios 0.5-2; a pre-travel with the wrong sign leaves the pins unloaded or at the stop's load.
WRAP_CLAMP_REL_TOL = 1e-6


@pytest.mark.parametrize("name", ["physical_involute", "physical_pinned"])
@pytest.mark.parametrize("ratio", [0.5, 1.0, 2.0])
def test_right_after_wrapping_the_pins_axial_force_matches_the_clamp_force(name, ratio):
    """Sum over each pulley's pins of the face's axial normal force F_n cos(beta) = p A, before any settling."""
    cfg = load_config(name, {"initial.ratio": ratio})
    model = ChainModel.from_config(cfg)
    st = wrapped_state(model)
    sim = Simulator(model, st, Inputs.from_config(cfg), "semi_implicit", 1e-6)      # outputs at the wrap, no step
    out = sim.outputs()
    for k, (area, press) in enumerate(((cfg.sheaves.piston_area_primary_m2, cfg.drive.primary_pressure_Pa),
                                       (cfg.sheaves.piston_area_secondary_m2, cfg.drive.secondary_pressure_Pa))):
        pulley = out.pulley == k + 1
        axial = float(np.sum(out.normal_force_N[pulley])) / 2.0 * math.cos(cfg.pulleys.half_angle_rad)
        assert axial == pytest.approx(area * press, rel=WRAP_CLAMP_REL_TOL), (
            f"{name} at ratio {ratio}, pulley {k}: pins push the sheave with {axial:.5g} N right after wrapping, "
            f"the clamp force p A is {area * press:.5g} N (sheave pre-travel {st.sheave_travel_m[k] * 1e3:.4f} mm)")


# ============================================================================
# free-span tension: chord component of the joint force, and the pulley's torque balance
# ============================================================================
SPAN_CHORD_REL_TOL = 1e-12    # the definition (model-spec §9), to round-off
SPAN_STRAIGHT_MIN = 0.999     # free span: the joint force is along the chord to 0.1 % (measured > 0.9999)
# (T_tight - T_slack) r_span = chain torque on the secondary: mean over 40 records in 20 ms; the
# polygonal ripple of the single records is ~10 %, the arc's inertia under steady circulation is
# nil on average; measured agreement 0.3-2 %
SPAN_TORQUE_REL_TOL = 0.05
SPAN_RECORDS, SPAN_RECORD_EVERY_S = 40, 5e-4


def _span_line_distance(model, y, mask, centre_x):
    """Distance from a pulley axis to the straight line through the joints of one free span (mean)."""
    n = model.n
    x, yy = y[:n], y[n:2 * n]
    jx = 0.5 * (x + np.roll(x, -1))
    jy = 0.5 * (yy + np.roll(yy, -1))
    px, py = jx[mask], jy[mask]
    a = np.polyfit(px, py, 1)          # y = a0 x + a1
    return abs(a[0] * centre_x - 0.0 + a[1]) / math.hypot(a[0], 1.0)


def test_free_span_tension_is_the_chord_component_of_the_joint_force(settled_physical):
    """tension = F_joint . (r_{i+1} - r_i) / |r_{i+1} - r_i| (model-spec §9); in a free span that is |F_joint|."""
    cfg, st = settled_physical
    sim = Simulator.from_config(cfg, settled=st)
    sim.advance(20)
    out = sim.outputs()
    y = sim.state.y
    n = sim.model.n
    d = np.stack([np.roll(y[:n], -1) - y[:n], np.roll(y[n:2 * n], -1) - y[n:2 * n]], axis=1)
    chord = np.einsum("ij,ij->i", out.joint_force_N, d) / np.linalg.norm(d, axis=1)
    np.testing.assert_allclose(out.tension_N, chord, rtol=SPAN_CHORD_REL_TOL, atol=1e-9)
    inc = out.pulley > 0
    span = ~inc & ~np.roll(inc, -1)
    assert span.sum() >= 20
    mag = np.linalg.norm(out.joint_force_N, axis=1)
    assert np.all(out.tension_N[span] >= SPAN_STRAIGHT_MIN * mag[span]), "free-span joint force off the chord"


def test_free_span_tensions_carry_the_secondary_chain_torque(settled_physical):
    """Static balance of the secondary's arc: (T_lower - T_upper) r_span = chain torque on the secondary (drive-positive)."""
    cfg, st = settled_physical
    sim = Simulator.from_config(cfg, settled=st)
    half = 0.5 * cfg.pulleys.centre_distance_m
    n = sim.model.n
    every = max(1, int(round(SPAN_RECORD_EVERY_S / sim.dt)))
    lhs, rhs = [], []
    for _ in range(SPAN_RECORDS):
        sim.advance(every)
        el = sim.element_table
        t_up, t_lo = span_tensions(sim.model, sim.state, el)
        inc = el[:, L.E_INC] > 0
        span = ~inc & ~np.roll(inc, -1)
        yj = 0.5 * (sim.state.y[n:2 * n] + np.roll(sim.state.y[n:2 * n], -1))
        r_up = _span_line_distance(sim.model, sim.state.y, span & (yj > 0), half)
        r_lo = _span_line_distance(sim.model, sim.state.y, span & (yj < 0), half)
        lhs.append(t_lo * r_lo - t_up * r_up)
        rhs.append(sim.outputs().chain_torque_Nm[1])
    lhs, rhs = float(np.mean(lhs)), float(np.mean(rhs))
    assert abs(rhs) > 5.0, "the settled set should carry its load torque"
    assert lhs == pytest.approx(rhs, rel=SPAN_TORQUE_REL_TOL), (
        f"span tensions give a moment {lhs:.5g} N m about the secondary axis; its chain torque is {rhs:.5g} N m")
