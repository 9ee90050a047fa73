"""Topic and service names, message types, units and QoS of the cvt_sim ROS 2 interface.

Every name is relative to the node namespace (default ``/cvt``) unless it starts
with ``/``.  Types are standard ROS 2 Jazzy messages from common_interfaces, so
``ros2 topic``, rosbag2, Foxglove and PlotJuggler read them with no custom build.
"""
from __future__ import annotations

from dataclasses import dataclass

from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PoseArray
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import FluidPressure, JointState, PointCloud2
from std_msgs.msg import Float64, Float64MultiArray, Header
from std_srvs.srv import SetBool, Trigger

DEFAULT_NAMESPACE = "/cvt"
FRAME_ID = "cvt"                 # the earth frame of the model, z up (model-spec §1)
PULLEY_JOINT_NAMES = ("primary_pulley", "secondary_pulley")

# ---- commands to the plant (subscribed by sim_node) ----------------------------------------
CMD_PRIMARY_TORQUE = "cmd/primary_torque"
CMD_LOAD_TORQUE = "cmd/load_torque"
CMD_PRIMARY_PRESSURE = "cmd/primary_pressure"
CMD_SECONDARY_PRESSURE = "cmd/secondary_pressure"
CMD_READY = "cmd/ready"
# all four commands of one period in one message (the ros2_control forward-command convention), in this order
CMD_ACTUATORS = "cmd/actuators"
ACTUATOR_ORDER = ("primary_torque", "load_torque", "primary_pressure", "secondary_pressure")

# ---- plant outputs (published by sim_node) -------------------------------------------------
CHAIN_POSES = "chain/poses"
CHAIN_ELEMENTS = "chain/elements"
PULLEY_JOINT_STATES = "pulleys/joint_states"
RATIO = "ratio"
STATUS = "status"
CLOCK = "/clock"
DIAGNOSTICS = "/diagnostics"

# ---- mock transmission controller (tcu_node) -----------------------------------------------
CMD_RATIO = "cmd/ratio"                    # ratio setpoint R_secondary / R_primary, subscribed by tcu_node
CMD_TORQUE_DEMAND = "cmd/torque_demand"    # input-torque demand [N m], subscribed by tcu_node
TCU_STATUS = "tcu/status"                  # one-record PointCloud2 (TCU_STATUS_FIELDS), published by tcu_node

# ---- services of sim_node (private: ~/reset is /cvt/sim_node/reset) -------------------------
SRV_RESET = "~/reset"
SRV_PAUSE = "~/pause"


@dataclass(frozen=True)
class TopicSpec:
    """One row of the contract: name, message type, unit and meaning, who publishes it."""

    name: str
    type: type
    unit: str
    meaning: str
    publisher: str


TOPICS: dict[str, TopicSpec] = {t.name: t for t in (
    TopicSpec(CMD_PRIMARY_TORQUE, Float64, "N*m", "input torque on the primary pulley, positive in the drive "
              "direction", "controller"),
    TopicSpec(CMD_LOAD_TORQUE, Float64, "N*m", "load torque on the secondary pulley, positive resisting the drive",
              "controller"),
    TopicSpec(CMD_PRIMARY_PRESSURE, FluidPressure, "Pa", "primary clamp pressure", "controller"),
    TopicSpec(CMD_SECONDARY_PRESSURE, FluidPressure, "Pa", "secondary clamp pressure", "controller"),
    TopicSpec(CMD_ACTUATORS, Float64MultiArray, "N*m, N*m, Pa, Pa", "all four commands of one period in the order "
              "ACTUATOR_ORDER (layout dim label names them); each value checked like its single topic", "controller"),
    TopicSpec(CMD_READY, Header, "-", "lockstep only: the commands for the period stamped here are published",
              "controller"),
    TopicSpec(CHAIN_POSES, PoseArray, "m, rad", "element poses, frame cvt, z = 0, yaw = theta", "sim_node"),
    TopicSpec(CHAIN_ELEMENTS, PointCloud2, "SI (ELEMENT_UNITS)", "one point per element, FLOAT64 fields "
              "ELEMENT_FIELDS", "sim_node"),
    TopicSpec(PULLEY_JOINT_STATES, JointState, "rad, rad/s, N*m", "pulley angle, speed (drive-positive) and the "
              "torque the chain exerts on each pulley", "sim_node"),
    TopicSpec(RATIO, Float64, "-", "geometric ratio R_secondary / R_primary", "sim_node"),
    TopicSpec(STATUS, PointCloud2, "SI (STATUS_UNITS)", "one stamped record, FLOAT64 fields STATUS_FIELDS",
              "sim_node"),
    TopicSpec(CLOCK, Clock, "s", "simulated time (publish_clock), once per control period", "sim_node"),
    TopicSpec(DIAGNOSTICS, DiagnosticArray, "-", "about 1 Hz: real-time factor, step, overruns, rejected and "
              "stale commands, fault state", "sim_node"),
    TopicSpec(CMD_RATIO, Float64, "-", "ratio setpoint R_secondary / R_primary", "user / scenario"),
    TopicSpec(CMD_TORQUE_DEMAND, Float64, "N*m", "input-torque demand (drive-positive)", "user / scenario"),
    TopicSpec(TCU_STATUS, PointCloud2, "SI (TCU_STATUS_UNITS)", "one stamped record of the controller, FLOAT64 "
              "fields TCU_STATUS_FIELDS", "tcu_node"),
)}

COMMAND_TOPICS = (CMD_PRIMARY_TORQUE, CMD_LOAD_TORQUE, CMD_PRIMARY_PRESSURE, CMD_SECONDARY_PRESSURE)

SERVICES: dict[str, type] = {SRV_RESET: Trigger, SRV_PAUSE: SetBool}

# ---- QoS -----------------------------------------------------------------------------------
QOS_DEPTH = 10
# Commands and outputs: reliable, keep last 10 (contract).  A reliable writer serves reliable
# subscribers (the logger must not lose data) and best-effort ones alike.
COMMAND_QOS = QoSProfile(depth=QOS_DEPTH, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
OUTPUT_QOS = QoSProfile(depth=QOS_DEPTH, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
# /clock is published reliable too, which also matches rclpy's own best-effort clock subscription.
CLOCK_QOS = OUTPUT_QOS
DIAGNOSTICS_QOS = QoSProfile(depth=QOS_DEPTH, history=HistoryPolicy.KEEP_LAST,
                             reliability=ReliabilityPolicy.RELIABLE)


def with_depth(qos: QoSProfile, depth: int) -> QoSProfile:
    """``qos`` with another history depth (a writer or reader that must hold more samples)."""
    return QoSProfile(depth=depth, history=qos.history, reliability=qos.reliability, durability=qos.durability)


def qos_for(name: str) -> QoSProfile:
    """The QoS profile of a topic of the contract."""
    if name in (CMD_PRIMARY_TORQUE, CMD_LOAD_TORQUE, CMD_PRIMARY_PRESSURE, CMD_SECONDARY_PRESSURE, CMD_READY, CMD_ACTUATORS,
                CMD_RATIO, CMD_TORQUE_DEMAND):
        return COMMAND_QOS
    if name == CLOCK:
        return CLOCK_QOS
    if name == DIAGNOSTICS:
        return DIAGNOSTICS_QOS
    if name in TOPICS:
        return OUTPUT_QOS
    raise KeyError(f"{name!r} is not a topic of the cvt_sim interface")


def qualified(name: str, namespace: str = DEFAULT_NAMESPACE) -> str:
    """Absolute topic name of a contract name under ``namespace`` (absolute names are kept)."""
    if name.startswith("/"):
        return name
    ns = "/" + namespace.strip("/") if namespace.strip("/") else ""
    return f"{ns}/{name}"


# ---- diagnostics ---------------------------------------------------------------------------
DIAGNOSTIC_NAME = "cvt_sim: plant"          # DiagnosticStatus.name published by sim_node
DIAGNOSTIC_HARDWARE_ID = "cvt_sim"
# keys of DiagnosticStatus.values (string values; numbers in plain decimal notation)
DIAG_KEYS = (
    "mode", "sim_time_s", "real_time_factor", "dt_s", "dt_limit_s", "steps_per_period", "control_period_s",
    "wall_s", "stepping_wall_s", "cpu_s", "stepping_cpu_s", "overruns", "overrun_episodes", "max_lateness_s", "reanchors", "commands_received", "rejected_commands", "rejected_nonfinite",
    "rejected_out_of_range", "rejected_malformed", "stale_events", "stale", "ready_timeouts", "waiting_for_ready", "paused", "fault",
    "fault_cause", "wrong_type_publishers", "step_limit_violations", "step_limit_rechecks",
    "process_cpu_s", "publisher", "publish_wait_s", "publish_error", "output_process_cpu_s", "output_backlog_max_s", "scheduling",
    # the values in use (the parameters ratio, method, dt and the rates hold the request)
    "method", "ratio_initial", "rate_joint_states_hz", "rate_ratio_hz", "rate_status_hz", "rate_chain_hz",
    "start_s", "settled_from_cache",
)
