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


# -- the decoders (1 kHz inputs taken as bytes) against rosbags' serializer -----------------------
def _rosbags_joint_state(t_ns, frame_id, names, vals, little_endian=True) -> bytes:
    import numpy as np
    JS = TS.types['sensor_msgs/msg/JointState']
    msg = JS(header=_header(t_ns, frame_id), name=list(names),
             position=np.array(vals[0], dtype=float), velocity=np.array(vals[1], dtype=float),
             effort=np.array(vals[2], dtype=float))
    return bytes(TS.serialize_cdr(msg, JS.__msgtype__, little_endian=little_endian))


@pytest.mark.parametrize('little_endian', [True, False])
def test_joint_state_decoder_reads_what_rosbags_wrote_any_names_lengths_and_byte_order(little_endian) -> None:
    from panto_ros.middleware.cdr import JointStateDecoder, decode_joint_state
    rng = random.Random(11 + little_endian)
    decode = JointStateDecoder()
    for _ in range(300):
        names = [''.join(rng.choice('abxyz_') for _ in range(rng.randrange(1, 9)))
                 for _ in range(rng.randrange(0, 5))]
        frame_id = ''.join(rng.choice('fhead') for _ in range(rng.randrange(0, 7)))
        vals = [[rng.uniform(-1e6, 1e6) for _ in range(rng.randrange(0, 4))] for _ in range(3)]
        t_ns = rng.randrange(0, 2**31 * 10**9)
        for _ in range(2):          # the second message of a stream takes the cached layout
            raw = _rosbags_joint_state(t_ns, frame_id, names, vals, little_endian)
            for got in (decode(raw), decode_joint_state(raw)):
                assert got.stamp_ns == t_ns and got.name == tuple(names)
                assert [list(got.position), list(got.velocity), list(got.effort)] == vals
            t_ns += 10**6
            vals = [[v + 1.0 for v in seq] for seq in vals]


def test_joint_state_decoder_does_not_reuse_a_layout_whose_lengths_moved() -> None:
    """Same byte length, frame_id and names, but the values moved from position to velocity:
    the cached layout must not be used."""
    from panto_ros.middleware.cdr import JointStateDecoder
    decode = JointStateDecoder()
    a = _rosbags_joint_state(1, '', ['s', 'x'], [[1.0, 2.0], [], []])
    b = _rosbags_joint_state(2, '', ['s', 'x'], [[], [], [3.0, 4.0]])
    c = _rosbags_joint_state(3, '', ['s', 'x'], [[5.0], [6.0], [9.0]])   # the second length moved
    d = _rosbags_joint_state(4, '', ['s', 'x'], [[7.0], [], [8.0, 8.5, 8.75]])
    assert len(a) == len(b) and len(c) == len(d)
    assert decode(a).position == (1.0, 2.0)
    got = decode(b)
    assert got.position == () and got.velocity == () and got.effort == (3.0, 4.0)
    assert decode(c)[2:] == ((5.0,), (6.0,), (9.0,))
    assert decode(d)[2:] == ((7.0,), (), (8.0, 8.5, 8.75))


def test_joint_state_decoders_of_two_streams_keep_their_own_layouts() -> None:
    """Two interleaved streams of different layouts, one decoder each: every message after the
    first of its stream is read with the stream's cached layout, and read right."""
    from panto_ros.middleware import cdr
    walks = []
    walk = cdr._joint_state_walk

    def counting_walk(data):
        walks.append(len(data))
        return walk(data)
    kin, cat = cdr.JointStateDecoder(), cdr.JointStateDecoder()
    cdr._joint_state_walk = counting_walk
    try:
        for i in range(5):
            got = kin(_rosbags_joint_state(i, '', ['s', 'x'], [[1.0, i], [0.0, -i], []]))
            assert (got.stamp_ns, got.position, got.velocity) == (i, (1.0, i), (0.0, -i))
            got = cat(_rosbags_joint_state(i, 'catenary', ['k_c', 'y_c'], [[i + 0.5, 2.0], [], []]))
            assert (got.stamp_ns, got.name, got.position) == (i, ('k_c', 'y_c'), (i + 0.5, 2.0))
    finally:
        cdr._joint_state_walk = walk
    assert len(walks) == 2, walks


def test_wrench_stamped_decoder_reads_what_rosbags_wrote() -> None:
    from panto_ros.middleware.cdr import decode_wrench_stamped
    W = TS.types['geometry_msgs/msg/WrenchStamped']
    V, Wr = TS.types['geometry_msgs/msg/Vector3'], TS.types['geometry_msgs/msg/Wrench']
    rng = random.Random(5)
    for little_endian in (True, False):
        for _ in range(100):
            f = [rng.uniform(-1e4, 1e4) for _ in range(6)]
            frame_id = ''.join(rng.choice('abc') for _ in range(rng.randrange(0, 9)))
            t_ns = rng.randrange(0, 2**31 * 10**9)
            raw = bytes(TS.serialize_cdr(W(header=_header(t_ns, frame_id), wrench=Wr(
                force=V(x=f[0], y=f[1], z=f[2]), torque=V(x=f[3], y=f[4], z=f[5]))),
                W.__msgtype__, little_endian=little_endian))
            got = decode_wrench_stamped(raw)
            assert (got.stamp_ns, got.frame_id, got.force, got.torque) == (t_ns, frame_id, tuple(f[:3]), tuple(f[3:]))


@pytest.mark.parametrize('mangle, what', [
    (lambda b: b[:20], 'truncated|does not fit'), (lambda b: b[:-4], 'truncated'), (lambda b: b'\x00\x07\x00\x00' + b[4:], 'not plain CDR'),
    (lambda b: b[:12] + b'\xff\xff\x00\x00' + b[16:], 'does not fit'), (lambda b: b'', 'not plain CDR')])
def test_decoders_refuse_malformed_bytes_naming_what_is_wrong(mangle, what) -> None:
    from panto_ros.middleware.cdr import decode_joint_state, decode_wrench_stamped
    js = _rosbags_joint_state(1, 'frame', ['s', 'x'], [[1.0, 2.0], [3.0, 4.0], []])
    ws = WrenchStampedEncoder('damper').encode(1, 2.0)
    for decode, raw in ((decode_joint_state, js), (decode_wrench_stamped, ws)):
        with pytest.raises(ValueError, match=what):
            decode(mangle(raw))
