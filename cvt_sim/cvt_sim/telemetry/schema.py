"""Names shared by the writers and the reader (no Rerun import: the ``.npz`` path and readers need none)."""
from __future__ import annotations

from dataclasses import dataclass

TIMELINE = "sim_time"              # integer nanoseconds of simulated time (a duration timeline)
WALL_TIMELINE = "wall_time"        # arrival time at the ROS logger (a timestamp timeline)
APP_ID = "cvt_sim"

PAIR = ("primary", "secondary")
POWER_TERMS = ("in", "out", "pressure", "friction", "stick", "damp_joint", "damp_contact", "bearing", "sheave")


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

# ---- the ROS topics of the contract on the same tree (rerun_logger) --------------------------
# status record fields -> the offline series of the same quantity (tuple: one field per label)
STATUS_SERIES: dict[str, tuple[str, ...]] = {
    "pulley_speed_rad_per_s": ("pulley_speed_primary_rad_per_s", "pulley_speed_secondary_rad_per_s"),
    "chain_torque_Nm": ("chain_torque_primary_Nm", "chain_torque_secondary_Nm"),
    "applied_torque_Nm": ("applied_torque_primary_Nm", "applied_torque_secondary_Nm"),
    "ratio_geometric": ("ratio_geometric",),
    "ratio_speed": ("ratio_speed",),
    "clamp_force_N": ("clamp_force_primary_N", "clamp_force_secondary_N"),
    "clamp_pressure_Pa": ("primary_pressure_Pa", "secondary_pressure_Pa"),
    "sheave_travel_m": ("sheave_travel_primary_m", "sheave_travel_secondary_m"),
    "running_radius_m": ("running_radius_primary_m", "running_radius_secondary_m"),
    "contact_radius_m": ("contact_radius_primary_m", "contact_radius_secondary_m"),
    "chain_speed_m_per_s": ("chain_speed_m_per_s",),
    "power_in_W": ("power_in_W",),
    "power_out_W": ("power_out_W",),
    "power_pressure_W": ("power_pressure_W",),
    "power_friction_W": ("power_friction_W",),
    "efficiency": ("efficiency",),
    "pin_counts": ("pins_stick", "pins_slip", "pins_in_contact"),
}
# status fields with no offline twin: their own entities
STATUS_EXTRA: dict[str, ScalarSeries] = {
    "power_loss_W": ScalarSeries("/power/loss", "power_loss_W", ("loss (in - out)",), "W"),
    "power_damping_W": ScalarSeries("/power/damping", "power_damping_W", ("damping",), "W"),
    "efficiency_instant": ScalarSeries("/efficiency_instant", "efficiency_instant", ("instant",), "-"),
    "chain_slip_m_per_s": ScalarSeries("/chain/slip", "chain_slip_m_per_s", ("mean pin slip",), "m/s"),
}
# Efficiency as the ROS recordings show it (rerun_logger; the plant's status sends E_out / E_in and P_out / P_in
# as they are).  A ratio over (near) nothing reads garbage: at start-up the plant's cumulative input energy is
# a few mJ and E_out / E_in ran to ~200 in the default blueprint's Efficiency panel.  Below these the value
# is recorded as NaN (a gap in the plot):
# - cumulative: the chain exchanges ~0.2 J with its elastic and kinetic store over one polygonal half-cycle
#   (the power ripple is +-100 W at ~2.5 ms; physical_involute at 20 N m, 40 rad/s: P_in 767..983 W), so
#   from 10 J of input on that exchange moves E_out / E_in by 2 % at most;
# - instantaneous: below 100 W of input the same +-100 W ripple is the whole of P_out / P_in.
MIN_INPUT_ENERGY_J = 10.0
MIN_INPUT_POWER_W = 100.0
JOINT_STATE_SERIES = (
    ScalarSeries("/pulleys/angle", "pulley_angle_rad", PAIR, "rad"),                  # position
    ScalarSeries("/pulleys/joint_states/velocity", "joint_velocity_rad_per_s", PAIR, "rad/s"),
    ScalarSeries("/pulleys/joint_states/effort", "joint_effort_Nm", PAIR, "N*m"),      # chain torque
)
RATIO_TOPIC = ScalarSeries("/ratio/topic", "ratio_topic", ("ratio topic",), "-")    # unstamped: latest /clock
TCU_PREFIX = "/tcu"                 # /tcu/<field> of tcu/status
COMMAND_PREFIX = "/commands"        # /commands/<topic leaf> (unstamped: latest /clock)
DIAGNOSTICS_PREFIX = "/diagnostics"  # /diagnostics/<key>: numeric values of the plant's diagnostics
POSES_ENTITY = "/ros/chain_poses"   # chain/poses as (N, 3) x, y, yaw (AnyValues "poses")
LOGGER_ENTITY = "/logger"           # /logger/received, /logger/missed (per flush)
# the ROS element fields -> the offline element series
ROS_ELEMENT_SERIES = {"tension_N": "tension", "normal_force_N": "fn", "friction_circ_N": "f_circ",
                      "force_radial_N": "f_radial", "slip_m_per_s": "slip", "stick": "stick", "pulley": "pulley"}
