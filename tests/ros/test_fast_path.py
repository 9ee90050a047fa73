"""sim_node's message fast path (compiled records -> pre-serialized bytes) equals the plain converters fed
from ``Simulator.outputs()``, byte for byte (no DDS needed)."""
from __future__ import annotations

import numpy as np
import pytest

from rosutil import require_ros  # noqa: E402

require_ros()

from cvt_msgs_py import convert as C  # noqa: E402

from cvt_sim.model import ChainModel, Inputs  # noqa: E402
from cvt_sim.ros.messages import OutputMessages  # noqa: E402
from cvt_sim.simulate import Simulator  # noqa: E402

pytestmark = pytest.mark.ros

FRAME = "cvt"


def status_values(o, inputs) -> dict[str, float]:
    """The status record from ``Simulator.outputs()``, written out independently of the node's gather
    (the contract's fields: the test's own reading of STATUS_UNITS)."""
    pw = o.power_W
    p_in, p_out = pw["in"], pw["out"]
    return {
        "ratio_speed": o.ratio_speed, "ratio_geometric": o.ratio_geometric,
        "running_radius_primary_m": o.running_radius_m[0], "running_radius_secondary_m": o.running_radius_m[1],
        "contact_radius_primary_m": o.contact_radius_m[0], "contact_radius_secondary_m": o.contact_radius_m[1],
        "clamp_force_primary_N": o.clamp_force_N[0], "clamp_force_secondary_N": o.clamp_force_N[1],
        "sheave_travel_primary_m": o.sheave_travel_m[0], "sheave_travel_secondary_m": o.sheave_travel_m[1],
        "chain_speed_m_per_s": o.chain_speed_m_per_s,
        "chain_slip_m_per_s": float(np.mean(o.slip_m_per_s[o.pulley > 0])) if np.any(o.pulley > 0) else 0.0,
        "pulley_speed_primary_rad_per_s": o.pulley_speed_rad_per_s[0],
        "pulley_speed_secondary_rad_per_s": o.pulley_speed_rad_per_s[1],
        "chain_torque_primary_Nm": o.chain_torque_Nm[0], "chain_torque_secondary_Nm": o.chain_torque_Nm[1],
        "applied_torque_primary_Nm": o.applied_torque_Nm[0], "applied_torque_secondary_Nm": o.applied_torque_Nm[1],
        "primary_pressure_Pa": inputs.primary_pressure_Pa, "secondary_pressure_Pa": inputs.secondary_pressure_Pa,
        "power_in_W": p_in, "power_out_W": p_out, "power_loss_W": p_in - p_out,
        "power_friction_W": pw["friction"],
        "power_damping_W": pw["damp_joint"] + pw["damp_contact"] + pw["bearing"] + pw["sheave"],
        "power_pressure_W": pw["pressure"],
        "efficiency_instant": p_out / p_in if p_in > 0 else 0.0, "efficiency": o.efficiency,
        "pins_in_contact": float(np.count_nonzero(o.pulley > 0)),
        "pins_stick": float(np.count_nonzero(o.stick == 2)), "pins_slip": float(np.count_nonzero(o.stick == 1)),
    }


def _reference(sim: Simulator, m: OutputMessages) -> dict[str, bytes]:
    """Every output message as the node built it before the fast path: the same pre-serialized templates
    (whose bytes deserialize to the plain converters' messages, test_msgs) fed from ``outputs()``.

    The very same template instances as the fast path's: CDR padding bytes are not initialised by the
    serializer, so two templates of one message may differ there."""
    o = sim.outputs()
    n = sim.model.n
    el = C.ChainElements.empty(n, o.t)
    pts = el.points
    pts["x"], pts["y"], pts["theta"] = o.poses[:, 0], o.poses[:, 1], o.poses[:, 2]
    pts["vx"], pts["vy"], pts["omega"] = o.velocities[:, 0], o.velocities[:, 1], o.velocities[:, 2]
    pts["tension"], pts["fn"], pts["f_circ"] = o.tension_N, o.normal_force_N, o.friction_circ_N
    pts["f_radial"], pts["slip"] = o.force_radial_N, o.slip_m_per_s
    pts["stick"], pts["pulley"] = o.stick, o.pulley
    return {
        "joint_states": m.ser_joints.to_bytes(
            C.PulleyStates(o.t, o.pulley_angle_rad, o.pulley_speed_rad_per_s, o.chain_torque_Nm)),
        "ratio": m.ser_ratio.to_bytes(o.ratio_geometric),
        "status": _status_bytes(m, o, sim.inputs),
        "elements": m.ser_elements.to_bytes(el),
        "poses": m.ser_poses.to_bytes(o.poses, o.t),
    }


def _status_bytes(m: OutputMessages, o, inputs) -> bytes:
    """The contract's fields from ``outputs()``; any further field the node carries straight from the core's
    scalar record (cvt_sim.ros.plant.records.status_fields: new core fields flow through)."""
    from cvt_sim.ros.plant.records import RENAMED
    from cvt_sim.simulate import SCALAR_RECORD_INDEX
    vals = status_values(o, inputs)
    rec = m.sim.scalar_record()
    for name in m.ser_status.names:
        if name not in vals:
            vals[name] = float(rec[SCALAR_RECORD_INDEX[RENAMED.get(name, name)]])
    return m.ser_status.to_bytes(o.t, vals)


def test_status_carries_the_contract_fields_first_and_every_further_core_field():
    from cvt_sim.ros.messages import status_field_names
    from cvt_sim.ros.plant.records import EXCLUDED, RENAMED
    from cvt_sim.simulate import SCALAR_RECORD_FIELDS
    names = status_field_names()
    assert names[:len(C.STATUS_FIELDS)] == C.STATUS_FIELDS
    carried = {RENAMED.get(n, n) for n in names}
    for f in SCALAR_RECORD_FIELDS:
        assert f in carried or f in EXCLUDED or f.endswith("_J"), f


def _fast(m: OutputMessages) -> dict[str, bytes]:
    assert m.refresh()
    m.refresh_elements()
    return {"joint_states": m.joint_states(), "ratio": m.ratio_bytes(), "status": m.status(),
            "elements": m.elements(), "poses": m.poses()}


def test_fast_path_bytes_equal_the_plain_converters(settled_physical):
    cfg, st = settled_physical
    sim = Simulator(ChainModel.from_config(cfg), st.copy(), Inputs.from_config(cfg), "semi_implicit", 2.5e-6)
    m = OutputMessages(sim, FRAME)
    checked = 0
    for k in range(4):           # the settled state (efficiency NaN -> 0 on the wire), then under load
        if k == 1:
            sim.inputs.primary_torque_Nm, sim.inputs.load_torque_Nm = 20.0, 20.0
        sim.advance(100)
        ref, fast = _reference(sim, m), _fast(m)
        for name in ref:
            assert fast[name] == ref[name], name
            checked += 1
    assert checked == 20


def test_fast_path_refuses_a_non_finite_state(settled_physical):
    cfg, st = settled_physical
    sim = Simulator(ChainModel.from_config(cfg), st.copy(), Inputs.from_config(cfg), "semi_implicit", 2.5e-6)
    m = OutputMessages(sim, FRAME)
    assert m.refresh()
    sim.state.y[0] = np.nan
    assert not m.refresh()
