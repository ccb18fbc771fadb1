"""ROS 2 Jazzy standard messages as Cyclone DDS types, for the DDS backend.

Each class is a cyclonedds-python ``IdlStruct`` dataclass whose fields follow the Jazzy ``.msg``
file exactly (same order, same IDL types), keyless, ``final`` extensibility and plain CDR
(XCDR1), under the DDS type name that ``rmw_cyclonedds`` and ``rmw_fastrtps`` use:
``pkg/msg/Name`` is ``pkg::msg::dds_::Name_`` (written with dots here; the binding turns them
into ``::``).  Samples of these classes are therefore byte-identical with what an rclpy node
sends; ``test/test_middleware_msgs.py`` checks that against the independent ``rosbags``
serializer and its RIHS01 type hashes.

Every field has a default, so ``Msg()`` builds a zero message exactly as the rclpy class does.
Sequences are Python lists (rclpy uses ``array.array`` for numeric sequences; assigning a list
works with both).  Message constants (e.g. ``DiagnosticStatus.OK``) are class attributes; compare
and assign levels only through these constants, because rclpy represents ``byte`` fields as
``bytes`` of length one while this binding uses ``int``.

Note
----
This module deliberately does not use ``from __future__ import annotations``: cyclonedds-python
resolves field annotations at run time and cannot resolve postponed (string) annotations of
builtin or imported types.

Usage
-----
1. Look a class up by its ROS name: ``cls = MESSAGE_TYPES['sensor_msgs/msg/JointState']`` or
   :func:`get_message_class`.
2. Build and fill it: ``msg = cls(); msg.name = ['s', 'x']; msg.position = [0.4, 0.01]``.
3. ``msg.serialize()`` gives the CDR bytes with their 4-byte encapsulation header, the same bytes
   ``rosbags`` ``serialize_cdr`` and a rosbag2 recording contain.
"""
from dataclasses import dataclass, field


from cyclonedds.idl import IdlStruct
import cyclonedds.idl.types as types

__all__ = [
    'Time', 'Header', 'Float64', 'Bool', 'String', 'JointState', 'Temperature', 'Vector3',
    'Wrench', 'WrenchStamped', 'Clock', 'KeyValue', 'DiagnosticStatus', 'DiagnosticArray',
    'MESSAGE_TYPES', 'TYPE_HASHES', 'get_message_class', 'dds_type_name', 'ros_type_name',
]


# --- builtin_interfaces -------------------------------------------------------------------------
@dataclass
class Time(IdlStruct, typename='builtin_interfaces.msg.dds_.Time_'):
    """builtin_interfaces/msg/Time: ``int32 sec``, ``uint32 nanosec`` (since the Unix epoch)."""

    sec: types.int32 = 0
    nanosec: types.uint32 = 0


# --- std_msgs -----------------------------------------------------------------------------------
@dataclass
class Header(IdlStruct, typename='std_msgs.msg.dds_.Header_'):
    """std_msgs/msg/Header: ``builtin_interfaces/Time stamp``, ``string frame_id``."""

    stamp: Time = field(default_factory=Time)
    frame_id: str = ''


@dataclass
class Float64(IdlStruct, typename='std_msgs.msg.dds_.Float64_'):
    """std_msgs/msg/Float64: ``float64 data``."""

    data: types.float64 = 0.0


@dataclass
class Bool(IdlStruct, typename='std_msgs.msg.dds_.Bool_'):
    """std_msgs/msg/Bool: ``bool data``."""

    data: bool = False


@dataclass
class String(IdlStruct, typename='std_msgs.msg.dds_.String_'):
    """std_msgs/msg/String: ``string data``."""

    data: str = ''


# --- sensor_msgs --------------------------------------------------------------------------------
@dataclass
class JointState(IdlStruct, typename='sensor_msgs.msg.dds_.JointState_'):
    """sensor_msgs/msg/JointState.

    ``std_msgs/Header header``, ``string[] name``, ``float64[] position``, ``float64[] velocity``,
    ``float64[] effort``.
    """

    header: Header = field(default_factory=Header)
    name: types.sequence[str] = field(default_factory=list)
    position: types.sequence[types.float64] = field(default_factory=list)
    velocity: types.sequence[types.float64] = field(default_factory=list)
    effort: types.sequence[types.float64] = field(default_factory=list)


@dataclass
class Temperature(IdlStruct, typename='sensor_msgs.msg.dds_.Temperature_'):
    """sensor_msgs/msg/Temperature.

    ``std_msgs/Header header``, ``float64 temperature`` (degC), ``float64 variance``
    (0 is "unknown").
    """

    header: Header = field(default_factory=Header)
    temperature: types.float64 = 0.0
    variance: types.float64 = 0.0


# --- geometry_msgs ------------------------------------------------------------------------------
@dataclass
class Vector3(IdlStruct, typename='geometry_msgs.msg.dds_.Vector3_'):
    """geometry_msgs/msg/Vector3: ``float64 x, y, z``."""

    x: types.float64 = 0.0
    y: types.float64 = 0.0
    z: types.float64 = 0.0


@dataclass
class Wrench(IdlStruct, typename='geometry_msgs.msg.dds_.Wrench_'):
    """geometry_msgs/msg/Wrench: ``Vector3 force`` (N), ``Vector3 torque`` (N m)."""

    force: Vector3 = field(default_factory=Vector3)
    torque: Vector3 = field(default_factory=Vector3)


@dataclass
class WrenchStamped(IdlStruct, typename='geometry_msgs.msg.dds_.WrenchStamped_'):
    """geometry_msgs/msg/WrenchStamped: ``std_msgs/Header header``, ``Wrench wrench``."""

    header: Header = field(default_factory=Header)
    wrench: Wrench = field(default_factory=Wrench)


# --- rosgraph_msgs ------------------------------------------------------------------------------
@dataclass
class Clock(IdlStruct, typename='rosgraph_msgs.msg.dds_.Clock_'):
    """rosgraph_msgs/msg/Clock: ``builtin_interfaces/Time clock``."""

    clock: Time = field(default_factory=Time)


# --- diagnostic_msgs ----------------------------------------------------------------------------
@dataclass
class KeyValue(IdlStruct, typename='diagnostic_msgs.msg.dds_.KeyValue_'):
    """diagnostic_msgs/msg/KeyValue: ``string key``, ``string value``."""

    key: str = ''
    value: str = ''


@dataclass
class DiagnosticStatus(IdlStruct, typename='diagnostic_msgs.msg.dds_.DiagnosticStatus_'):
    """diagnostic_msgs/msg/DiagnosticStatus.

    ``byte level``, ``string name``, ``string message``, ``string hardware_id``,
    ``KeyValue[] values``; constants ``OK = 0``, ``WARN = 1``, ``ERROR = 2``, ``STALE = 3``.
    """

    # Constants: plain (unannotated) class attributes, so they are not IDL fields.
    OK = 0
    WARN = 1
    ERROR = 2
    STALE = 3

    level: types.byte = 0
    name: str = ''
    message: str = ''
    hardware_id: str = ''
    values: types.sequence[KeyValue] = field(default_factory=list)


@dataclass
class DiagnosticArray(IdlStruct, typename='diagnostic_msgs.msg.dds_.DiagnosticArray_'):
    """diagnostic_msgs/msg/DiagnosticArray: ``std_msgs/Header header``, ``DiagnosticStatus[] status``."""

    header: Header = field(default_factory=Header)
    status: types.sequence[DiagnosticStatus] = field(default_factory=list)


#: ROS type name ('pkg/msg/Name') -> IdlStruct class.
MESSAGE_TYPES: dict[str, type[IdlStruct]] = {
    'builtin_interfaces/msg/Time': Time,
    'std_msgs/msg/Header': Header,
    'std_msgs/msg/Float64': Float64,
    'std_msgs/msg/Bool': Bool,
    'std_msgs/msg/String': String,
    'sensor_msgs/msg/JointState': JointState,
    'sensor_msgs/msg/Temperature': Temperature,
    'geometry_msgs/msg/Vector3': Vector3,
    'geometry_msgs/msg/Wrench': Wrench,
    'geometry_msgs/msg/WrenchStamped': WrenchStamped,
    'rosgraph_msgs/msg/Clock': Clock,
    'diagnostic_msgs/msg/KeyValue': KeyValue,
    'diagnostic_msgs/msg/DiagnosticStatus': DiagnosticStatus,
    'diagnostic_msgs/msg/DiagnosticArray': DiagnosticArray,
}

#: RIHS01 type hashes of the Jazzy definitions, as Jazzy puts them in endpoint USER_DATA
#: (``typehash=RIHS01_<hex>;``).  Precomputed so that the DDS backend needs no rosbags at run
#: time; ``test_middleware_msgs.py`` checks every entry against ``Typestore.hash_rihs01``.
TYPE_HASHES: dict[str, str] = {
    'builtin_interfaces/msg/Time':
        'RIHS01_b106235e25a4c5ed35098aa0a61a3ee9c9b18d197f398b0e4206cea9acf9c197',
    'std_msgs/msg/Header':
        'RIHS01_f49fb3ae2cf070f793645ff749683ac6b06203e41c891e17701b1cb597ce6a01',
    'std_msgs/msg/Float64':
        'RIHS01_705ba9c3d1a09df43737eb67095534de36fd426c0587779bda2bc51fe790182a',
    'std_msgs/msg/Bool':
        'RIHS01_feb91e995ff9ebd09c0cb3d2aed18b11077585839fb5db80193b62d74528f6c9',
    'std_msgs/msg/String':
        'RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18',
    'sensor_msgs/msg/JointState':
        'RIHS01_a13ee3a330e346c9d87b5aa18d24e11690752bd33a0350f11c5882bc9179260e',
    'sensor_msgs/msg/Temperature':
        'RIHS01_72514a14126ab9f8a9abec974c78e5610a367b59db5da355ff1fb982d5bad4b8',
    'geometry_msgs/msg/Vector3':
        'RIHS01_cc12fe83e4c02719f1ce8070bfd14aecd40f75a96696a67a2a1f37f7dbb0765d',
    'geometry_msgs/msg/Wrench':
        'RIHS01_018e8519d57c16adbe97c9fe1460ef21fec7e31bc541de3d653a35895677ce52',
    'geometry_msgs/msg/WrenchStamped':
        'RIHS01_8dc3deaf06b2ab281f9f9a742a8961c328ca7cec16e3fd6586d3a5c83fa78f77',
    'rosgraph_msgs/msg/Clock':
        'RIHS01_692f7a66e93a3c83e71765d033b60349ba68023a8c689a79e48078bcb5c58564',
    'diagnostic_msgs/msg/KeyValue':
        'RIHS01_d68081eaa540288c5440753baecef0c4e16e81a5f78ad68902ded5100413bb42',
    'diagnostic_msgs/msg/DiagnosticStatus':
        'RIHS01_b0e3e692ea2d54a8af2f4ef1930e81556a2db55216b771f8a7d2724ed47bf0e4',
    'diagnostic_msgs/msg/DiagnosticArray':
        'RIHS01_5a8a36efb05fb25070fa0fb3810290c0e6cd4862b54a8fb975a1ee8dc55a333e',
}


def get_message_class(ros_type: str) -> type[IdlStruct]:
    """Return the IdlStruct class of a ROS message type.

    Parameters
    ----------
    ros_type : str
        ROS type name, ``'pkg/msg/Name'`` (``'pkg/Name'`` is accepted too).

    Returns
    -------
    type
        The IdlStruct class.

    Raises
    ------
    KeyError
        The type is not one of :data:`MESSAGE_TYPES`; the message lists the known ones.
    """
    name = normalize_type_name(ros_type)
    try:
        return MESSAGE_TYPES[name]
    except KeyError:
        known = ', '.join(sorted(MESSAGE_TYPES))
        raise KeyError(f'no DDS message class for {ros_type!r}; known: {known}') from None


def normalize_type_name(ros_type: str) -> str:
    """Return ``'pkg/msg/Name'`` for ``'pkg/msg/Name'`` or ``'pkg/Name'``.

    Parameters
    ----------
    ros_type : str
        ROS type name.

    Returns
    -------
    str
        The full ROS type name.

    Raises
    ------
    ValueError
        The name has neither form.
    """
    parts = ros_type.strip('/').split('/')
    if len(parts) == 2:
        parts = [parts[0], 'msg', parts[1]]
    if len(parts) != 3 or parts[1] != 'msg' or not all(parts):
        raise ValueError(f'not a ROS message type name: {ros_type!r} (expected pkg/msg/Name)')
    return '/'.join(parts)


def dds_type_name(ros_type: str) -> str:
    """Return the DDS type name of a ROS type: ``pkg/msg/Name`` -> ``pkg::msg::dds_::Name_``.

    Parameters
    ----------
    ros_type : str
        ROS type name.

    Returns
    -------
    str
        The DDS type name used on the wire by rmw_cyclonedds and rmw_fastrtps.
    """
    pkg, sub, name = normalize_type_name(ros_type).split('/')
    return f'{pkg}::{sub}::dds_::{name}_'


def ros_type_name(dds_name: str) -> str:
    """Return the ROS type name of a DDS type name: ``pkg::msg::dds_::Name_`` -> ``pkg/msg/Name``.

    Parameters
    ----------
    dds_name : str
        DDS type name (``::`` or ``.`` separated).

    Returns
    -------
    str
        The ROS type name.

    Raises
    ------
    ValueError
        The name does not follow the ROS convention.
    """
    parts = dds_name.replace('::', '.').split('.')
    if len(parts) != 4 or parts[2] != 'dds_' or not parts[3].endswith('_'):
        raise ValueError(f'not a ROS DDS type name: {dds_name!r}')
    return f'{parts[0]}/{parts[1]}/{parts[3][:-1]}'


def _fields(cls: type[IdlStruct]) -> list[str]:
    """Field names of an IdlStruct class, in declaration (wire) order (for tests)."""
    return list(cls.__dataclass_fields__)
