"""The damper-bench CAN protocol: DBC codec, CRC-8, alive counters, receive checks.

The DBC (``config/bench.dbc``) owns every identifier, layout and scaling; this module adds what a
DBC cannot say: the CRC-8 and alive-counter rules, the plausibility checks on reception, and the
classification of every defect into a counted :class:`FrameFault`.  A malformed frame never turns
into a command or a measurement: :meth:`BenchCodec.decode` raises :class:`FrameError`, and
:class:`RxMonitor` turns that into a counter and returns ``None``.

Usage
-----
1. ``codec = BenchCodec.load()`` (or ``load_protocol(path)``): the DBC is read once per path with
   ``strict=True`` and cached; the file must declare ``VERSION "1"``.
2. Sending: ``data = codec.encode('HOST_CMD', {...}, counter=seq.next())`` fills the alive counter
   and the CRC; every value must be finite and within the DBC range, else :class:`FrameError`.
3. Receiving: ``monitor = RxMonitor(codec, accept={'BENCH_FB1', ...})``; for each
   ``can.Message``, ``frame = monitor.accept(msg)`` is a :class:`DecodedFrame` or ``None``
   (rejected and counted in ``monitor.counts``).

Protocol integrity rules (see docs/bench.md)
--------------------------------------------
* CRC-8/SAE-J1850: polynomial 0x1D, initial value 0xFF, final XOR 0xFF, no reflection
  (check value 0x4B for ``b'123456789'``), in byte 7, computed over the 2-byte big-endian
  data ID ``(PROTOCOL_VERSION << 11) | frame_id`` followed by bytes 0-6.  Including the
  identifier and the protocol version catches frames routed to the wrong identifier and peers
  speaking another protocol version.
* Alive counter: 4 bit in bits 48-51, +1 per frame of that identifier, modulo 16.  Receiver:
  increment 1 is OK; 2..``max_delta`` is accepted with ``delta - 1`` frames counted as lost;
  0 is a repeat (rejected); more than ``max_delta`` is a jump (rejected, and the receiver
  re-synchronises on it).  E-stop frames are not sequence-checked.
"""
from __future__ import annotations

from dataclasses import dataclass
import enum
import functools
import math
import os
from pathlib import Path
import sys
import threading
from typing import Any, Iterable, Mapping

import cantools

from panto_ros.errors import BenchInitializationError, BenchOperationError

#: Protocol version this code implements; must equal the DBC ``VERSION`` string.
PROTOCOL_VERSION = 1
#: Classic CAN payload length of every bench frame [byte].
FRAME_LENGTH = 8
#: Bit position / length of the alive counter and the CRC in every bench frame.
COUNTER_START, COUNTER_LENGTH = 48, 4
CRC_START, CRC_LENGTH = 56, 8
#: Counter modulus.
COUNTER_MODULO = 1 << COUNTER_LENGTH
#: Messages that are events: any frame on their identifier is an e-stop request.
ESTOP_MESSAGES = frozenset({'HOST_ESTOP', 'BENCH_ESTOP'})
#: Environment variable that overrides the DBC location.
DBC_ENV = 'PANTO_BENCH_DBC'

_DBC_NAME = 'bench.dbc'


class CmdMode(enum.IntEnum):
    """``CmdMode`` of HOST_CMD."""

    IDLE = 0
    ACTIVE = 1
    SAFE_STOP = 2


class BenchState(enum.IntEnum):
    """``BenchState`` of BENCH_FB1 / ``BenchHbState`` of BENCH_HEARTBEAT."""

    INIT = 0
    IDLE = 1
    ACTIVE = 2
    SAFE_STOP = 3
    ESTOP = 4


class HostState(enum.IntEnum):
    """``HostState`` of HOST_HEARTBEAT (the bridge state as seen by the bench)."""

    INACTIVE = 1
    RAMP = 2
    ACTIVE = 3
    SAFE_STOP = 4
    ESTOP = 5


class EstopReason(enum.IntEnum):
    """``HostEstopReason`` / ``BenchEstopReason`` (codes 1-3; meaning per sender, see the DBC)."""

    OPERATOR = 1
    FAULT = 2
    WATCHDOG_OR_HOST = 3


#: BENCH_FB2 fault bits, in bit order.
FAULT_SIGNALS = (
    'FltCmdTimeout', 'FltCmdInvalid', 'FltActivation', 'FltEndStop', 'FltForceLimit',
    'FltForceSensor', 'FltOverTemperature', 'FltEstop', 'FltFollowingError', 'FltHostRequest',
)


class FrameFault(str, enum.Enum):
    """Why a received frame was rejected (also the key of its counter)."""

    UNKNOWN_ID = 'unknown_id'
    UNEXPECTED_ID = 'unexpected_id'
    EXTENDED_ID = 'extended_id'
    REMOTE_FRAME = 'remote_frame'
    FD_FRAME = 'fd_frame'
    WRONG_LENGTH = 'wrong_length'
    BAD_CRC = 'bad_crc'
    OUT_OF_RANGE = 'out_of_range'
    COUNTER_REPEAT = 'counter_repeat'
    COUNTER_JUMP = 'counter_jump'
    NOT_FINITE = 'not_finite'
    ENCODE = 'encode'


class FrameError(BenchOperationError):
    """A frame could not be encoded, or a received frame is malformed.

    Attributes
    ----------
    fault : FrameFault
        The classification (also the counter key in :attr:`RxMonitor.counts`).
    frame_id : int or None
        The CAN identifier concerned.
    message : str or None
        The DBC message name, when the identifier is known.
    """

    def __init__(self, fault: FrameFault, detail: str, *, frame_id: int | None = None,
                 message: str | None = None) -> None:
        self.fault = fault
        self.detail = detail
        self.frame_id = frame_id
        self.message = message
        where = message if message is not None else (
            f'0x{frame_id:03X}' if frame_id is not None else '?')
        super().__init__(f'{fault.value} ({where}): {detail}')


@dataclass(frozen=True)
class DecodedFrame:
    """One accepted frame.

    Attributes
    ----------
    name : str
        DBC message name.
    frame_id : int
        11-bit identifier.
    signals : dict
        Physical signal values (SI units as in the DBC; enums as ``int``).
    counter : int
        Alive counter of the frame.
    timestamp : float
        Receive timestamp of the driver [s] (``can.Message.timestamp``; clock of the backend).
    lost : int
        Frames of this identifier missing before this one according to the alive counter.
    """

    name: str
    frame_id: int
    signals: dict[str, Any]
    counter: int
    timestamp: float = 0.0
    lost: int = 0


# --------------------------------------------------------------------------------------------
# CRC-8/SAE-J1850
# --------------------------------------------------------------------------------------------

CRC8_POLY = 0x1D
CRC8_INIT = 0xFF
CRC8_XOROUT = 0xFF


def _crc8_table(poly: int) -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte
        for _ in range(8):
            crc = ((crc << 1) ^ poly) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
        table.append(crc)
    return tuple(table)


_CRC8_TABLE = _crc8_table(CRC8_POLY)


def crc8_sae_j1850(data: bytes | bytearray | Iterable[int]) -> int:
    """CRC-8/SAE-J1850 (poly 0x1D, init 0xFF, xorout 0xFF, not reflected).

    Parameters
    ----------
    data : bytes
        The bytes to protect.

    Returns
    -------
    int
        The CRC, 0..255.  ``crc8_sae_j1850(b'123456789') == 0x4B``.
    """
    crc = CRC8_INIT
    table = _CRC8_TABLE
    for byte in data:
        crc = table[crc ^ byte]
    return crc ^ CRC8_XOROUT


def data_id(frame_id: int) -> int:
    """The 16-bit data ID that enters the CRC of frame ``frame_id``: version << 11 | id."""
    return (PROTOCOL_VERSION << 11) | (frame_id & 0x7FF)


@functools.lru_cache(maxsize=2048)
def _crc_after_data_id(frame_id: int) -> int:
    """CRC register after the two data-ID bytes (before the final XOR)."""
    did = data_id(frame_id)
    return _CRC8_TABLE[_CRC8_TABLE[CRC8_INIT ^ (did >> 8)] ^ (did & 0xFF)]


def frame_crc(frame_id: int, payload: bytes | bytearray) -> int:
    """CRC of a bench frame: over ``data_id(frame_id)`` (big endian) + bytes 0-6 of payload.

    Same result as ``crc8_sae_j1850(did.to_bytes(2, 'big') + payload[:7])``.
    """
    crc = _crc_after_data_id(frame_id)
    table = _CRC8_TABLE
    for i in range(CRC_START // 8):
        crc = table[crc ^ payload[i]]
    return crc ^ CRC8_XOROUT


# --------------------------------------------------------------------------------------------
# Alive counters
# --------------------------------------------------------------------------------------------


class AliveCounter:
    """Transmit-side alive counter of one identifier (0, 1, ..., 15, 0, ...)."""

    def __init__(self) -> None:
        self._value = COUNTER_MODULO - 1

    def next(self) -> int:
        """Advance and return the counter for the next frame."""
        self._value = (self._value + 1) % COUNTER_MODULO
        return self._value

    @property
    def value(self) -> int:
        """The counter of the last frame."""
        return self._value


class SequenceChecker:
    """Receive-side alive-counter check of one identifier (E2E-style).

    Parameters
    ----------
    max_delta : int
        Largest accepted increment (1 + the number of frames that may be lost in a row), 1..14.
    """

    def __init__(self, max_delta: int = 3) -> None:
        if not 1 <= max_delta < COUNTER_MODULO - 1:
            raise ValueError(f'max_delta = {max_delta!r}: must be 1..{COUNTER_MODULO - 2}')
        self.max_delta = max_delta
        self._last: int | None = None

    def reset(self) -> None:
        """Forget the last counter: the next frame is accepted as the first one."""
        self._last = None

    def check(self, counter: int) -> int:
        """Check ``counter`` against the previous accepted one.

        Returns
        -------
        int
            Frames lost before this one (0 when the increment is 1 or on the first frame).

        Raises
        ------
        FrameError
            ``COUNTER_REPEAT`` (same counter again) or ``COUNTER_JUMP`` (increment larger than
            ``max_delta``; the checker re-synchronises on this counter).
        """
        last = self._last
        if last is None:
            self._last = counter
            return 0
        delta = (counter - last) % COUNTER_MODULO
        if delta == 0:
            raise FrameError(FrameFault.COUNTER_REPEAT, f'counter {counter} repeated')
        if delta > self.max_delta:
            self._last = counter
            raise FrameError(FrameFault.COUNTER_JUMP,
                             f'counter {last} -> {counter} (increment {delta} > {self.max_delta})')
        self._last = counter
        return delta - 1


# --------------------------------------------------------------------------------------------
# The codec
# --------------------------------------------------------------------------------------------


def default_dbc_path() -> Path:
    """Locate ``bench.dbc``: ``$PANTO_BENCH_DBC``, the source tree, then installed share dirs.

    Raises
    ------
    BenchInitializationError
        If no candidate exists (the message lists every path tried).
    """
    candidates: list[Path] = []
    env = os.environ.get(DBC_ENV)
    if env:
        candidates.append(Path(env))
    here = Path(__file__).resolve()
    # source checkout: <repo>/panto_ros/bench/codec.py -> <repo>/config/bench.dbc
    candidates.append(here.parents[2] / 'config' / _DBC_NAME)
    # installed: <prefix>/lib/pythonX.Y/site-packages/panto_ros/bench -> <prefix>/share/...
    for parent in here.parents[2:6]:
        candidates.append(parent / 'share' / 'panto_ros' / 'config' / _DBC_NAME)
    candidates.append(Path(sys.prefix) / 'share' / 'panto_ros' / 'config' / _DBC_NAME)
    for path in candidates:
        if path.is_file():
            return path
    tried = ', '.join(str(p) for p in candidates)
    raise BenchInitializationError(f'{_DBC_NAME} not found; tried: {tried} '
                                   f'(set the dbc_path parameter or ${DBC_ENV})')


@dataclass(frozen=True)
class _MessageInfo:
    name: str
    frame_id: int
    message: Any  # cantools.database.can.Message
    counter_signal: str
    crc_signal: str
    ranges: tuple[tuple[str, float, float, frozenset[int] | None], ...]
    cycle_time_s: float | None


class BenchCodec:
    """Encode and decode bench frames by message and signal name (strict, CRC, counters).

    Create with :meth:`load` (cached per DBC path) rather than directly.

    Parameters
    ----------
    database : cantools.database.can.Database
        The loaded bench DBC.
    path : str
        Where it came from (for messages).

    Raises
    ------
    BenchInitializationError
        If the DBC does not follow the bench conventions (version, 8-byte standard frames,
        one ``*AliveCounter`` and one ``*Crc`` signal at the fixed positions).
    """

    def __init__(self, database: Any, path: str = '<memory>') -> None:
        self.database = database
        self.path = path
        version = (database.version or '').strip()
        if version != str(PROTOCOL_VERSION):
            raise BenchInitializationError(
                f'{path}: DBC VERSION {version!r} != protocol version {PROTOCOL_VERSION}')
        infos: dict[str, _MessageInfo] = {}
        for msg in database.messages:
            infos[msg.name] = self._inspect(msg, path)
        self._by_name = infos
        self._by_id = {info.frame_id: info for info in infos.values()}

    @staticmethod
    def _inspect(msg: Any, path: str) -> _MessageInfo:
        where = f'{path}: message {msg.name}'
        if msg.is_extended_frame or not 0 <= msg.frame_id <= 0x7FF:
            raise BenchInitializationError(f'{where}: only standard 11-bit identifiers allowed')
        if msg.length != FRAME_LENGTH:
            raise BenchInitializationError(f'{where}: length {msg.length} != {FRAME_LENGTH}')
        counters = [s for s in msg.signals if s.name.endswith('AliveCounter')]
        crcs = [s for s in msg.signals if s.name.endswith('Crc')]
        if len(counters) != 1 or len(crcs) != 1:
            raise BenchInitializationError(f'{where}: needs exactly one *AliveCounter and '
                                           f'one *Crc signal')
        ctr, crc = counters[0], crcs[0]
        for sig, start, length in ((ctr, COUNTER_START, COUNTER_LENGTH),
                                   (crc, CRC_START, CRC_LENGTH)):
            if (sig.start, sig.length, sig.byte_order, sig.is_signed) != (
                    start, length, 'little_endian', False):
                raise BenchInitializationError(
                    f'{where}: {sig.name} must be unsigned little-endian bits '
                    f'{start}..{start + length - 1}')
        ranges = []
        for sig in msg.signals:
            if sig is crc or sig is ctr:
                continue
            lo = -math.inf if sig.minimum is None else float(sig.minimum)
            hi = math.inf if sig.maximum is None else float(sig.maximum)
            tol = abs(float(sig.scale)) * 1e-6
            choices = frozenset(int(k) for k in sig.choices) if sig.choices else None
            ranges.append((sig.name, lo - tol, hi + tol, choices))
        cycle = msg.cycle_time
        return _MessageInfo(
            name=msg.name, frame_id=msg.frame_id, message=msg, counter_signal=ctr.name,
            crc_signal=crc.name, ranges=tuple(ranges),
            cycle_time_s=None if not cycle else cycle / 1000.0)

    # ---- construction ----------------------------------------------------------------------

    @classmethod
    def load(cls, path: str | os.PathLike[str] | None = None) -> BenchCodec:
        """The codec of the DBC at ``path`` (default :func:`default_dbc_path`), loaded once.

        Raises
        ------
        BenchInitializationError
            If the file is missing, unparsable, or violates the bench conventions.
        """
        resolved = Path(path) if path else default_dbc_path()
        return _load_cached(str(resolved.resolve()))

    # ---- look-up ---------------------------------------------------------------------------

    def frame_id(self, name: str) -> int:
        """The identifier of message ``name``."""
        return self._info(name).frame_id

    def name_of(self, frame_id: int) -> str | None:
        """The message name of ``frame_id``, or ``None`` if unknown."""
        info = self._by_id.get(frame_id)
        return None if info is None else info.name

    def cycle_time_s(self, name: str) -> float | None:
        """``GenMsgCycleTime`` of message ``name`` [s], ``None`` for event messages."""
        return self._info(name).cycle_time_s

    def signal_range(self, message: str, signal: str) -> tuple[float, float]:
        """``(minimum, maximum)`` of a signal as declared in the DBC (physical units)."""
        sig = self._info(message).message.get_signal_by_name(signal)
        return float(sig.minimum), float(sig.maximum)

    def signal_scale(self, message: str, signal: str) -> float:
        """Resolution (scale factor) of a signal (physical units per bit)."""
        return float(self._info(message).message.get_signal_by_name(signal).scale)

    def _info(self, name: str) -> _MessageInfo:
        try:
            return self._by_name[name]
        except KeyError:
            raise KeyError(f'no message {name!r} in {self.path}') from None

    # ---- encode / decode -------------------------------------------------------------------

    def encode(self, name: str, signals: Mapping[str, float | int], counter: int) -> bytes:
        """Encode message ``name`` with alive counter ``counter`` and its CRC.

        Parameters
        ----------
        name : str
            DBC message name.
        signals : mapping
            Every payload signal (all but the counter and CRC), physical units.
        counter : int
            Alive counter, 0..15.

        Returns
        -------
        bytes, length 8

        Raises
        ------
        FrameError
            ``NOT_FINITE`` for a NaN/inf value, ``OUT_OF_RANGE`` for a value outside the DBC
            range, ``ENCODE`` for missing/unknown signals.  Nothing is encoded in these cases.
        """
        info = self._info(name)
        for key, value in signals.items():
            if isinstance(value, float) and not math.isfinite(value):
                raise FrameError(FrameFault.NOT_FINITE, f'{key} = {value!r}',
                                 frame_id=info.frame_id, message=name)
        for sig_name, lo, hi, _choices in info.ranges:
            value = signals.get(sig_name)
            if value is not None and not lo <= value <= hi:
                raise FrameError(FrameFault.OUT_OF_RANGE, f'{sig_name} = {value!r} outside '
                                 f'[{lo:.9g}, {hi:.9g}]', frame_id=info.frame_id, message=name)
        if not 0 <= counter < COUNTER_MODULO:
            raise FrameError(FrameFault.ENCODE, f'counter {counter!r} outside 0..15',
                             frame_id=info.frame_id, message=name)
        data = dict(signals)
        data[info.counter_signal] = counter
        data[info.crc_signal] = 0
        try:
            raw = bytearray(info.message.encode(data, scaling=True, padding=False, strict=True))
        except (cantools.database.EncodeError, KeyError, TypeError, ValueError) as err:
            raise FrameError(FrameFault.ENCODE, str(err), frame_id=info.frame_id,
                             message=name) from err
        raw[CRC_START // 8] = frame_crc(info.frame_id, raw)
        return bytes(raw)

    def decode(self, frame_id: int, data: bytes | bytearray, *, is_extended_id: bool = False,
               is_remote_frame: bool = False, is_fd: bool = False,
               timestamp: float = 0.0) -> DecodedFrame:
        """Check and decode one received frame (stateless: no counter check).

        Parameters
        ----------
        frame_id : int
            Arbitration identifier.
        data : bytes
            Payload.
        is_extended_id, is_remote_frame, is_fd : bool
            Frame flags (bench frames are standard, data, classic CAN).
        timestamp : float
            Receive timestamp [s], copied into the result.

        Returns
        -------
        DecodedFrame
            With ``lost = 0``.

        Raises
        ------
        FrameError
            ``UNKNOWN_ID``, ``EXTENDED_ID``, ``REMOTE_FRAME``, ``FD_FRAME``, ``WRONG_LENGTH``,
            ``BAD_CRC`` or ``OUT_OF_RANGE`` (a value outside the DBC range or an undefined
            enumeration value).
        """
        info = self._by_id.get(frame_id)
        if is_extended_id:
            raise FrameError(FrameFault.EXTENDED_ID, 'bench frames use 11-bit identifiers',
                             frame_id=frame_id, message=None if info is None else info.name)
        if info is None:
            raise FrameError(FrameFault.UNKNOWN_ID, 'identifier not in the bench DBC',
                             frame_id=frame_id)
        if is_remote_frame:
            raise FrameError(FrameFault.REMOTE_FRAME, 'remote frames are not used',
                             frame_id=frame_id, message=info.name)
        if is_fd:
            raise FrameError(FrameFault.FD_FRAME, 'CAN FD frames are not used',
                             frame_id=frame_id, message=info.name)
        if len(data) != FRAME_LENGTH:
            raise FrameError(FrameFault.WRONG_LENGTH, f'{len(data)} bytes, {FRAME_LENGTH} expected',
                             frame_id=frame_id, message=info.name)
        crc = frame_crc(frame_id, data)
        if crc != data[CRC_START // 8]:
            raise FrameError(FrameFault.BAD_CRC,
                             f'CRC 0x{data[CRC_START // 8]:02X}, computed 0x{crc:02X}',
                             frame_id=frame_id, message=info.name)
        values = info.message.decode(bytes(data), decode_choices=False, scaling=True)
        for sig_name, lo, hi, choices in info.ranges:
            value = values[sig_name]
            if not lo <= value <= hi or (choices is not None and int(value) not in choices):
                raise FrameError(FrameFault.OUT_OF_RANGE, f'{sig_name} = {value!r}',
                                 frame_id=frame_id, message=info.name)
        counter = int(values.pop(info.counter_signal))
        values.pop(info.crc_signal)
        return DecodedFrame(name=info.name, frame_id=frame_id, signals=values, counter=counter,
                            timestamp=timestamp)


@functools.lru_cache(maxsize=8)
def _load_cached(path: str) -> BenchCodec:
    try:
        database = cantools.database.load_file(path, database_format='dbc', strict=True)
    except (OSError, cantools.database.UnsupportedDatabaseFormatError, ValueError) as err:
        raise BenchInitializationError(f'cannot load bench DBC {path}: {err}') from err
    return BenchCodec(database, path)


def load_protocol(path: str | os.PathLike[str] | None = None) -> BenchCodec:
    """Shorthand for :meth:`BenchCodec.load`."""
    return BenchCodec.load(path)


# --------------------------------------------------------------------------------------------
# Receive monitoring
# --------------------------------------------------------------------------------------------

#: Linux SocketCAN error-class bits in the identifier of an error frame (linux/can/error.h).
CAN_ERR_BUSOFF = 0x00000040
CAN_ERR_RESTARTED = 0x00000100

#: Every counter :class:`RxMonitor` keeps.
RX_COUNTERS = (
    'frames', 'accepted', 'lost_frames', 'error_frames', 'bus_off', 'restarted',
    *(f.value for f in FrameFault if f not in (FrameFault.NOT_FINITE, FrameFault.ENCODE)),
)


class RxMonitor:
    """Checks every received frame and counts every defect; only good frames come out.

    Not thread-safe: call :meth:`accept` from one thread (the control loop).

    Parameters
    ----------
    codec : BenchCodec
        The protocol.
    accept : iterable of str
        Message names this receiver expects (others count as ``unexpected_id``).
    max_counter_delta : int
        See :class:`SequenceChecker`.

    Attributes
    ----------
    counts : dict of str to int
        Counters, keys :data:`RX_COUNTERS`.
    last_fault : str or None
        Text of the last rejection (for status reporting).
    bus_off : bool
        ``True`` between a bus-off error frame and a restart (or the next good frame).
    """

    def __init__(self, codec: BenchCodec, accept: Iterable[str], max_counter_delta: int = 3
                 ) -> None:
        self.codec = codec
        self.accepted_names = frozenset(accept)
        unknown = self.accepted_names - set(codec._by_name)
        if unknown:
            raise ValueError(f'messages {sorted(unknown)} not in {codec.path}')
        self._seq = {name: SequenceChecker(max_counter_delta) for name in self.accepted_names
                     if name not in ESTOP_MESSAGES}
        self._estop_ids = frozenset(codec.frame_id(n) for n in self.accepted_names
                                    if n in ESTOP_MESSAGES)
        self.counts: dict[str, int] = dict.fromkeys(RX_COUNTERS, 0)
        self.per_message_lost: dict[str, int] = dict.fromkeys(self._seq, 0)
        self.last_fault: str | None = None
        self.bus_off = False
        self._estop_requests = 0

    def reset_sequences(self) -> None:
        """Forget all alive counters (e.g. after a reconnect)."""
        for seq in self._seq.values():
            seq.reset()

    def take_estop_request(self) -> bool:
        """``True`` (once) if any frame arrived on an accepted e-stop identifier since last call.

        Fail-safe: this includes frames rejected for CRC, length or range.
        """
        pending = self._estop_requests > 0
        self._estop_requests = 0
        return pending

    def _reject(self, err: FrameError) -> None:
        self.counts[err.fault.value] += 1
        self.last_fault = str(err)

    def accept(self, msg: Any) -> DecodedFrame | None:
        """Check one ``can.Message``; return it decoded, or ``None`` if rejected (counted).

        Parameters
        ----------
        msg : can.Message
            As delivered by the bus (``arbitration_id``, ``data``, ``dlc``, flags,
            ``timestamp``).

        Returns
        -------
        DecodedFrame or None
        """
        counts = self.counts
        counts['frames'] += 1
        if getattr(msg, 'is_error_frame', False):
            counts['error_frames'] += 1
            err_class = int(msg.arbitration_id)
            if err_class & CAN_ERR_BUSOFF:
                counts['bus_off'] += 1
                self.bus_off = True
                self.last_fault = 'bus-off error frame'
            if err_class & CAN_ERR_RESTARTED:
                counts['restarted'] += 1
                self.bus_off = False
            return None
        frame_id = int(msg.arbitration_id)
        is_estop_id = frame_id in self._estop_ids and not msg.is_extended_id
        if is_estop_id:
            self._estop_requests += 1
        data = bytes(msg.data)
        if msg.dlc != len(data):
            self._reject(FrameError(FrameFault.WRONG_LENGTH,
                                    f'dlc {msg.dlc} != {len(data)} data bytes', frame_id=frame_id))
            return None
        try:
            frame = self.codec.decode(frame_id, data, is_extended_id=bool(msg.is_extended_id),
                                      is_remote_frame=bool(msg.is_remote_frame),
                                      is_fd=bool(getattr(msg, 'is_fd', False)),
                                      timestamp=float(msg.timestamp or 0.0))
        except FrameError as err:
            self._reject(err)
            return None
        if frame.name not in self.accepted_names:
            self._reject(FrameError(FrameFault.UNEXPECTED_ID, 'not a message for this receiver',
                                    frame_id=frame_id, message=frame.name))
            return None
        seq = self._seq.get(frame.name)
        lost = 0
        if seq is not None:
            try:
                lost = seq.check(frame.counter)
            except FrameError as err:
                self._reject(FrameError(err.fault, err.detail, frame_id=frame_id,
                                        message=frame.name))
                return None
        if lost:
            counts['lost_frames'] += lost
            self.per_message_lost[frame.name] += lost
        counts['accepted'] += 1
        self.bus_off = False
        if lost:
            return DecodedFrame(frame.name, frame.frame_id, frame.signals, frame.counter,
                                frame.timestamp, lost)
        return frame


class TxCounters:
    """Thread-safe alive counters for every transmitted message (one per identifier)."""

    def __init__(self, names: Iterable[str]) -> None:
        self._counters = {name: AliveCounter() for name in names}
        self._lock = threading.Lock()

    def next(self, name: str) -> int:
        """Advance and return the counter for the next frame of ``name``."""
        with self._lock:
            return self._counters[name].next()

    def peek(self, name: str) -> int:
        """The counter the next frame of ``name`` will carry (not consumed)."""
        with self._lock:
            return (self._counters[name].value + 1) % COUNTER_MODULO

    def commit(self, name: str, value: int) -> None:
        """Consume ``value`` (from :meth:`peek`) once the frame was encoded."""
        with self._lock:
            counter = self._counters[name]
            if (counter.value + 1) % COUNTER_MODULO != value:
                raise ValueError(f'{name}: counter {value} is not the next one')
            counter.next()
