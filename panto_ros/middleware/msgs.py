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
import struct
import sys
from dataclasses import dataclass, field
from typing import Any, Callable

from cyclonedds.idl import IdlStruct
import cyclonedds.idl.types as types

#: ROS ``byte`` (IDL octet): ``types.byte`` from cyclonedds 0.11 on; 0.10.x (the binding built on
#: Debian's security-enabled Cyclone, README "Security of a HIL setup") has only ``uint8``, the
#: same one unsigned byte on the wire.
_BYTE: Any = getattr(types, 'byte', types.uint8)

try:  # the binding's endianness enum (private module; only compared against)
    from cyclonedds.idl._support import Endianness
    _LITTLE: Any = Endianness.Little
except (ImportError, AttributeError):  # pragma: no cover - other binding versions
    _LITTLE = object()

__all__ = [
    'Time', 'Header', 'Float64', 'Bool', 'String', 'JointState', 'Temperature', 'Vector3',
    'Wrench', 'WrenchStamped', 'Clock', 'KeyValue', 'DiagnosticStatus', 'DiagnosticArray',
    'MESSAGE_TYPES', 'TYPE_HASHES', 'FAST_CODEC_TYPES', 'get_message_class', 'dds_type_name',
    'ros_type_name', 'normalize_type_name',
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

    level: _BYTE = 0
    name: str = ''
    message: str = ''
    hardware_id: str = ''
    values: types.sequence[KeyValue] = field(default_factory=list)


@dataclass
class DiagnosticArray(IdlStruct, typename='diagnostic_msgs.msg.dds_.DiagnosticArray_'):
    """diagnostic_msgs/msg/DiagnosticArray.

    ``std_msgs/Header header``, ``DiagnosticStatus[] status``.
    """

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


# --- fast codecs for the 1 kHz types ------------------------------------------------------------
# cyclonedds-python's generic (interpreted) serializer costs 25-35 us per JointState or
# WrenchStamped, half of a sim -> damper -> sim round trip.  For the types on the 1 kHz path the
# classes get hand-written little-endian XCDR1 codecs built on ``struct``; anything else (other
# endianness, XCDR2, a caller-supplied buffer) falls back to the generic machinery.  The tests
# check both paths byte for byte against each other and against rosbags.

_LE_XCDR1 = b'\x00\x01\x00\x00'
_U32 = struct.Struct('<I')
_TIME = struct.Struct('<iI')
_F64 = struct.Struct('<d')
_F64X2 = struct.Struct('<dd')
_F64X6 = struct.Struct('<6d')
_NATIVE_LITTLE = sys.byteorder == 'little'


def _pad(buf: bytearray, align: int) -> None:
    rem = len(buf) % align
    if rem:
        buf += b'\x00' * (align - rem)


def _put_string(buf: bytearray, text: str) -> None:
    data = text.encode('utf-8')
    _pad(buf, 4)
    buf += _U32.pack(len(data) + 1)
    buf += data
    buf += b'\x00'


def _put_header(buf: bytearray, header: Header) -> None:
    # Header starts 4-aligned in every type below (it is the first field).
    _pad(buf, 4)
    buf += _TIME.pack(header.stamp.sec, header.stamp.nanosec)
    _put_string(buf, header.frame_id)


def _put_f64_seq(buf: bytearray, values: Any) -> None:
    _pad(buf, 4)
    n = len(values)
    buf += _U32.pack(n)
    if n:
        _pad(buf, 8)
        buf += struct.pack(f'<{n}d', *values)


def _get_string(data: memoryview, pos: int) -> tuple[str, int]:
    pos += (-pos) % 4
    (n,) = _U32.unpack_from(data, pos)
    pos += 4
    if n == 0 or pos + n > len(data):
        raise ValueError('bad CDR string length')
    text = bytes(data[pos:pos + n - 1]).decode('utf-8')
    return text, pos + n


def _get_header(data: memoryview, pos: int) -> tuple[Header, int]:
    pos += (-pos) % 4
    sec, nanosec = _TIME.unpack_from(data, pos)
    frame_id, pos = _get_string(data, pos + 8)
    return Header(stamp=Time(sec=sec, nanosec=nanosec), frame_id=frame_id), pos


def _get_f64_seq(data: memoryview, pos: int) -> tuple[list, int]:
    pos += (-pos) % 4
    (n,) = _U32.unpack_from(data, pos)
    pos += 4
    if not n:
        return [], pos
    pos += (-pos) % 8
    end = pos + 8 * n
    if end > len(data):
        raise ValueError('bad CDR sequence length')
    return list(struct.unpack_from(f'<{n}d', data, pos)), end


def _enc_joint_state(msg: JointState, buf: bytearray) -> None:
    _put_header(buf, msg.header)
    _pad(buf, 4)
    buf += _U32.pack(len(msg.name))
    for name in msg.name:
        _put_string(buf, name)
    _put_f64_seq(buf, msg.position)
    _put_f64_seq(buf, msg.velocity)
    _put_f64_seq(buf, msg.effort)


def _dec_joint_state(data: memoryview, pos: int) -> tuple[JointState, int]:
    header, pos = _get_header(data, pos)
    pos += (-pos) % 4
    (count,) = _U32.unpack_from(data, pos)
    pos += 4
    if count > len(data):
        raise ValueError('bad CDR sequence length')
    names = []
    for _ in range(count):
        name, pos = _get_string(data, pos)
        names.append(name)
    position, pos = _get_f64_seq(data, pos)
    velocity, pos = _get_f64_seq(data, pos)
    effort, pos = _get_f64_seq(data, pos)
    return JointState(header=header, name=names, position=position, velocity=velocity,
                      effort=effort), pos


def _enc_wrench_stamped(msg: WrenchStamped, buf: bytearray) -> None:
    _put_header(buf, msg.header)
    _pad(buf, 8)
    f, t = msg.wrench.force, msg.wrench.torque
    buf += _F64X6.pack(f.x, f.y, f.z, t.x, t.y, t.z)


def _dec_wrench_stamped(data: memoryview, pos: int) -> tuple[WrenchStamped, int]:
    header, pos = _get_header(data, pos)
    pos += (-pos) % 8
    fx, fy, fz, tx, ty, tz = _F64X6.unpack_from(data, pos)
    wrench = Wrench(force=Vector3(fx, fy, fz), torque=Vector3(tx, ty, tz))
    return WrenchStamped(header=header, wrench=wrench), pos + 48


def _enc_float64(msg: Float64, buf: bytearray) -> None:
    buf += _F64.pack(msg.data)


def _dec_float64(data: memoryview, pos: int) -> tuple[Float64, int]:
    return Float64(data=_F64.unpack_from(data, pos)[0]), pos + 8


def _enc_bool(msg: Bool, buf: bytearray) -> None:
    buf += b'\x01' if msg.data else b'\x00'


def _dec_bool(data: memoryview, pos: int) -> tuple[Bool, int]:
    if pos >= len(data):
        raise ValueError('short CDR data')
    return Bool(data=data[pos] != 0), pos + 1


def _enc_clock(msg: Clock, buf: bytearray) -> None:
    buf += _TIME.pack(msg.clock.sec, msg.clock.nanosec)


def _dec_clock(data: memoryview, pos: int) -> tuple[Clock, int]:
    sec, nanosec = _TIME.unpack_from(data, pos)
    return Clock(clock=Time(sec=sec, nanosec=nanosec)), pos + 8


def _enc_temperature(msg: Temperature, buf: bytearray) -> None:
    _put_header(buf, msg.header)
    _pad(buf, 8)
    buf += _F64X2.pack(msg.temperature, msg.variance)


def _dec_temperature(data: memoryview, pos: int) -> tuple[Temperature, int]:
    header, pos = _get_header(data, pos)
    pos += (-pos) % 8
    temperature, variance = _F64X2.unpack_from(data, pos)
    return Temperature(header=header, temperature=temperature, variance=variance), pos + 16


def _enc_string(msg: String, buf: bytearray) -> None:
    _put_string(buf, msg.data)


def _dec_string(data: memoryview, pos: int) -> tuple[String, int]:
    text, pos = _get_string(data, pos)
    return String(data=text), pos


def _enc_diagnostic_array(msg: DiagnosticArray, buf: bytearray) -> None:
    _put_header(buf, msg.header)
    _pad(buf, 4)
    buf += _U32.pack(len(msg.status))
    for st in msg.status:
        buf.append(int(st.level) & 0xFF)     # byte: no alignment
        _put_string(buf, st.name)
        _put_string(buf, st.message)
        _put_string(buf, st.hardware_id)
        _pad(buf, 4)
        buf += _U32.pack(len(st.values))
        for kv in st.values:
            _put_string(buf, kv.key)
            _put_string(buf, kv.value)


def _get_count(data: memoryview, pos: int) -> tuple[int, int]:
    pos += (-pos) % 4
    (count,) = _U32.unpack_from(data, pos)
    if count > len(data):
        raise ValueError('bad CDR sequence length')
    return count, pos + 4


def _dec_diagnostic_array(data: memoryview, pos: int) -> tuple[DiagnosticArray, int]:
    header, pos = _get_header(data, pos)
    count, pos = _get_count(data, pos)
    status = []
    for _ in range(count):
        if pos >= len(data):
            raise ValueError('short CDR data')
        level = data[pos]
        name, pos = _get_string(data, pos + 1)
        message, pos = _get_string(data, pos)
        hardware_id, pos = _get_string(data, pos)
        n_values, pos = _get_count(data, pos)
        values = []
        for _ in range(n_values):
            key, pos = _get_string(data, pos)
            value, pos = _get_string(data, pos)
            values.append(KeyValue(key=key, value=value))
        status.append(DiagnosticStatus(level=level, name=name, message=message,
                                       hardware_id=hardware_id, values=values))
    return DiagnosticArray(header=header, status=status), pos


def _install_fast_codec(cls: type[IdlStruct], encode: Callable, decode: Callable) -> None:
    generic_serialize = cls.serialize
    generic_deserialize = cls.deserialize.__func__  # classmethod -> function

    def serialize(self: Any, buffer: Any = None, endianness: Any = None,
                  use_version_2: Any = None) -> bytes:
        if buffer is None and not use_version_2 and _NATIVE_LITTLE and (
                endianness is None or endianness == _LITTLE):
            buf = bytearray(_LE_XCDR1)
            body = bytearray()
            encode(self, body)
            buf += body
            return bytes(buf)
        return generic_serialize(self, buffer=buffer, endianness=endianness,
                                 use_version_2=use_version_2)

    def deserialize(klass: Any, data: Any, has_header: bool = True,
                    use_version_2: Any = None) -> Any:
        if has_header and use_version_2 is None and len(data) >= 4 \
                and bytes(data[:4]) == _LE_XCDR1:
            try:
                return decode(memoryview(data)[4:], 0)[0]
            except (struct.error, ValueError, UnicodeDecodeError):
                pass  # let the generic machinery raise its own error
        return generic_deserialize(klass, data, has_header=has_header,
                                   use_version_2=use_version_2)

    serialize.__doc__ = (f'Serialize to CDR (fast little-endian XCDR1 path for '
                         f'{cls.__name__}; generic otherwise).')
    deserialize.__doc__ = f'Deserialize CDR (fast path for little-endian XCDR1 {cls.__name__}).'
    cls.serialize = serialize
    cls.deserialize = classmethod(deserialize)
    cls._generic_serialize = generic_serialize
    cls._generic_deserialize = classmethod(generic_deserialize)


#: Types that have a fast codec (the 1 kHz and /clock path, and the status types that the
#: 1 kHz loops publish themselves: a generic DiagnosticArray costs about 0.2 ms).
FAST_CODEC_TYPES = ('std_msgs/msg/Float64', 'std_msgs/msg/Bool', 'sensor_msgs/msg/JointState',
                    'sensor_msgs/msg/Temperature', 'geometry_msgs/msg/WrenchStamped',
                    'rosgraph_msgs/msg/Clock', 'std_msgs/msg/String',
                    'diagnostic_msgs/msg/DiagnosticArray')

_install_fast_codec(Float64, _enc_float64, _dec_float64)
_install_fast_codec(Bool, _enc_bool, _dec_bool)
_install_fast_codec(JointState, _enc_joint_state, _dec_joint_state)
_install_fast_codec(Temperature, _enc_temperature, _dec_temperature)
_install_fast_codec(WrenchStamped, _enc_wrench_stamped, _dec_wrench_stamped)
_install_fast_codec(Clock, _enc_clock, _dec_clock)
_install_fast_codec(String, _enc_string, _dec_string)
_install_fast_codec(DiagnosticArray, _enc_diagnostic_array, _dec_diagnostic_array)
