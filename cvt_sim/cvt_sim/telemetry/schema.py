"""Names shared by the writers and the reader (no Rerun import: the ``.npz`` path and readers need none)."""
from __future__ import annotations

from dataclasses import dataclass

TIMELINE = "sim_time"              # integer nanoseconds of simulated time (a duration timeline)
WALL_TIMELINE = "wall_time"        # arrival time at the ROS logger (a timestamp timeline)
APP_ID = "cvt_sim"

PAIR = ("primary", "secondary")
POWER_TERMS = ("in", "out", "pressure", "friction", "damp_joint", "damp_contact", "bearing", "sheave")


@dataclass(frozen=True)
class ScalarSeries:
    """One time-series entity: ``name`` is the series name of ``cvt-sim run`` (``Result.series``)."""

    entity: str
    name: str
    labels: tuple[str, ...]
    unit: str


# every scalar series, in the order the views list them; multi-valued ones carry one label per value
SCALARS: tuple[ScalarSeries, ...] = (
    ScalarSeries("/pulleys/speed", "pulley_speed_rad_per_s", PAIR, "rad/s"),
    ScalarSeries("/pulleys/angle", "pulley_angle_rad", PAIR, "rad"),
    ScalarSeries("/pulleys/chain_torque", "chain_torque_Nm", PAIR, "N*m"),
    ScalarSeries("/pulleys/applied_torque", "applied_torque_Nm", PAIR, "N*m"),
    ScalarSeries("/ratio/geometric", "ratio_geometric", ("geometric",), "-"),
    ScalarSeries("/ratio/speed", "ratio_speed", ("speed",), "-"),
    ScalarSeries("/clamp/force", "clamp_force_N", PAIR, "N"),
    ScalarSeries("/clamp/pressure", "clamp_pressure_Pa", PAIR, "Pa"),
    ScalarSeries("/sheaves/travel", "sheave_travel_m", PAIR, "m"),
    ScalarSeries("/radii/running", "running_radius_m", PAIR, "m"),
    ScalarSeries("/radii/contact", "contact_radius_m", PAIR, "m"),
    ScalarSeries("/chain/speed", "chain_speed_m_per_s", ("chain speed",), "m/s"),
    *(ScalarSeries(f"/power/{k}", f"power_{k}_W", (k,), "W") for k in POWER_TERMS),
    ScalarSeries("/efficiency", "efficiency", ("efficiency",), "-"),
    ScalarSeries("/slip/pins", "pin_counts", ("stick", "slip", "in contact"), "pins"),
)
SETPOINT = ScalarSeries("/ratio/setpoint", "ratio_setpoint", ("setpoint",), "-")   # ROS logger only
ENERGY_ENTITY = "/energy"          # /energy/<accumulator>, J
STEP_ENTITY = "/sim/step"
META_ENTITY = "/meta"
STATE_ENTITY = "/chain/state"

# raw element arrays (``Result.series`` names) and their per-element width; stick/pulley are codes
ELEMENT_FIELDS: dict[str, int] = {
    "poses": 3, "velocities": 3, "tension_N": 1, "joint_force_N": 2, "normal_force_N": 1,
    "friction_circ_N": 1, "force_radial_N": 1, "slip_m_per_s": 1, "stick": 1, "pulley": 1,
}
CODE_FIELDS = ("stick", "pulley")
