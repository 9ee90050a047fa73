"""Stick force of the ``leine`` / ``karnopp`` laws in the rotating contact frame (issue: stick-force bug).

A pin stuck on a pulley that turns at the thesis speed and radius must keep zero slip: the
applied-force estimate has to include the frame's centripetal and Coriolis terms (and, with
several pins on one free pulley, the chain torque of the other pins in the pulley's
acceleration).  Without them a stuck pin creeps outward at ~4.5 mm/s (leine) or leaves the
stick band within a few ms (karnopp).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from cvt_sim.kernel import layout as L
from cvt_sim.model import ChainModel, ChainState, Inputs
from cvt_sim.params import load_config
from cvt_sim.simulate import Simulator

OMEGA = 39.4              # rad/s, thesis primary speed (Table 5)
RHO = 59.4e-3             # m, thesis pin radius at 1:1
NORMAL_LOAD_N = 1000.0    # total normal force: a working load, well above the 187 N self-locking needs here
DURATION_S = 5e-3         # 0.2 rad of pulley rotation, > 100 stick time constants
DT_S = 1e-6
# The buggy estimate gives 4.5 mm/s (leine: tau_s * v^2/rho) or leaves the band (karnopp). With the
# frame terms the slip is integration error only: RK4 at 1 us keeps it below 1e-6 m/s; 1e-5 m/s
# is 450x below the bug.
SLIP_TOL_M_PER_S = 1e-5
LAWS = {"leine": L.FRICTION_LEINE, "karnopp": L.FRICTION_KARNOPP}


def _fixture(law: int, angles: list[float], kinematic: bool, lever: bool):
    """Unjoined elements (K = C = 0) with their pins on the primary pulley at radius RHO, co-rotating."""
    cfg = load_config("thesis_involute")
    base = ChainModel.from_config(cfg)
    n = len(angles)
    beta = float(base.p[L.P_BETA])
    k_lin = float(base.p[L.P_KLIN])
    delta = 0.5 * NORMAL_LOAD_N / k_lin            # per face
    z0ref = float(base.p[L.P_W]) - RHO * math.tan(beta) - delta / math.cos(beta)
    over = dict(K=0.0, C=0.0, Z0REF=z0ref, CN=0.0)
    if not lever:
        over.update(CX=0.0, CY=0.0)
    m = base.fixture(n=n, open_chain=True, kinematic_pulleys=kinematic, friction_law=law,
                     sheave_mode=L.SHEAVE_FIXED, **over)
    st = ChainState(n)
    cx, cy = float(m.p[L.P_CX]), float(m.p[L.P_CY])
    c = np.array([-0.5 * float(m.p[L.P_CD]), 0.0])
    om_z = -OMEGA                                   # drive clockwise
    poses = np.zeros((n, 3))
    vel = np.zeros((n, 3))
    for k, a in enumerate(angles):
        th = a - 0.5 * math.pi                     # element frame rotates with the pulley
        pin = c + RHO * np.array([math.cos(a), math.sin(a)])
        lever_w = np.array([math.cos(th) * cx - math.sin(th) * cy, math.sin(th) * cx + math.cos(th) * cy])
        cg = pin - lever_w
        r = cg - c
        poses[k] = (cg[0], cg[1], th)
        vel[k] = (-om_z * r[1], om_z * r[0], om_z)
    st.set_poses(poses, vel)
    o = m.offsets
    st.y[o["pulley_rate"]] = om_z
    st.y[o["pulley_rate"] + 1] = om_z
    inp = Inputs.from_config(cfg)
    inp.primary_mode = "torque"
    inp.secondary_mode = "torque"
    inp.primary_torque_Nm = 0.0
    inp.load_torque_Nm = 0.0
    return m, st, inp


def _max_slip(sim: Simulator, steps: int) -> tuple[float, float, bool]:
    worst_g = worst_c = 0.0
    stuck = True
    for _ in range(50):
        sim.advance(steps // 50)
        out = sim.outputs()
        el = sim.element_table
        worst_g = max(worst_g, float(np.max(np.abs(el[:, L.E_UG]))))
        worst_c = max(worst_c, float(np.max(np.abs(el[:, L.E_UC]))))
        stuck &= bool(np.all(out.stick == L.MODE_STICK) and np.all(out.pulley == 1))
    return worst_g, worst_c, stuck


@pytest.mark.parametrize("lever", [False, True], ids=["pin_at_cg", "pin_lever_A_bc"])
@pytest.mark.parametrize("law", list(LAWS))
def test_pin_stuck_on_a_rotating_pulley_keeps_zero_slip(law, lever):
    m, st, inp = _fixture(LAWS[law], [0.5 * math.pi], kinematic=True, lever=lever)
    sim = Simulator(m, st, inp, "rk4", DT_S)
    ug, uc, stuck = _max_slip(sim, int(DURATION_S / DT_S))
    assert stuck, "the pin left stick"
    assert ug < SLIP_TOL_M_PER_S, f"generatrix slip {ug:.3g} m/s"
    assert uc < SLIP_TOL_M_PER_S, f"circumferential slip {uc:.3g} m/s"


@pytest.mark.parametrize("law", list(LAWS))
def test_pins_stuck_on_a_free_pulley_share_its_acceleration(law):
    """Three stuck pins on a free pulley under an input torque: all accelerate with the pulley."""
    m, st, inp = _fixture(LAWS[law], [0.3 * math.pi, 0.5 * math.pi, 0.8 * math.pi], kinematic=False, lever=False)
    inp.primary_torque_Nm = 20.0      # drive-positive: speeds the pulley up (about 700 rad/s^2)
    sim = Simulator(m, st, inp, "rk4", DT_S)
    ug, uc, stuck = _max_slip(sim, int(DURATION_S / DT_S))
    assert stuck, "a pin left stick"
    assert uc < SLIP_TOL_M_PER_S, f"circumferential slip {uc:.3g} m/s"
    assert ug < SLIP_TOL_M_PER_S, f"generatrix slip {ug:.3g} m/s"
