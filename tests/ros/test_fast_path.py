"""sim_node's message fast path (compiled records -> pre-serialized bytes) equals the plain converters fed
from ``Simulator.outputs()``, byte for byte (no DDS needed)."""
from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("rclpy")

from cvt_msgs_py import convert as C  # noqa: E402

from cvt_sim.model import ChainModel, Inputs  # noqa: E402
from cvt_sim.ros.sim_node import OutputMessages, status_values  # noqa: E402
from cvt_sim.simulate import Simulator  # noqa: E402

pytestmark = pytest.mark.ros

FRAME = "cvt"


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
        "status": m.ser_status.to_bytes(o.t, status_values(o, sim.inputs)),
        "elements": m.ser_elements.to_bytes(el),
        "poses": m.ser_poses.to_bytes(o.poses, o.t),
    }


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
