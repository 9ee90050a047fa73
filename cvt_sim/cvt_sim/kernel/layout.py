"""Index layout of the packed arrays shared by the compiled kernel and Python.

The kernel sees a model as a few flat arrays (numba-friendly, no objects):

* ``p``  float64[NP]   physical parameters (``P_*`` indices below), SI units;
* ``ip`` int64[NI]     laws and switches (``I_*``);
* ``free`` int64[N]    1 = element integrates, 0 = element is held fixed (validation cases);
* ``ext`` float64[N,3] constant external force/moment per element (gravity in V5/V6), z-up.

The state is one float64 vector ``y`` plus an int64 ``mode[N]`` (friction mode per
contact) -- see ``model.ChainState``.  Its layout is defined here and nowhere else:
six per-element blocks of ``N`` (``B_*``: element ``i``'s value of block ``b`` at
``b * N + i``), the global block at ``6 N`` (``S_*`` offsets within it), the friction
anchors (2 per element) and the energy accumulators; the compiled code takes its
offsets from the ``o_*`` helpers, Python from :func:`state_offsets`.
Inputs ``u`` float64[NU] may change between any two steps.
"""
from __future__ import annotations

from numba import njit

# ---- float parameters -------------------------------------------------------
(P_M, P_I, P_AX, P_AY, P_BX, P_BY, P_CX, P_CY, P_RB, P_K, P_C,
 P_CD, P_BETA, P_W, P_Z0REF, P_JP, P_BP,
 P_KLIN, P_KH, P_KPIN, P_CN,
 P_MUS, P_MUD, P_DV, P_TAUS, P_KT, P_CT,
 P_MS, P_CS, P_ZMIN, P_ZMAX, P_KSTOP, P_AP, P_AS,
 P_KW, P_KI,
 P_FV, P_CDV, P_AV, P_RHO, P_BULK, P_V0, P_PS, P_QMAX, P_DPLAM, NP) = range(46)
# P_FV .. P_DPLAM: the clamp actuators' valve and cylinder (model-spec §11; hydraulics.* of the configuration)

# ---- integer switches -------------------------------------------------------
I_CONTACT, I_FRICTION, I_SHEAVE, I_OPEN, I_CONTACT_ON, I_PULLEY_KINEMATIC, I_SHEAVE_HOLD, I_HYD, NI = range(9)
# I_SHEAVE_HOLD (pressure mode): bit 0 holds the primary sheave at its travel, bit 1 the secondary

CONTACT_LINEAR, CONTACT_HERTZ, CONTACT_HERTZ_SERIES = 0, 1, 2
FRICTION_COULOMB, FRICTION_KARNOPP, FRICTION_LEINE, FRICTION_ELASTOPLASTIC = 0, 1, 2, 3
SHEAVE_FIXED, SHEAVE_PRESSURE = 0, 1

CONTACT_CODES = {"linear": CONTACT_LINEAR, "hertz": CONTACT_HERTZ, "hertz_series": CONTACT_HERTZ_SERIES}
FRICTION_CODES = {"coulomb": FRICTION_COULOMB, "karnopp": FRICTION_KARNOPP, "leine": FRICTION_LEINE,
                  "elastoplastic": FRICTION_ELASTOPLASTIC}
SHEAVE_CODES = {"fixed": SHEAVE_FIXED, "pressure": SHEAVE_PRESSURE}
HYD_IDEAL, HYD_VALVE = 0, 1         # clamp actuation: ideal pressure source | valve + cylinder (model-spec §11)
HYD_CODES = {"ideal": HYD_IDEAL, "valve": HYD_VALVE}

# friction / contact mode per element (also the published "stick" field)
MODE_FREE, MODE_SLIP, MODE_STICK, MODE_TRANSITION = 0, 1, 2, 3

# ---- kernel workspace ``ws`` float64[N, NWS], one row per element (written by the force stages) --------
# cos/sin of the element angle; force accumulators (x, y, moment z); lever arms of the element's front
# joint ``R_i b`` and ``R_{i+1} a`` (read by the linearly implicit step); for the stick laws the pin point's
# relative acceleration under the non-friction forces (circumferential, generatrix) and its effective
# inverse mass ``G`` (g11, g12, g22)
(W_COS, W_SIN, W_FX, W_FY, W_TZ, W_BWX, W_BWY, W_AWX, W_AWY, W_AC, W_AG, W_G11, W_G12, W_G22,
 NWS) = range(15)

# ---- state vector ``y`` ---------------------------------------------------------------------------------
B_X, B_Y, B_TH, B_VX, B_VY, B_OM, NB = range(7)     # per-element blocks (offset b * N)
# global block at 6 N: two of each (primary, secondary)
S_PULLEY_ANGLE, S_PULLEY_RATE, S_SHEAVE, S_SHEAVE_RATE, S_PI_INT, NS = 0, 2, 4, 6, 8, 10
NANCHOR = 2     # friction anchor (spring extension) per element: circumferential, generatrix

# ---- inputs -----------------------------------------------------------------
(U_T_IN, U_T_LOAD, U_P_PRIMARY, U_P_SECONDARY, U_W_PRIMARY, U_W_SECONDARY,
 U_MODE_PRIMARY, U_MODE_SECONDARY, NU) = range(9)
DRIVE_TORQUE, DRIVE_SPEED = 0, 1

# ---- per-element outputs (aux "el" array, shape (N, NEL)) ------------------
(E_TENSION, E_JFX, E_JFY, E_FN, E_FCIRC, E_FRAD, E_SLIP, E_STICK, E_PULLEY,
 E_UC, E_UG, E_FTC, E_FTG, E_ETX, E_ETY, E_LX, E_LY, E_RHO, E_DELTA, E_INC,
 NEL) = range(21)

# ---- global outputs (aux "gl" array) ---------------------------------------
(G_TQ_CHAIN_P, G_TQ_CHAIN_S, G_TQ_APPLIED_P, G_TQ_APPLIED_S, G_CLAMP_P, G_CLAMP_S,
 G_P_IN, G_P_OUT, G_P_PRESSURE, G_P_FRICTION, G_P_DAMP_JOINT, G_P_DAMP_CONTACT,
 G_P_BEARING, G_P_SHEAVE, G_E_KIN, G_E_POT, G_N_CONTACT_P, G_N_CONTACT_S,
 G_V_CHAIN, G_VGRADV, G_P_STICK, G_Q_P, G_Q_S, G_PC_P, G_PC_S, NG) = range(26)
# G_Q_P / G_Q_S: oil flow into each clamp cylinder [m^3/s] (valve mode; 0 with the ideal source);
# G_PC_P / G_PC_S: the pressure acting on each piston [Pa] (the cylinder's; the command with the ideal source)

# energy accumulators integrated as part of the state (same order as the powers)
# (E_friction is all friction work, E_stick the part of it done at stuck contacts: stick-spring
# storage and tangential damping for elastoplastic, the stick force's work for leine/karnopp)
ACC_NAMES = ("E_in", "E_out", "E_pressure", "E_friction", "E_damp_joint", "E_damp_contact",
             "E_bearing", "E_sheave", "E_stick")
NACC = len(ACC_NAMES)
# clamp hydraulics (valve mode), after the accumulators: valve pressure primary, secondary, then cylinder
# pressure primary, secondary [Pa] (held at the command in the ideal mode)
H_VALVE, H_CYL, NHYD = 0, 2, 4


@njit(cache=True, inline="always")
def o_glob(n):
    """Offset of the global block (pulleys, sheaves, speed-loop integrals) in ``y``."""
    return NB * n


@njit(cache=True, inline="always")
def o_anchor(n):
    """Offset of the friction anchors: element ``i``'s at ``o_anchor(n) + 2 i`` (+1 generatrix)."""
    return NB * n + NS


@njit(cache=True, inline="always")
def o_acc(n):
    """Offset of the energy accumulators (``ACC_NAMES`` order)."""
    return NB * n + NS + NANCHOR * n


@njit(cache=True, inline="always")
def o_hyd(n):
    """Offset of the clamp hydraulics: valve pressures at ``o_hyd + H_VALVE + k``, cylinder at ``+ H_CYL + k``."""
    return NB * n + NS + NANCHOR * n + NACC


def state_offsets(n: int) -> dict[str, int]:
    """Offsets of each block in the state vector ``y`` for ``n`` elements."""
    o = {"x": B_X * n, "y": B_Y * n, "th": B_TH * n, "vx": B_VX * n, "vy": B_VY * n, "om": B_OM * n}
    b = NB * n
    o.update(pulley_angle=b + S_PULLEY_ANGLE, pulley_rate=b + S_PULLEY_RATE, sheave=b + S_SHEAVE,
             sheave_rate=b + S_SHEAVE_RATE, pi_int=b + S_PI_INT, anchor=b + NS, acc=b + NS + NANCHOR * n)
    o["hyd"] = o["acc"] + NACC
    o["size"] = o["hyd"] + NHYD
    return o


def state_size(n: int) -> int:
    return (NB + NANCHOR) * n + NS + NACC + NHYD
