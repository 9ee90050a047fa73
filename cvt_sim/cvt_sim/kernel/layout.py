"""Index layout of the packed arrays shared by the compiled kernel and Python.

The kernel sees a model as a few flat arrays (numba-friendly, no objects):

* ``p``  float64[NP]   physical parameters (``P_*`` indices below), SI units;
* ``ip`` int64[NI]     laws and switches (``I_*``);
* ``free`` int64[N]    1 = element integrates, 0 = element is held fixed (validation cases);
* ``ext`` float64[N,3] constant external force/moment per element (gravity in V5/V6), z-up.

The state is one float64 vector ``y`` (offsets from :func:`state_offsets`) plus
an int64 ``mode[N]`` (friction mode per contact) -- see ``model.ChainState``.
Inputs ``u`` float64[NU] may change between any two steps.
"""
from __future__ import annotations

# ---- float parameters -------------------------------------------------------
(P_M, P_I, P_AX, P_AY, P_BX, P_BY, P_CX, P_CY, P_RB, P_K, P_C,
 P_CD, P_BETA, P_W, P_Z0REF, P_JP, P_BP,
 P_KLIN, P_KH, P_KPIN, P_CN,
 P_MUS, P_MUD, P_DV, P_TAUS, P_KT, P_CT,
 P_MS, P_CS, P_ZMIN, P_ZMAX, P_KSTOP, P_AP, P_AS,
 P_KW, P_KI, NP) = range(37)

# ---- integer switches -------------------------------------------------------
I_CONTACT, I_FRICTION, I_SHEAVE, I_OPEN, I_CONTACT_ON, I_PULLEY_KINEMATIC, I_SHEAVE_HOLD, NI = range(8)
# I_SHEAVE_HOLD (pressure mode): bit 0 holds the primary sheave at its travel, bit 1 the secondary

CONTACT_LINEAR, CONTACT_HERTZ, CONTACT_HERTZ_SERIES = 0, 1, 2
FRICTION_COULOMB, FRICTION_KARNOPP, FRICTION_LEINE, FRICTION_ELASTOPLASTIC = 0, 1, 2, 3
SHEAVE_FIXED, SHEAVE_PRESSURE = 0, 1

CONTACT_CODES = {"linear": CONTACT_LINEAR, "hertz": CONTACT_HERTZ, "hertz_series": CONTACT_HERTZ_SERIES}
FRICTION_CODES = {"coulomb": FRICTION_COULOMB, "karnopp": FRICTION_KARNOPP, "leine": FRICTION_LEINE,
                  "elastoplastic": FRICTION_ELASTOPLASTIC}
SHEAVE_CODES = {"fixed": SHEAVE_FIXED, "pressure": SHEAVE_PRESSURE}

# friction / contact mode per element (also the published "stick" field)
MODE_FREE, MODE_SLIP, MODE_STICK, MODE_TRANSITION = 0, 1, 2, 3

NWS = 14     # columns of the kernel workspace ``ws`` (see assembly.deriv)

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
 G_V_CHAIN, G_VGRADV, G_P_STICK, NG) = range(22)

# energy accumulators integrated as part of the state (same order as the powers)
# (E_friction is all friction work, E_stick the part of it done at stuck contacts: stick-spring
# storage and tangential damping for elastoplastic, the stick force's work for leine/karnopp)
ACC_NAMES = ("E_in", "E_out", "E_pressure", "E_friction", "E_damp_joint", "E_damp_contact",
             "E_bearing", "E_sheave", "E_stick")
NACC = len(ACC_NAMES)


def state_offsets(n: int) -> dict[str, int]:
    """Offsets of each block in the state vector ``y`` for ``n`` elements."""
    o = {"x": 0, "y": n, "th": 2 * n, "vx": 3 * n, "vy": 4 * n, "om": 5 * n}
    b = 6 * n
    o.update(pulley_angle=b, pulley_rate=b + 2, sheave=b + 4, sheave_rate=b + 6, pi_int=b + 8,
             anchor=b + 10, acc=b + 10 + 2 * n)
    o["size"] = o["acc"] + NACC
    return o


def state_size(n: int) -> int:
    return 8 * n + 10 + NACC
