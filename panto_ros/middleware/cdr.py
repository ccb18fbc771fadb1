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
from typing import Iterable, Sequence

__all__ = ['JointStateEncoder', 'WrenchStampedEncoder', 'ClockEncoder', 'CDR_HEADER']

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
