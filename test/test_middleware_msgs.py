"""Wire format of the DDS message types, with rosbags' Jazzy typestore as the independent oracle.

No DDS participant is created here: these tests only serialize and deserialize.
"""
from __future__ import annotations

import dataclasses
import random

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from panto_ros.middleware import msgs
from panto_ros.middleware.topics import TOPICS

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)


def _time(sec: int = 1_700_000_123, nanosec: int = 456_789_012) -> msgs.Time:
    return msgs.Time(sec=sec, nanosec=nanosec)


def _header(frame: str = 'damper') -> msgs.Header:
    return msgs.Header(stamp=_time(), frame_id=frame)


#: One non-trivial sample per type (odd string lengths and empty sequences exercise padding).
SAMPLES = {
    'builtin_interfaces/msg/Time': _time(),
    'std_msgs/msg/Header': _header('base_link_é'),
    'std_msgs/msg/Float64': msgs.Float64(data=-1234.5678),
    'std_msgs/msg/Bool': msgs.Bool(data=True),
    'std_msgs/msg/String': msgs.String(data='CRC error on 0x1A3'),
    'sensor_msgs/msg/JointState': msgs.JointState(
        header=_header('f'), name=['alpha', 'y_e'], position=[0.25, 1.629],
        velocity=[], effort=[-3.5, 9.81]),
    'sensor_msgs/msg/Temperature': msgs.Temperature(header=_header('oil'), temperature=41.5,
                                                    variance=0.04),
    'geometry_msgs/msg/Vector3': msgs.Vector3(x=1.0, y=-2.0, z=3.5),
    'geometry_msgs/msg/Wrench': msgs.Wrench(force=msgs.Vector3(0.0, 0.0, 480.0),
                                            torque=msgs.Vector3(0.1, 0.2, 0.3)),
    'geometry_msgs/msg/WrenchStamped': msgs.WrenchStamped(
        header=_header('abc'), wrench=msgs.Wrench(force=msgs.Vector3(1.0, 2.0, 927.7))),
    'rosgraph_msgs/msg/Clock': msgs.Clock(clock=_time(12, 345)),
    'diagnostic_msgs/msg/KeyValue': msgs.KeyValue(key='overruns', value='3'),
    'diagnostic_msgs/msg/DiagnosticStatus': msgs.DiagnosticStatus(
        level=msgs.DiagnosticStatus.WARN, name='sim', message='late', hardware_id='hil1',
        values=[msgs.KeyValue('a', '1'), msgs.KeyValue('bb', '22')]),
    'diagnostic_msgs/msg/DiagnosticArray': msgs.DiagnosticArray(
        header=_header('x'), status=[
            msgs.DiagnosticStatus(level=msgs.DiagnosticStatus.OK, name='a'),
            msgs.DiagnosticStatus(level=msgs.DiagnosticStatus.ERROR, name='b', message='m',
                                  values=[msgs.KeyValue('k', 'v')])]),
}


def to_rosbags(value: object, ros_type: str) -> object:
    """Our IdlStruct instance -> the rosbags message of the same content."""
    cls = TYPESTORE.types[ros_type]
    _, fields = TYPESTORE.fielddefs[ros_type]
    kwargs = {}
    for name, (kind, spec) in fields:
        item = getattr(value, name)
        kwargs[name] = _convert_field(item, kind, spec)
    return cls(**kwargs)


def _convert_field(item: object, kind: object, spec: object) -> object:
    kind_name = getattr(kind, 'name', str(kind))
    if kind_name == 'NAME':
        return to_rosbags(item, spec)
    if kind_name == 'SEQUENCE':
        (sub_kind, sub_spec), _bound = spec
        sub_name = getattr(sub_kind, 'name', str(sub_kind))
        if sub_name == 'BASE' and sub_spec[0] not in ('string', 'wstring'):
            return np.array(item, dtype=np.dtype(sub_spec[0]))
        return [_convert_field(v, sub_kind, sub_spec) for v in item]
    return item


def from_rosbags(value: object, cls: type) -> object:
    """A rosbags message -> plain Python (lists for numpy arrays), for comparing with ours."""
    kwargs = {}
    for field in dataclasses.fields(cls):
        item = getattr(value, field.name)
        kwargs[field.name] = _plain(item, getattr(cls(), field.name))
    return cls(**kwargs)


def _plain(item: object, template: object) -> object:
    if isinstance(item, np.ndarray):
        return item.tolist()
    if dataclasses.is_dataclass(template):
        return from_rosbags(item, type(template))
    if isinstance(item, list):
        return [_plain(v, _element_template(v)) for v in item]
    return item


def _element_template(value: object) -> object:
    name = getattr(value, '__msgtype__', None)
    return msgs.MESSAGE_TYPES[name]() if name else value


@pytest.mark.parametrize('ros_type', sorted(SAMPLES))
def test_serialized_bytes_equal_rosbags_serialize_cdr(ros_type: str) -> None:
    ours = SAMPLES[ros_type].serialize()
    oracle = bytes(TYPESTORE.serialize_cdr(to_rosbags(SAMPLES[ros_type], ros_type), ros_type))
    assert ours == oracle


@pytest.mark.parametrize('ros_type', sorted(SAMPLES))
def test_rosbags_decodes_our_bytes_to_the_same_content(ros_type: str) -> None:
    decoded = TYPESTORE.deserialize_cdr(SAMPLES[ros_type].serialize(), ros_type)
    assert from_rosbags(decoded, msgs.MESSAGE_TYPES[ros_type]) == SAMPLES[ros_type]


@pytest.mark.parametrize('ros_type', sorted(SAMPLES))
def test_our_classes_decode_rosbags_bytes_to_the_same_content(ros_type: str) -> None:
    oracle = bytes(TYPESTORE.serialize_cdr(to_rosbags(SAMPLES[ros_type], ros_type), ros_type))
    assert msgs.MESSAGE_TYPES[ros_type].deserialize(oracle) == SAMPLES[ros_type]


@pytest.mark.parametrize('ros_type', sorted(msgs.MESSAGE_TYPES))
def test_field_order_and_names_follow_the_jazzy_definition(ros_type: str) -> None:
    _, fields = TYPESTORE.fielddefs[ros_type]
    assert msgs._fields(msgs.MESSAGE_TYPES[ros_type]) == [name for name, _ in fields]


@pytest.mark.parametrize('ros_type', sorted(msgs.MESSAGE_TYPES))
def test_type_hash_table_equals_rosbags_rihs01(ros_type: str) -> None:
    assert msgs.TYPE_HASHES[ros_type] == TYPESTORE.hash_rihs01(ros_type)


@pytest.mark.parametrize('ros_type', sorted(msgs.MESSAGE_TYPES))
def test_dds_type_name_follows_the_ros_convention(ros_type: str) -> None:
    pkg, _, name = ros_type.split('/')
    cls = msgs.MESSAGE_TYPES[ros_type]
    assert cls.__idl_typename__ == f'{pkg}.msg.dds_.{name}_'
    assert msgs.dds_type_name(ros_type) == f'{pkg}::msg::dds_::{name}_'
    assert msgs.ros_type_name(msgs.dds_type_name(ros_type)) == ros_type


def test_registry_holds_every_required_type_and_every_topic_type() -> None:
    required = {
        'builtin_interfaces/msg/Time', 'std_msgs/msg/Header', 'std_msgs/msg/Float64',
        'std_msgs/msg/Bool', 'std_msgs/msg/String', 'sensor_msgs/msg/JointState',
        'sensor_msgs/msg/Temperature', 'geometry_msgs/msg/Vector3', 'geometry_msgs/msg/Wrench',
        'geometry_msgs/msg/WrenchStamped', 'rosgraph_msgs/msg/Clock',
        'diagnostic_msgs/msg/KeyValue', 'diagnostic_msgs/msg/DiagnosticStatus',
        'diagnostic_msgs/msg/DiagnosticArray'}
    assert required <= set(msgs.MESSAGE_TYPES)
    assert {spec.type for spec in TOPICS} <= set(msgs.MESSAGE_TYPES)


def test_default_constructed_messages_serialize_like_rosbags_defaults() -> None:
    for ros_type, cls in msgs.MESSAGE_TYPES.items():
        oracle = bytes(TYPESTORE.serialize_cdr(to_rosbags(cls(), ros_type), ros_type))
        assert cls().serialize() == oracle, ros_type


def test_diagnostic_level_constants_match_the_msg_file() -> None:
    status = TYPESTORE.types['diagnostic_msgs/msg/DiagnosticStatus']
    for name in ('OK', 'WARN', 'ERROR', 'STALE'):
        assert getattr(msgs.DiagnosticStatus, name) == getattr(status, name)


@pytest.mark.parametrize('ros_type', sorted(msgs.FAST_CODEC_TYPES))
def test_fast_codec_equals_generic_cyclonedds_serializer_on_random_content(ros_type: str) -> None:
    rng = random.Random(ros_type)
    cls = msgs.MESSAGE_TYPES[ros_type]
    for _ in range(60):
        sample = _random_sample(cls, rng)
        fast = sample.serialize()
        assert fast == cls._generic_serialize(sample)
        assert fast == bytes(TYPESTORE.serialize_cdr(to_rosbags(sample, ros_type), ros_type))
        assert cls.deserialize(fast) == sample
        assert cls._generic_deserialize(fast) == sample


def _random_text(rng: random.Random) -> str:
    return ''.join(rng.choice('abcxyz_éü') for _ in range(rng.randint(0, 7)))


def _random_floats(rng: random.Random) -> list[float]:
    return [rng.uniform(-1e3, 1e3) for _ in range(rng.randint(0, 4))]


def _random_header(rng: random.Random) -> msgs.Header:
    return msgs.Header(stamp=msgs.Time(rng.randint(-2**31, 2**31 - 1), rng.randint(0, 2**32 - 1)),
                       frame_id=_random_text(rng))


def _random_sample(cls: type, rng: random.Random) -> object:
    if cls is msgs.JointState:
        return msgs.JointState(header=_random_header(rng),
                               name=[_random_text(rng) for _ in range(rng.randint(0, 3))],
                               position=_random_floats(rng), velocity=_random_floats(rng),
                               effort=_random_floats(rng))
    if cls is msgs.WrenchStamped:
        values = [rng.uniform(-1e4, 1e4) for _ in range(6)]
        return msgs.WrenchStamped(header=_random_header(rng), wrench=msgs.Wrench(
            force=msgs.Vector3(*values[:3]), torque=msgs.Vector3(*values[3:])))
    if cls is msgs.Temperature:
        return msgs.Temperature(header=_random_header(rng), temperature=rng.uniform(-40, 150),
                                variance=rng.uniform(0, 1))
    if cls is msgs.Float64:
        return msgs.Float64(data=rng.uniform(-1e9, 1e9))
    if cls is msgs.Bool:
        return msgs.Bool(data=rng.random() < 0.5)
    if cls is msgs.Clock:
        return msgs.Clock(clock=msgs.Time(rng.randint(0, 2**31 - 1), rng.randint(0, 999_999_999)))
    if cls is msgs.String:
        return msgs.String(data=_random_text(rng))
    if cls is msgs.DiagnosticArray:
        return msgs.DiagnosticArray(header=_random_header(rng), status=[
            msgs.DiagnosticStatus(
                level=rng.randint(0, 3), name=_random_text(rng), message=_random_text(rng),
                hardware_id=_random_text(rng),
                values=[msgs.KeyValue(key=_random_text(rng), value=_random_text(rng))
                        for _ in range(rng.randint(0, 4))])
            for _ in range(rng.randint(0, 3))])
    raise AssertionError(cls)


def test_fast_decoder_rejects_truncated_data_instead_of_inventing_content() -> None:
    data = SAMPLES['sensor_msgs/msg/JointState'].serialize()
    with pytest.raises(Exception):
        msgs.JointState.deserialize(data[:-9])
    diag = _random_sample(msgs.DiagnosticArray, random.Random(3))
    diag.status = diag.status or [msgs.DiagnosticStatus(name='x', values=[msgs.KeyValue('k', 'v')])]
    data = diag.serialize()
    for cut in (1, 5, len(data) // 2):
        with pytest.raises(Exception):
            msgs.DiagnosticArray.deserialize(data[:-cut])
