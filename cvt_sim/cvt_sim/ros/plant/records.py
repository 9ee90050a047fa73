"""The ``status`` record and the ``chain/elements`` columns, derived from the core's compiled records.

One definition: the contract (``cvt_msgs_py.convert.STATUS_FIELDS``) names the fields every client may
rely on, in order; this module says where each comes from in the core's scalar record
(:data:`cvt_sim.simulate.SCALAR_RECORD_FIELDS`) and appends every further core field that is not
excluded, so a field the core adds (a cylinder pressure, say) reaches ``status`` with no edit here.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

# status field -> core record field, where the names differ
RENAMED = {
    "primary_pressure_Pa": "pressure_primary_Pa", "secondary_pressure_Pa": "pressure_secondary_Pa",
    "power_in_W": "P_in_W", "power_out_W": "P_out_W", "power_friction_W": "P_friction_W",
    "power_pressure_W": "P_pressure_W",
}
DAMPING_TERMS = ("P_damp_joint_W", "P_damp_contact_W", "P_bearing_W", "P_sheave_W")     # summed: power_damping_W
DERIVED = ("power_loss_W", "power_damping_W", "efficiency_instant")
# core fields that status leaves out: time is the stamp, the angles are in joint_states, the damping terms
# are summed, stick power is internal bookkeeping, energies (*_J) are the offline recordings' business
EXCLUDED = frozenset({"t", "pulley_angle_primary_rad", "pulley_angle_secondary_rad", "P_stick_W", *DAMPING_TERMS})


def _excluded(core_field: str) -> bool:
    return core_field in EXCLUDED or core_field.endswith("_J")


def status_fields(contract: Sequence[str], record_fields: Sequence[str]) -> tuple[str, ...]:
    """The fields ``status`` carries: the contract's, in order, then every other core field (in the core's
    order) that is neither excluded nor already there under its status name."""
    contract = tuple(contract)
    back = {v: k for k, v in RENAMED.items()}
    extra = tuple(back.get(f, f) for f in record_fields if not _excluded(f) and back.get(f, f) not in contract)
    return contract + extra


class StatusFromRecord:
    """``status`` values in field order from the core's scalar record: one gather and three sums."""

    def __init__(self, names: Sequence[str], record_index: dict[str, int]):
        ri = record_index
        self.names = tuple(names)
        missing = [n for n in self.names if n not in DERIVED and RENAMED.get(n, n) not in ri]
        if missing:
            raise KeyError(f"status field(s) {missing} are neither in the core's record nor derived")
        self.src = np.array([0 if n in DERIVED else ri[RENAMED.get(n, n)] for n in self.names])
        self.i_loss, self.i_damp, self.i_eff = (self.names.index(n) for n in DERIVED)
        self.p_in, self.p_out = ri["P_in_W"], ri["P_out_W"]
        self.damp = tuple(ri[k] for k in DAMPING_TERMS)

    def values(self, rec: np.ndarray) -> np.ndarray:
        v = rec[self.src]
        p_in, p_out = rec[self.p_in], rec[self.p_out]
        a, b, c, d = self.damp
        v[self.i_loss] = p_in - p_out
        v[self.i_damp] = rec[a] + rec[b] + rec[c] + rec[d]
        v[self.i_eff] = p_out / p_in if p_in > 0 else 0.0
        return v


# the chain/elements cloud fields from the core's element record (ELEMENT_RECORD_COLUMNS -> cloud field)
ELEMENT_CLOUD_COLUMNS = {"x": "x", "y": "y", "theta": "theta", "vx": "vx", "vy": "vy", "omega": "omega",
                         "tension_N": "tension", "normal_force_N": "fn", "friction_circ_N": "f_circ",
                         "force_radial_N": "f_radial", "slip_m_per_s": "slip", "stick": "stick", "pulley": "pulley"}
