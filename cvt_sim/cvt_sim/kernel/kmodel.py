"""The model struct the compiled stages read: :class:`KernelModel`, unpacked once per force evaluation.

``ChainModel`` packs its parameters into flat arrays (``p``, ``ip``, ``free``, ``ext``; indices in
``layout``).  :func:`unpack_model` turns them into one immutable record of named scalars (and the
two per-element arrays), together with the few derived constants every stage uses (the groove's
``sin/cos/tan beta``, ``kappa^(1/3)``), so that a stage reads ``mk.k_joint``, not ``p[P_K]``.  In compiled
code the record is a numba named tuple: inlined stages see plain registers, nothing is allocated.
"""
from __future__ import annotations

import math
from collections import namedtuple

import numpy as np
from numba import njit

from .util import FASTMATH

from .layout import (
    FRICTION_KARNOPP, FRICTION_LEINE, I_CONTACT, I_CONTACT_ON, I_FRICTION, I_OPEN, I_PULLEY_KINEMATIC,
    I_HYD, I_SHEAVE, I_SHEAVE_HOLD, P_AP, P_AV, P_BULK, P_CDV, P_DPLAM, P_FV, P_PS, P_QMAX, P_RHO, P_V0, P_AS, P_AX, P_AY, P_BETA, P_BP, P_BX, P_BY, P_C, P_CD, P_CN, P_CS, P_CT,
    P_CX, P_CY, P_DV, P_I, P_JP, P_K, P_KH, P_KI, P_KLIN, P_KPIN, P_KSTOP, P_KT, P_KW, P_M, P_MS, P_MUD,
    P_MUS, P_RB, P_TAUS, P_W, P_Z0REF, P_ZMAX, P_ZMIN, SHEAVE_PRESSURE,
)

KernelModel = namedtuple("KernelModel", (
    # sizes and switches
    "n", "n_joints", "contact_on", "law_contact", "law_friction", "need_g", "pressure_mode", "sheave_hold",
    "kinematic",
    # elements (model-spec §2, §3)
    "m", "inertia", "ax0", "ay0", "bx0", "by0", "cx0", "cy0", "rb", "k_joint", "c_joint",
    # pulleys, groove (§4)
    "half_cd", "w", "z0ref", "sin_b", "cos_b", "tan_b", "jp", "bp", "kw", "ki",
    # contact (§4)
    "k_lin", "kappa", "k_pin", "c_n", "k13", "k23",
    # friction (§5)
    "mus", "mud", "dv", "taus", "kt", "ct",
    # sheaves (§6)
    "ms", "cs", "zmin", "zmax", "kstop", "area_p", "area_s",
    # clamp actuators (§11): mode, 2 pi f_v, supply, C_d A_v, density, Q_max, laminar drop, beta_e, V_0
    "hyd", "two_pi_fv", "p_supply", "cd_av", "rho", "q_max", "dp_lam", "bulk", "v0",
    # per element: 1 = integrates, 0 = held; constant external force x, y and moment z
    "free", "ext",
))


@njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def unpack_model(p, ip, free, ext):
    """:class:`KernelModel` of the packed arrays (``p`` float64[NP], ``ip`` int64[NI], ``free``, ``ext``)."""
    n = free.shape[0]
    beta = p[P_BETA]
    sin_b = math.sin(beta)
    cos_b = math.cos(beta)
    law_f = ip[I_FRICTION]
    k13 = np.cbrt(p[P_KH])
    n_joints = n - 1 if ip[I_OPEN] != 0 else n
    need_g = law_f == FRICTION_LEINE or law_f == FRICTION_KARNOPP
    contact_on = ip[I_CONTACT_ON] != 0
    pressure_mode = ip[I_SHEAVE] == SHEAVE_PRESSURE
    kinematic = ip[I_PULLEY_KINEMATIC] != 0
    return KernelModel(
        n, n_joints, contact_on, ip[I_CONTACT], law_f, need_g, pressure_mode, ip[I_SHEAVE_HOLD], kinematic,
        p[P_M], p[P_I], p[P_AX], p[P_AY], p[P_BX], p[P_BY], p[P_CX], p[P_CY], p[P_RB], p[P_K], p[P_C],
        0.5 * p[P_CD], p[P_W], p[P_Z0REF], sin_b, cos_b, sin_b / cos_b, p[P_JP], p[P_BP], p[P_KW], p[P_KI],
        p[P_KLIN], p[P_KH], p[P_KPIN], p[P_CN], k13, k13 * k13,
        p[P_MUS], p[P_MUD], p[P_DV], p[P_TAUS], p[P_KT], p[P_CT],
        p[P_MS], p[P_CS], p[P_ZMIN], p[P_ZMAX], p[P_KSTOP], p[P_AP], p[P_AS],
        ip[I_HYD], 2.0 * math.pi * p[P_FV], p[P_PS], p[P_CDV] * p[P_AV], p[P_RHO], p[P_QMAX], p[P_DPLAM],
        p[P_BULK], p[P_V0],
        free, ext,
    )
