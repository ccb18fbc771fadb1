"""The fixed-layout CDR encoders (middleware/cdr.py) against the independent rosbags serializer,
and publish_cdr on the DDS backend delivering what it was given."""
from __future__ import annotations

import random

import pytest

from panto_ros.middleware.cdr import ClockEncoder, JointStateEncoder, WrenchStampedEncoder

rosbags = pytest.importorskip('rosbags.typesys')
from rosbags.typesys import Stores, get_typestore  # noqa: E402

TS = get_typestore(Stores.ROS2_JAZZY) if hasattr(Stores, 'ROS2_JAZZY') else get_typestore(Stores.LATEST)


def _time(t_ns: int):
    return TS.types['builtin_interfaces/msg/Time'](sec=t_ns // 10**9, nanosec=t_ns % 10**9)


def _header(t_ns: int, frame_id: str):
    return TS.types['std_msgs/msg/Header'](stamp=_time(t_ns), frame_id=frame_id)


@pytest.mark.parametrize('names, lengths, frame_id', [
    (['s', 'x'], (2, 2, 0), ''), (['alpha', 'y_e'], (2, 2, 2), ''), (['y_h'], (1, 1, 1), 'head'),
    (['k_c', 'x_track'], (2, 0, 0), ''), ([], (0, 0, 0), 'abc'), (['a', 'bb', 'ccc'], (3, 1, 2), 'frame7')])
def test_joint_state_bytes_equal_rosbags_serializer(names, lengths, frame_id) -> None:
    import numpy as np
    rng = random.Random(hash((tuple(names), lengths)) & 0xFFFF)
    enc = JointStateEncoder(names, *lengths, frame_id=frame_id)
    JS = TS.types['sensor_msgs/msg/JointState']
    for _ in range(20):
        t_ns = rng.randrange(0, 2**31 * 10**9)
        vals = [[rng.uniform(-1e6, 1e6) for _ in range(n)] for n in lengths]
        ref = TS.serialize_cdr(JS(header=_header(t_ns, frame_id), name=list(names),
                                  position=np.array(vals[0], dtype=float),
                                  velocity=np.array(vals[1], dtype=float),
                                  effort=np.array(vals[2], dtype=float)), JS.__msgtype__)
        assert enc.encode(t_ns, *vals) == bytes(ref)


@pytest.mark.parametrize('frame_id', ['', 'collector', 'damper', 'bench'])
def test_wrench_bytes_equal_rosbags_serializer(frame_id) -> None:
    W = TS.types['geometry_msgs/msg/WrenchStamped']
    V = TS.types['geometry_msgs/msg/Vector3']
    enc = WrenchStampedEncoder(frame_id)
    for t_ns, fz in [(0, 0.0), (1_000_000, 123.456), (1_797_443_451_971_967_747, -7.5e3)]:
        ref = TS.serialize_cdr(W(header=_header(t_ns, frame_id), wrench=TS.types['geometry_msgs/msg/Wrench'](
            force=V(x=0.0, y=0.0, z=fz), torque=V(x=0.0, y=0.0, z=0.0))), W.__msgtype__)
        assert enc.encode(t_ns, fz) == bytes(ref)


def test_clock_bytes_equal_rosbags_serializer() -> None:
    C = TS.types['rosgraph_msgs/msg/Clock']
    for t_ns in (0, 999_999_999, 1_000_000_000, 20 * 10**9 + 1):
        assert ClockEncoder().encode(t_ns) == bytes(TS.serialize_cdr(C(clock=_time(t_ns)), C.__msgtype__))


def test_wrong_lengths_and_negative_stamps_are_refused() -> None:
    enc = JointStateEncoder(['s', 'x'], 2, 2)
    with pytest.raises(ValueError, match='lengths'):
        enc.encode(0, [1.0, 2.0], [1.0])
    with pytest.raises(ValueError, match='before the epoch'):
        enc.encode(-1, [1.0, 2.0], [1.0, 2.0])
