"""Fixed-layout CDR encoders for the messages a 1 kHz loop publishes every cycle.

A JointState whose joint names never change, a WrenchStamped with one force component and a
Clock have the same CDR layout in every cycle: only the stamp and the numbers change. Each
encoder here computes that layout once (alignment, string and sequence lengths, padding) and
then serializes a cycle's message with one ``struct.pack`` call -- plain CDR (XCDR1, little
endian) with its 4-byte encapsulation header, the bytes rmw_cyclonedds sends and a rosbag2
MCAP stores. :meth:`panto_ros.middleware.base.Publisher.publish_cdr` sends them.

Why: measured on this VM with rclpy, publishing a JointState message object costs 44 us of CPU
(conversion to C and serialization in rmw), the same message as bytes from these encoders
~8 us; on the DDS backend the generic codec (:mod:`panto_ros.middleware.msgs`) costs 20-27 us.
With five such messages per cycle in sim_node that is 0.1-0.2 ms of each 1 ms period.

Pure Python (``struct``): no middleware import, usable by either backend.
``test/test_middleware_cdr.py`` checks every encoder against the independent ``rosbags``
serializer.
"""
from __future__ import annotations

import struct
from typing import Iterable, NamedTuple, Sequence

__all__ = ['JointStateEncoder', 'WrenchStampedEncoder', 'ClockEncoder', 'CDR_HEADER',
           'JointStateView', 'WrenchStampedView', 'decode_joint_state', 'decode_wrench_stamped']

#: Encapsulation header of plain little-endian CDR (CDR_LE, options 0).
CDR_HEADER = b'\x00\x01\x00\x00'

_NS_PER_S = 1_000_000_000


class _Layout:
    """Builds a struct format: constant byte runs and variable fields, with CDR alignment.

    Offsets count from the end of the encapsulation header, as CDR alignment does.
    """

    def __init__(self) -> None:
        self.fmt = ['<']
        self.slots: list[bytes | None] = []     # constant bytes, or None for a variable field
        self.offset = 0
        self._pending = bytearray(CDR_HEADER)

    def _flush(self) -> None:
        if self._pending:
            self.fmt.append(f'{len(self._pending)}s')
            self.slots.append(bytes(self._pending))
            self._pending = bytearray()

    def align(self, n: int) -> None:
        self.raw(b'\0' * ((-self.offset) % n))

    def raw(self, data: bytes) -> None:
        self._pending += data
        self.offset += len(data)

    def u32(self, value: int) -> None:
        self.align(4)
        self.raw(struct.pack('<I', value))

    def string(self, text: str) -> None:
        data = text.encode('utf-8') + b'\0'
        self.u32(len(data))
        self.raw(data)

    def var(self, code: str, size: int) -> None:
        self.align(size)
        self._flush()
        self.fmt.append(code)
        self.slots.append(None)
        self.offset += size

    def const_f64(self, value: float) -> None:
        self.align(8)
        self.raw(struct.pack('<d', value))

    def stamp(self) -> None:
        self.var('i', 4)      # builtin_interfaces/Time.sec
        self.var('I', 4)      # .nanosec

    def f64_seq(self, n: int) -> None:
        self.u32(n)
        for _ in range(n):
            self.var('d', 8)

    def build(self) -> tuple[struct.Struct, list[bytes | None]]:
        self._flush()
        return struct.Struct(''.join(self.fmt)), self.slots


def _split_ns(t_ns: int) -> tuple[int, int]:
    if t_ns < 0:
        raise ValueError(f'stamp {t_ns} ns is before the epoch')
    return divmod(int(t_ns), _NS_PER_S)


class _Encoder:
    _struct: struct.Struct
    _slots: list[bytes | None]

    def _pack(self, values: Sequence[float | int]) -> bytes:
        it = iter(values)
        try:
            return self._struct.pack(*[next(it) if s is None else s for s in self._slots])
        except StopIteration:
            raise ValueError(f'{type(self).__name__}: too few values') from None


class JointStateEncoder(_Encoder):
    """sensor_msgs/msg/JointState with fixed joint names and fixed sequence lengths.

    Parameters
    ----------
    names : sequence of str
        ``name`` of every message.
    n_position, n_velocity, n_effort : int
        Lengths of the three sequences (0 = empty).
    frame_id : str
        ``header.frame_id``.
    """

    def __init__(self, names: Sequence[str], n_position: int, n_velocity: int = 0,
                 n_effort: int = 0, frame_id: str = '') -> None:
        lay = _Layout()
        lay.stamp()
        lay.string(frame_id)
        lay.u32(len(names))
        for name in names:
            lay.string(name)
        self.lengths = (int(n_position), int(n_velocity), int(n_effort))
        for n in self.lengths:
            lay.f64_seq(n)
        self._struct, self._slots = lay.build()

    def encode(self, t_ns: int, position: Iterable[float], velocity: Iterable[float] = (),
               effort: Iterable[float] = ()) -> bytes:
        """CDR bytes (with the encapsulation header) of one message stamped ``t_ns`` [ns]."""
        sec, nsec = _split_ns(t_ns)
        pos, vel, eff = tuple(position), tuple(velocity), tuple(effort)
        if (len(pos), len(vel), len(eff)) != self.lengths:
            raise ValueError(f'JointState lengths {(len(pos), len(vel), len(eff))}, '
                             f'encoder built for {self.lengths}')
        return self._pack((sec, nsec, *pos, *vel, *eff))


class WrenchStampedEncoder(_Encoder):
    """geometry_msgs/msg/WrenchStamped with only ``wrench.force.z`` set [N] (the rest 0)."""

    def __init__(self, frame_id: str = '') -> None:
        lay = _Layout()
        lay.stamp()
        lay.string(frame_id)
        lay.const_f64(0.0)        # force.x
        lay.const_f64(0.0)        # force.y
        lay.var('d', 8)           # force.z
        for _ in range(3):
            lay.const_f64(0.0)    # torque
        self._struct, self._slots = lay.build()

    def encode(self, t_ns: int, fz: float) -> bytes:
        sec, nsec = _split_ns(t_ns)
        return self._pack((sec, nsec, float(fz)))


class ClockEncoder(_Encoder):
    """rosgraph_msgs/msg/Clock."""

    def __init__(self) -> None:
        lay = _Layout()
        lay.stamp()
        self._struct, self._slots = lay.build()

    def encode(self, t_ns: int) -> bytes:
        return self._pack(_split_ns(t_ns))


# -- decoders: the 1 kHz inputs, taken as bytes -------------------------------------------------
# rclpy turns a taken message into Python objects in C: measured on this VM 36 us for a
# JointState and 53 us for a WrenchStamped (``rclpy.serialization.deserialize_message``, 20 000
# calls), on each hop of sim_node's round trip -- the difference between rclpy's round trip and
# the DDS backend's (0.08-0.13 ms at the median).  The readers below parse plain CDR (XCDR1, either
# byte order) with ``struct`` in a few microseconds; they are general (any names, lengths and
# frame_id), not fixed-layout.  ``test/test_middleware_cdr.py`` checks them against rosbags.
# Malformed bytes rarely get this far: Cyclone normalizes the CDR of a typed topic on write and
# on receive (writing a truncated JointState was refused with DDS_RETCODE_BAD_PARAMETER), so the
# decoders' errors are a second line; the nodes log them and answer nothing for that sample.


class JointStateView(NamedTuple):
    """The fields of a sensor_msgs/msg/JointState that the nodes read; stamp [ns]."""

    stamp_ns: int
    name: tuple[str, ...]
    position: tuple[float, ...]
    velocity: tuple[float, ...]
    effort: tuple[float, ...]


class WrenchStampedView(NamedTuple):
    """A geometry_msgs/msg/WrenchStamped: stamp [ns], force and torque (x, y, z) [N, N m]."""

    stamp_ns: int
    frame_id: str
    force: tuple[float, float, float]
    torque: tuple[float, float, float]


def _reader(data: bytes | memoryview, what: str) -> tuple[str, memoryview]:
    """Byte order of an XCDR1 payload ('<' or '>') and the payload after the 4-byte header."""
    buf = memoryview(data)
    if len(buf) < 4 or buf[0] != 0 or buf[1] not in (0, 1):
        kind = bytes(buf[:2]).hex() if len(buf) >= 2 else 'none'
        raise ValueError(f'{what}: not plain CDR (encapsulation {kind}; XCDR1 big or little '
                         'endian expected)')
    return ('<' if buf[1] == 1 else '>'), buf[4:]


def _header(e: str, body: memoryview, what: str) -> tuple[int, str, int]:
    """(stamp [ns], frame_id, offset after it) of a std_msgs/Header at the start of ``body``."""
    sec, nsec, n = struct.unpack_from(e + 'iII', body, 0)
    end = 12 + n
    if n == 0 or end > len(body):
        raise ValueError(f'{what}: frame_id length {n} does not fit the {len(body)}-byte payload')
    frame = bytes(body[12:end - 1]).decode('utf-8', errors='replace')
    return sec * _NS_PER_S + nsec, frame, end


def decode_wrench_stamped(data: bytes | memoryview) -> WrenchStampedView:
    """geometry_msgs/msg/WrenchStamped from its CDR bytes (with the encapsulation header).

    Raises
    ------
    ValueError
        Not XCDR1, or truncated.
    """
    what = 'WrenchStamped'
    e, body = _reader(data, what)
    try:
        t_ns, frame, off = _header(e, body, what)
        off += (-off) % 8
        v = struct.unpack_from(e + '6d', body, off)
    except struct.error as err:
        raise ValueError(f'{what}: truncated ({len(body)}-byte payload): {err}') from None
    return WrenchStampedView(t_ns, frame, v[:3], v[3:])


def decode_joint_state(data: bytes | memoryview) -> JointStateView:
    """sensor_msgs/msg/JointState from its CDR bytes (with the encapsulation header).

    The general reader; a 1 kHz stream keeps a :class:`JointStateDecoder` of its own.

    Raises
    ------
    ValueError
        Not XCDR1, or truncated.
    """
    return _joint_state_walk(bytes(data))[0]


class JointStateDecoder:
    """:func:`decode_joint_state` for one stream: the layout of its last message is kept.

    A message with the same length, encapsulation, frame_id and names (a 1 kHz stream) is read
    with one ``struct.unpack_from`` (~5 us here instead of ~15 us for the general walk), its
    sequence lengths checked in it. One per subscription: two streams of different layouts
    sharing a cache would each fall back to the walk on every message.
    """

    __slots__ = ('_layout',)

    def __init__(self) -> None:
        self._layout: _JointStateLayout | None = None

    def __call__(self, data: bytes | memoryview) -> JointStateView:
        data = bytes(data)
        c = self._layout
        if (c is not None and len(data) == c.size and data[:4] == c.encapsulation
                and data[12:c.names_end] == c.frame_and_names):
            v = c.unpacker.unpack_from(data, 0)
            if (v[c.at[0]], v[c.at[1]], v[c.at[2]]) == c.lengths:
                s = c.seqs
                return JointStateView(v[0] * _NS_PER_S + v[1], c.names, v[s[0]], v[s[1]], v[s[2]])
        view, self._layout = _joint_state_walk(data)
        return view


class _JointStateLayout(NamedTuple):
    """What :class:`JointStateDecoder` checks and reads of a stream's messages: byte length,
    encapsulation, the names' end in the bytes, the bytes from the frame_id length to there,
    one struct of stamp, sequence lengths and values (padding skipped), where the three lengths
    are in its tuple, their values, the slices of the three sequences, and the names."""

    size: int
    encapsulation: bytes
    names_end: int
    frame_and_names: bytes
    unpacker: struct.Struct
    at: tuple[int, int, int]
    lengths: tuple[int, int, int]
    seqs: tuple[slice, slice, slice]
    names: tuple[str, ...]


def _joint_state_walk(data: bytes) -> tuple[JointStateView, _JointStateLayout]:
    """The general reader, and the layout that lets the next message of the stream skip it."""
    what = 'JointState'
    e, body = _reader(data, what)
    try:
        t_ns, _frame, off = _header(e, body, what)
        off += (-off) % 4
        (count,) = struct.unpack_from(e + 'I', body, off)
        off += 4
        names = []
        for _ in range(count):
            off += (-off) % 4
            (n,) = struct.unpack_from(e + 'I', body, off)
            if n == 0 or off + 4 + n > len(body):
                raise ValueError(f'{what}: a joint name of length {n} does not fit')
            names.append(bytes(body[off + 4:off + 3 + n]).decode('utf-8', errors='replace'))
            off += 4 + n
        names_end = 4 + off                  # in ``data`` (after the encapsulation header)
        # one struct over ``data``: the stamp, then each sequence's length and values, with the
        # bytes between them (frame_id, names, alignment) as padding
        fmt, pos, item = [e, '4xiI'], 12, 2      # pos: bytes covered; item: tuple index
        seqs, lengths, at, slices = [], [], [], []
        for _ in range(3):
            off += (-off) % 4
            (n,) = struct.unpack_from(e + 'I', body, off)
            fmt.append(f'{4 + off - pos}xI')
            pos, off = 8 + off, off + 4
            at.append(item)
            item += 1
            lengths.append(n)
            if n:
                off += (-off) % 8
                seqs.append(struct.unpack_from(f'{e}{n}d', body, off))
                fmt.append(f'{4 + off - pos}x{n}d')
                pos, off = 4 + off + 8 * n, off + 8 * n
            else:
                seqs.append(())
            slices.append(slice(item, item + n))
            item += n
    except struct.error as err:
        raise ValueError(f'{what}: truncated ({len(body)}-byte payload): {err}') from None
    layout = _JointStateLayout(len(data), data[:4], names_end, data[12:names_end],
                               struct.Struct(''.join(fmt)), tuple(at), tuple(lengths),
                               tuple(slices), tuple(names))
    return JointStateView(t_ns, tuple(names), *seqs), layout
