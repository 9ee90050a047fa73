"""Compiled gather of every scalar output into one preallocated float64 record.

``Simulator.outputs()`` / ``scalar_outputs()`` build their scalar fields with some thirty small
numpy operations and dicts (tens of microseconds a call); a recorder or the ROS node that takes
them at every control period (1 kHz) pays more for that than for the stepping between.
:func:`gather_scalars` writes the same values, bit for bit, into a flat record in one call.

Bit-identity with the Python path is by construction: the same IEEE operations in the same
order, compiled without fast-math (no reassociation, no contraction), and the two means (contact
radius per pulley, pin slip) summed with numpy's own pairwise summation (:func:`np_sum`, which
reproduces ``numpy.add.reduce`` of a contiguous float64 array: blocks of 8 partial sums up to
128 values, halved recursively above).  ``tests/unit/test_scalar_record.py`` checks both.

Only outputs already computed by the force evaluation (``el``, ``gl``) and the state are read:
no physics here.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from . import layout as L

PAIR_NAMES = ("primary", "secondary")
# power terms in the order of ``Outputs.power_W``; energy terms in the order of ``Outputs.energy_J``
POWER_NAMES = ("in", "out", "pressure", "friction", "damp_joint", "damp_contact", "bearing", "sheave", "stick")
ENERGY_NAMES = L.ACC_NAMES + ("E_kin", "E_pot", "E_numerical")


def _pair(stem: str, unit: str) -> tuple[str, str]:
    return tuple(f"{stem}_{p}_{unit}" for p in PAIR_NAMES)


# the record, one float64 each; pairs (primary, secondary) are adjacent so that rec[R_X:R_X + 2] is the (2,) array
RECORD_FIELDS: tuple[str, ...] = (
    "t",
    *_pair("pulley_angle", "rad"), *_pair("pulley_speed", "rad_per_s"),
    *_pair("chain_torque", "Nm"), *_pair("applied_torque", "Nm"),
    *_pair("sheave_travel", "m"), *_pair("clamp_force", "N"),
    *_pair("running_radius", "m"), *_pair("contact_radius", "m"),
    "ratio_geometric", "ratio_speed", "chain_speed_m_per_s",
    *(f"P_{k}_W" for k in POWER_NAMES),
    *(f"{k}_J" for k in ENERGY_NAMES),
    "efficiency",
    "pins_stick", "pins_slip", "pins_in_contact",
    "chain_slip_m_per_s",                 # mean pin slip speed over the pins in contact (0 with none)
    *_pair("pressure", "Pa"),             # the commanded clamp pressures (inputs)
    *_pair("cylinder_pressure", "Pa"),    # the pressures acting on the pistons (= the commands with the ideal source)
)
NREC = len(RECORD_FIELDS)
RECORD_INDEX = {name: i for i, name in enumerate(RECORD_FIELDS)}

R_T = RECORD_INDEX["t"]
R_PULLEY_ANGLE = RECORD_INDEX["pulley_angle_primary_rad"]
R_PULLEY_SPEED = RECORD_INDEX["pulley_speed_primary_rad_per_s"]
R_CHAIN_TORQUE = RECORD_INDEX["chain_torque_primary_Nm"]
R_APPLIED_TORQUE = RECORD_INDEX["applied_torque_primary_Nm"]
R_SHEAVE_TRAVEL = RECORD_INDEX["sheave_travel_primary_m"]
R_CLAMP_FORCE = RECORD_INDEX["clamp_force_primary_N"]
R_RUNNING_RADIUS = RECORD_INDEX["running_radius_primary_m"]
R_CONTACT_RADIUS = RECORD_INDEX["contact_radius_primary_m"]
R_RATIO_GEOMETRIC = RECORD_INDEX["ratio_geometric"]
R_RATIO_SPEED = RECORD_INDEX["ratio_speed"]
R_CHAIN_SPEED = RECORD_INDEX["chain_speed_m_per_s"]
R_POWER = RECORD_INDEX["P_in_W"]
R_ENERGY = RECORD_INDEX["E_in_J"]
R_EFFICIENCY = RECORD_INDEX["efficiency"]
R_PINS_STICK = RECORD_INDEX["pins_stick"]
R_PINS_SLIP = RECORD_INDEX["pins_slip"]
R_PINS_IN_CONTACT = RECORD_INDEX["pins_in_contact"]
R_CHAIN_SLIP = RECORD_INDEX["chain_slip_m_per_s"]
R_PRESSURE = RECORD_INDEX["pressure_primary_Pa"]
R_CYL_PRESSURE = RECORD_INDEX["cylinder_pressure_primary_Pa"]

_G_POWER = np.array([L.G_P_IN, L.G_P_OUT, L.G_P_PRESSURE, L.G_P_FRICTION, L.G_P_DAMP_JOINT, L.G_P_DAMP_CONTACT,
                     L.G_P_BEARING, L.G_P_SHEAVE, L.G_P_STICK], dtype=np.int64)
PW_BLOCKSIZE = 128     # numpy's pairwise-summation block (numpy/_core/src/umath/loops_utils.h.src)


@njit(cache=True)
def _block(a, lo, n):
    """numpy's ``pairwise_sum`` of ``a[lo:lo + n]`` for n <= PW_BLOCKSIZE, operation for operation."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[lo + i]
        return res
    r0, r1, r2, r3 = a[lo], a[lo + 1], a[lo + 2], a[lo + 3]
    r4, r5, r6, r7 = a[lo + 4], a[lo + 5], a[lo + 6], a[lo + 7]
    i = 8
    end = n - n % 8
    while i < end:
        r0 += a[lo + i]
        r1 += a[lo + i + 1]
        r2 += a[lo + i + 2]
        r3 += a[lo + i + 3]
        r4 += a[lo + i + 4]
        r5 += a[lo + i + 5]
        r6 += a[lo + i + 6]
        r7 += a[lo + i + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[lo + i]
        i += 1
    return res


@njit(cache=True)
def _split(n):
    n2 = n // 2
    return n2 - n2 % 8


@njit(cache=True)
def _pairwise(a, lo, n):
    """numpy's ``pairwise_sum``: blocks up to PW_BLOCKSIZE, above that (left half) + (right half), the
    halves split at a multiple of 8.  The recursion runs on an explicit stack (numba's cache cannot
    reload a self-recursive function)."""
    if n <= PW_BLOCKSIZE:
        return _block(a, lo, n)
    s_lo = np.empty(64, dtype=np.int64)
    s_n = np.empty(64, dtype=np.int64)
    s_phase = np.zeros(64, dtype=np.int64)     # 0 not split yet, 1 waiting for the left half, 2 for the right
    s_left = np.empty(64)
    s_lo[0], s_n[0], s_phase[0] = lo, n, 0
    top = 1
    while True:
        i = top - 1
        if s_n[i] > PW_BLOCKSIZE:              # split: descend into the left half
            s_phase[i] = 1
            s_lo[top], s_n[top], s_phase[top] = s_lo[i], _split(s_n[i]), 0
            top += 1
            continue
        v = _block(a, s_lo[i], s_n[i])
        top -= 1
        while True:                            # hand v up to the parents
            if top == 0:
                return v
            j = top - 1
            if s_phase[j] == 1:                # left half done: keep it, descend into the right half
                s_left[j] = v
                s_phase[j] = 2
                n2 = _split(s_n[j])
                s_lo[top], s_n[top], s_phase[top] = s_lo[j] + n2, s_n[j] - n2, 0
                top += 1
                break
            v = s_left[j] + v                  # right half done: left + right, as numpy
            top -= 1


@njit(cache=True)
def np_sum(a, n):
    """``numpy.sum(a[:n])`` of a contiguous float64 array, bit for bit (the reduction starts at 0.0)."""
    return 0.0 + _pairwise(a, 0, n)


@njit(cache=True)
def gather_scalars(y, el, gl, u, n, t, e_ref, rec, buf):
    """Fill ``rec`` (float64[NREC], fields ``RECORD_FIELDS``) from the state and the force outputs.

    ``y`` state vector, ``el`` (N, NEL) and ``gl`` (NG,) outputs of the last force evaluation,
    ``u`` inputs, ``t`` simulated time, ``e_ref`` the reference of ``E_numerical`` (set at
    construction / reset), ``buf`` float64[N] scratch.  Returns True when the poses, velocities,
    pulley speeds and chain torques are all finite (what the ROS node may publish).
    """
    b = 6 * n                                   # layout.state_offsets: pulley_angle
    o_rate, o_sheave, o_acc = b + 2, b + 4, b + 10 + 2 * n
    finite = True
    for i in range(6 * n):
        if not math.isfinite(y[i]):
            finite = False
            break
    rec[R_T] = t
    om0, om1 = y[o_rate], y[o_rate + 1]
    rec[R_PULLEY_ANGLE] = -y[b]
    rec[R_PULLEY_ANGLE + 1] = -y[b + 1]
    rec[R_PULLEY_SPEED] = -om0
    rec[R_PULLEY_SPEED + 1] = -om1
    rec[R_CHAIN_TORQUE] = -gl[L.G_TQ_CHAIN_P]
    rec[R_CHAIN_TORQUE + 1] = -gl[L.G_TQ_CHAIN_S]
    rec[R_APPLIED_TORQUE] = -gl[L.G_TQ_APPLIED_P]
    rec[R_APPLIED_TORQUE + 1] = -gl[L.G_TQ_APPLIED_S]
    rec[R_SHEAVE_TRAVEL] = y[o_sheave]
    rec[R_SHEAVE_TRAVEL + 1] = y[o_sheave + 1]
    rec[R_CLAMP_FORCE] = gl[L.G_CLAMP_P]
    rec[R_CLAMP_FORCE + 1] = gl[L.G_CLAMP_S]
    finite = finite and math.isfinite(om0) and math.isfinite(om1) and math.isfinite(gl[L.G_TQ_CHAIN_P]) \
        and math.isfinite(gl[L.G_TQ_CHAIN_S])
    v_chain = gl[L.G_V_CHAIN]
    rec[R_RUNNING_RADIUS] = v_chain / abs(om0) if abs(om0) > 0 else np.nan
    rec[R_RUNNING_RADIUS + 1] = v_chain / abs(om1) if abs(om1) > 0 else np.nan
    # contact radius: mean element rho over the pins on each pulley (``pulley`` code truncated like astype)
    for k in range(2):
        m = 0
        for i in range(n):
            if int(el[i, L.E_PULLEY]) == k + 1:
                buf[m] = el[i, L.E_RHO]
                m += 1
        rec[R_CONTACT_RADIUS + k] = np_sum(buf, m) / m if m > 0 else np.nan
    cr0, cr1 = rec[R_CONTACT_RADIUS], rec[R_CONTACT_RADIUS + 1]
    rec[R_RATIO_GEOMETRIC] = cr1 / cr0 if math.isfinite(cr0) and math.isfinite(cr1) else np.nan
    rec[R_RATIO_SPEED] = om0 / om1 if om1 != 0 else np.nan
    rec[R_CHAIN_SPEED] = v_chain
    for k in range(_G_POWER.size):
        rec[R_POWER + k] = gl[_G_POWER[k]]
    for k in range(L.NACC):
        rec[R_ENERGY + k] = y[o_acc + k]
    e_kin, e_pot = gl[L.G_E_KIN], gl[L.G_E_POT]
    rec[R_ENERGY + L.NACC] = e_kin
    rec[R_ENERGY + L.NACC + 1] = e_pot
    # Simulator._balance_work, left to right: in + pressure - out - friction - damping terms
    a = y[o_acc:o_acc + L.NACC]
    work = a[0] + a[2] - a[1] - a[3] - a[4] - a[5] - a[6] - a[7]
    rec[R_ENERGY + L.NACC + 2] = work - (e_kin + e_pot) - e_ref
    e_in = a[0]
    rec[R_EFFICIENCY] = a[1] / e_in if e_in > 0 else np.nan
    n_stick = 0
    n_slip = 0
    m = 0
    for i in range(n):
        s = int(el[i, L.E_STICK])
        if s == 2:
            n_stick += 1
        elif s == 1:
            n_slip += 1
        if int(el[i, L.E_PULLEY]) > 0:
            buf[m] = el[i, L.E_SLIP]
            m += 1
    rec[R_PINS_STICK] = n_stick
    rec[R_PINS_SLIP] = n_slip
    rec[R_PINS_IN_CONTACT] = m
    rec[R_CHAIN_SLIP] = np_sum(buf, m) / m if m > 0 else 0.0
    rec[R_PRESSURE] = u[L.U_P_PRIMARY]
    rec[R_PRESSURE + 1] = u[L.U_P_SECONDARY]
    rec[R_CYL_PRESSURE] = gl[L.G_PC_P]
    rec[R_CYL_PRESSURE + 1] = gl[L.G_PC_S]
    return finite


# per-element record (N rows): the element arrays of ``Outputs`` side by side, codes as float64
ELEMENT_RECORD_FIELDS: tuple[str, ...] = (
    "x", "y", "theta", "vx", "vy", "omega", "tension_N", "joint_force_x_N", "joint_force_y_N",
    "normal_force_N", "friction_circ_N", "force_radial_N", "slip_m_per_s", "stick", "pulley",
)
NELREC = len(ELEMENT_RECORD_FIELDS)
_EL_COLUMNS = np.array([L.E_TENSION, L.E_JFX, L.E_JFY, L.E_FN, L.E_FCIRC, L.E_FRAD, L.E_SLIP], dtype=np.int64)


@njit(cache=True)
def gather_elements(y, el, n, out):
    """Fill ``out`` (float64 (N, NELREC), columns ``ELEMENT_RECORD_FIELDS``): poses, velocities, the
    element outputs of the last force evaluation, and the stick / pulley codes (truncated to integers
    as ``Outputs.stick`` / ``pulley``).  Returns True when every pose and velocity is finite."""
    finite = True
    for i in range(n):
        for k in range(6):
            v = y[k * n + i]
            out[i, k] = v
            if not math.isfinite(v):
                finite = False
        for k in range(_EL_COLUMNS.size):
            out[i, 6 + k] = el[i, _EL_COLUMNS[k]]
        out[i, 6 + _EL_COLUMNS.size] = float(int(el[i, L.E_STICK]))
        out[i, 7 + _EL_COLUMNS.size] = float(int(el[i, L.E_PULLEY]))
    return finite
