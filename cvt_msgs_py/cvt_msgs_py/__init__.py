"""cvt_msgs_py: the ROS 2 interface contract of the cvt_sim chain-CVT simulator.

Topic names, message types, QoS profiles, units and field layouts
(:mod:`cvt_msgs_py.topics`), and typed converters between the simulator's arrays
and standard common_interfaces messages (:mod:`cvt_msgs_py.convert`).  Any
client imports it without importing ``cvt_sim``::

    from cvt_msgs_py import topics, convert
    node.create_subscription(PointCloud2, topics.CHAIN_ELEMENTS, cb, topics.OUTPUT_QOS)
    el = convert.elements_from_msg(msg)          # ChainElements(t, points[ELEMENT_FIELDS])
"""
from . import convert, topics
from .convert import (ELEMENT_DTYPE, ELEMENT_FIELDS, ELEMENT_UNITS, STATUS_FIELDS, STATUS_UNITS, TCU_STATUS_FIELDS,
                      TCU_STATUS_UNITS, ChainElements, PulleyStates, Record, clock_msg, cloud_array,
                      diagnostic_values, elements_from_msg, elements_to_msg, float64_msg, header,
                      joint_states_from_msg, joint_states_to_msg, poses_from_msg, poses_to_msg, pressure_msg,
                      ready_msg, record_from_msg, record_to_msg, seconds, stamp, stamp_ns, stamp_to_ns,
                      status_from_msg, status_to_msg, tcu_status_from_msg, tcu_status_to_msg)
from .topics import (COMMAND_QOS, DEFAULT_NAMESPACE, FRAME_ID, OUTPUT_QOS, PULLEY_JOINT_NAMES, TOPICS, qos_for,
                     qualified)

__version__ = "0.1.0"

__all__ = [
    "topics", "convert", "ELEMENT_DTYPE", "ELEMENT_FIELDS", "ELEMENT_UNITS", "STATUS_FIELDS", "STATUS_UNITS",
    "TCU_STATUS_FIELDS", "TCU_STATUS_UNITS", "ChainElements", "PulleyStates", "Record", "clock_msg", "cloud_array",
    "diagnostic_values", "elements_from_msg", "elements_to_msg", "float64_msg", "header", "joint_states_from_msg",
    "joint_states_to_msg", "poses_from_msg", "poses_to_msg", "pressure_msg", "ready_msg", "record_from_msg",
    "record_to_msg", "seconds", "stamp", "stamp_ns", "stamp_to_ns", "status_from_msg", "status_to_msg",
    "tcu_status_from_msg", "tcu_status_to_msg", "COMMAND_QOS", "DEFAULT_NAMESPACE", "FRAME_ID", "OUTPUT_QOS",
    "PULLEY_JOINT_NAMES", "TOPICS", "qos_for", "qualified", "__version__",
]
