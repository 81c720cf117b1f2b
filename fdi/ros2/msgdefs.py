"""Message definitions shipped for the types the recording reader decodes.

``sensor_msgs/msg/JointState`` and its dependencies are in the standard type
store of the ``rosbags`` library; ``control_msgs`` is not, so its definitions
ship here (from ros-controls/control_msgs, the current layout with
``reference``/``feedback``/``error``/``output``). A definition embedded in the
bag (rosbag2 writes the ``ros2msg`` text of every topic's type) always wins,
so a recording from an older distribution decodes with its own layout.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from rosbags.interfaces import Connection
    from rosbags.typesys.store import Typestore

__all__ = [
    "DYNAMIC_JOINT_STATE",
    "JOINT_STATE",
    "JTC_STATE",
    "SHIPPED",
    "typestore_for",
]

JOINT_STATE = "sensor_msgs/msg/JointState"
JTC_STATE = "control_msgs/msg/JointTrajectoryControllerState"
DYNAMIC_JOINT_STATE = "control_msgs/msg/DynamicJointState"

_JTC_STATE_MSG = """\
std_msgs/Header header
string[] joint_names
trajectory_msgs/JointTrajectoryPoint reference
trajectory_msgs/JointTrajectoryPoint feedback
trajectory_msgs/JointTrajectoryPoint error
trajectory_msgs/JointTrajectoryPoint output
trajectory_msgs/JointTrajectoryPoint desired
trajectory_msgs/JointTrajectoryPoint actual
string[] multi_dof_joint_names
trajectory_msgs/MultiDOFJointTrajectoryPoint multi_dof_reference
trajectory_msgs/MultiDOFJointTrajectoryPoint multi_dof_feedback
trajectory_msgs/MultiDOFJointTrajectoryPoint multi_dof_error
trajectory_msgs/MultiDOFJointTrajectoryPoint multi_dof_output
trajectory_msgs/MultiDOFJointTrajectoryPoint multi_dof_desired
trajectory_msgs/MultiDOFJointTrajectoryPoint multi_dof_actual
"""

_INTERFACE_VALUE_MSG = """\
string[] interface_names
float64[] values
"""

_DYNAMIC_JOINT_STATE_MSG = """\
std_msgs/Header header
string[] joint_names
control_msgs/InterfaceValue[] interface_values
"""

SHIPPED: dict[str, str] = {
    "control_msgs/msg/InterfaceValue": _INTERFACE_VALUE_MSG,
    DYNAMIC_JOINT_STATE: _DYNAMIC_JOINT_STATE_MSG,
    JTC_STATE: _JTC_STATE_MSG,
}
"""Type name -> ``.msg`` text of every definition shipped (dependencies in the store)."""


def _base_store() -> Typestore:
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_HUMBLE)
    for name, text in SHIPPED.items():
        store.register(get_types_from_msg(text, name))
    return store


def typestore_for(connection: Connection) -> Typestore:
    """Return a type store that decodes ``connection``'s messages.

    The bag's embedded definition is used where there is one (the whole
    ``ros2msg`` text with its ``MSG:`` sections), else the standard store
    (ROS 2 Humble) with the definitions shipped here.

    Args:
        connection: A rosbags connection of the topic to decode.

    Returns:
        A type store holding ``connection.msgtype``.
    """
    from rosbags.interfaces import MessageDefinitionFormat
    from rosbags.typesys import Stores, get_types_from_idl, get_types_from_msg, get_typestore

    msgdef = connection.msgdef
    if msgdef.format == MessageDefinitionFormat.NONE or not msgdef.data.strip():
        return _base_store()
    store = get_typestore(Stores.EMPTY)
    if msgdef.format == MessageDefinitionFormat.MSG:
        store.register(get_types_from_msg(msgdef.data, connection.msgtype))
    else:
        sep = "=" * 80 + "\n"
        for part in msgdef.data.split(sep):
            if part.startswith("IDL: "):
                part = part.split("\n", 1)[1]
            if part.strip():
                store.register(get_types_from_idl(part))
    return store
