"""recorder_node: record panto_ros topics into a rosbag2 (MCAP) bag, ``ros2 bag record``-style.

The node subscribes to every topic of parameter ``topics`` (default: the whole topic table of
:mod:`panto_ros.middleware.topics`, ``/clock`` included) with QoS compatible with the
publishers' (reliable, deep queue), receives the serialized CDR bytes without decoding them,
and writes them with ``rosbags`` into a new MCAP bag (rosbag2 metadata version 9, the Jazzy
format) in arrival order, with the receive time as log time.  SIGINT and SIGTERM end the
recording cleanly: the bag is closed (MCAP summary and ``metadata.yaml`` written) before the
process exits, so nothing received is lost.

Crash safety: the open MCAP chunk is closed and the file flushed every
``flush_interval_s`` (0.25 s, :data:`panto_ros.analysis.bagtools.FLUSH_INTERVAL_S`) of wall
time, so after a SIGKILL every message older than that is in complete chunks on disk;
``panto bag recover`` rebuilds the index and ``metadata.yaml``
(:mod:`panto_ros.analysis.bagtools`).

Losses and back-pressure: the recorder counts the steps missing from each 1 kHz topic (gaps of
its sim-time stamps, :class:`~panto_ros.analysis.bagtools.StepGaps`) and publishes, at 10 Hz on
``/panto/recorder/status`` (DiagnosticArray, WARN once anything is lost): ``written`` (messages),
``written_until_ns`` (sim time up to which every step topic is written), ``lost_steps``,
``lost:<topic>``, ``queue_depth`` and ``unmatched`` (the recorded topics without a matched
publisher yet).  sim_node in lockstep does not run more than a bounded number of steps ahead of
``written_until_ns`` (back-pressure, :mod:`panto_ros.nodes.recorder_link`); in realtime it
reports ``recorder_lost_steps`` on ``/panto/sim/status``.  At the end the counts go into the
bag's ``metadata.yaml`` (``custom_data``: ``panto_ros.lost_steps``, ``panto_ros.lost:<topic>``)
and into the last log line.

Parameters
----------
topics : string_array
    Topics to record.  Each entry is a table topic name (``/panto/damper/force``) or
    ``name:pkg/msg/Type`` for any other topic of a type in the Jazzy store.
bag_path : string
    Output directory; must not exist (it is never overwritten or deleted).  Default
    ``panto_bag_<YYYYmmdd-HHMMSS>`` in the working directory.
ready_file : string
    If set, this file is created (touched) once every subscription exists.
queue_depth : integer
    Reader history depth per topic (KEEP_LAST); 1000 = 1 s at 1 kHz of slack for the writer.
flush_interval_s : double
    Close the open chunk and flush the file after this much wall time [s] (what a SIGKILL
    loses at most, besides the reader queue); 0 = only when a chunk reaches 1 MiB.
fault_slow_disk_s : double
    Fault injection: block this long [s] at every flush, as a stalling disk does (0 = off);
    the DDS threads keep receiving and acknowledging meanwhile, so the reader queues fill.

Readiness
---------
After every subscription exists the node logs ``recorder ready`` and touches ``ready_file``.

Exit codes
----------
0 normal end (signal), 2 bad parameter (e.g. an existing ``bag_path``), 1 other errors.

Usage
-----
``ros2 run panto_ros recorder_node --ros-args -p bag_path:=runs/r1``
(or ``python -m panto_ros.nodes.recorder_node ...`` without ROS).
"""
from __future__ import annotations

import signal
import struct
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any, NamedTuple

from panto_ros.analysis.bagtools import FLUSH_INTERVAL_S, HEADER_FIRST_TYPES, StepGaps, cdr_stamp_ns
from panto_ros.errors import ParameterError, RecordingError
from panto_ros.middleware import topics as topic_table
from panto_ros.middleware.base import QOS_PROFILES as _PROFILE_QOS
from panto_ros.middleware.base import MessageInfo, QosProfile, _console_logger, create_node, run_main
from panto_ros.nodes.common import diagnostic

__all__ = ['main', 'BagRecorder', 'RecordedTopic', 'parse_topic_list', 'DEFAULT_PARAMETERS',
           'READY_MESSAGE']

NODE_NAME = 'recorder_node'
#: Logged (INFO) once all subscriptions exist.
READY_MESSAGE = 'recorder ready'
#: Declared parameters and their defaults.
DEFAULT_PARAMETERS: dict[str, Any] = {
    'topics': [spec.name for spec in topic_table.TOPICS],
    'bag_path': '',
    'ready_file': '',
    'queue_depth': 1000,
    'flush_interval_s': FLUSH_INTERVAL_S,
    'fault_slow_disk_s': 0.0,
}
#: Period of /panto/recorder/status [s].
STATUS_PERIOD_S = 0.1

# rosbag2's representation of an infinite duration (RMW_DURATION_INFINITE), as Jazzy writes it
# for the offered QoS of discovered publishers.
_INFINITE = (9223372036, 854775807)


class RecordedTopic(NamedTuple):
    """One topic to record.

    Attributes
    ----------
    name : str
        Fully qualified topic name.
    type : str
        ROS message type.
    qos : str
        Profile name the publishers offer (from the topic table; ``'reliable'`` otherwise).
    """

    name: str
    type: str
    qos: str


def parse_topic_list(entries: Sequence[str]) -> list[RecordedTopic]:
    """Resolve the ``topics`` parameter.

    Parameters
    ----------
    entries : sequence of str
        Table topic names or ``name:pkg/msg/Type``.

    Returns
    -------
    list of RecordedTopic
        In the given order, duplicates removed.

    Raises
    ------
    ParameterError
        An entry that is neither a table topic nor ``name:type``, or an empty list.
    """
    result: list[RecordedTopic] = []
    seen: set[str] = set()
    for entry in entries:
        entry = entry.strip()
        if ':' in entry:
            name, msgtype = entry.split(':', 1)
            try:
                qos = topic_table.by_name(name).qos
            except KeyError:
                qos = 'reliable'
        else:
            try:
                spec = topic_table.by_name(entry)
            except KeyError:
                raise ParameterError('topics', entry, 'not a panto_ros topic; write '
                                     'name:pkg/msg/Type for other topics') from None
            name, msgtype, qos = spec.name, spec.type, spec.qos
        if not name.startswith('/'):
            raise ParameterError('topics', entry, 'topic names must be fully qualified (/...)')
        if name not in seen:
            seen.add(name)
            result.append(RecordedTopic(name, msgtype, qos))
    if not result:
        raise ParameterError('topics', list(entries), 'nothing to record')
    return result


class BagRecorder:
    """A rosbag2 MCAP bag being written (rosbags ``Writer``, Jazzy typestore).

    Parameters
    ----------
    path : str or Path
        Bag directory; must not exist.
    recorded : sequence of RecordedTopic
        Topics; a connection is added for each at :meth:`open`.
    flush_interval_s : float
        Close the open chunk and flush the file once it holds messages older than this [s]
        (wall time; 0 = never by time).

    Raises
    ------
    ParameterError
        ``path`` exists already (never overwritten).
    """

    def __init__(self, path: str | Path, recorded: Sequence[RecordedTopic],
                 flush_interval_s: float = FLUSH_INTERVAL_S) -> None:
        self.path = Path(path)
        if self.path.exists():
            raise ParameterError('bag_path', str(self.path),
                                 'exists already; choose a new directory (bags are never '
                                 'overwritten)')
        self.recorded = list(recorded)
        self.counts: dict[str, int] = {t.name: 0 for t in self.recorded}
        self._writer: Any = None
        self._connections: dict[str, Any] = {}
        self._lock = threading.Lock()
        self._closed = False
        self.flush_interval_s = float(flush_interval_s)
        self.slow_disk_s = 0.0
        self._dirty_since: float | None = None   # monotonic time of the oldest unflushed write
        self._append: Any = None                  # fast path into rosbags' MCAP chunk, if known
        step = {s.name for s in topic_table.TOPICS if s.rate == '1 kHz'}
        #: Gap counters of the stamped 1 kHz topics (one message per simulation step).
        self.gaps: dict[str, StepGaps] = {t.name: StepGaps() for t in self.recorded
                                          if t.name in step and t.type in HEADER_FIRST_TYPES}
        #: The writer (publisher id) whose stamps each step topic's gaps count: the first one
        #: seen, as the bridge's pairing rule.  Another writer's samples are recorded but
        #: counted in :attr:`foreign`, not as steps: a rogue kinematics publisher with
        #: wall-clock stamps had been counted as 1.8e12 lost steps and had moved
        #: ``written_until_ns`` to the wall clock.  (rclpy up to Jazzy passes no publisher id:
        #: there every sample counts, as before.)
        self.stream_writer: dict[str, str] = {}
        self.foreign: dict[str, int] = dict.fromkeys(self.gaps, 0)

    def open(self) -> None:
        """Create the bag and one connection per topic.

        Raises
        ------
        RecordingError
            rosbags refused (a type unknown to the Jazzy store, an unwritable directory).
        """
        from rosbags.interfaces import (
            Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime,
        )
        from rosbags.rosbag2 import StoragePlugin, Writer
        from rosbags.typesys import Stores, get_typestore

        typestore = get_typestore(Stores.ROS2_JAZZY)
        infinite = QosTime(*_INFINITE)
        try:
            self._writer = Writer(self.path, version=9, storage_plugin=StoragePlugin.MCAP)
            self._writer.open()
            for topic in self.recorded:
                profile = _PROFILE_QOS[topic.qos]
                offered = Qos(
                    history=QosHistory.UNKNOWN, depth=0,
                    reliability=QosReliability.RELIABLE if profile.reliable
                    else QosReliability.BEST_EFFORT,
                    durability=QosDurability.TRANSIENT_LOCAL if profile.transient_local
                    else QosDurability.VOLATILE,
                    deadline=infinite, lifespan=infinite, liveliness=QosLiveliness.AUTOMATIC,
                    liveliness_lease_duration=infinite, avoid_ros_namespace_conventions=False)
                self._connections[topic.name] = self._writer.add_connection(
                    topic.name, topic.type, typestore=typestore, offered_qos_profiles=[offered])
        except Exception as err:  # rosbags raises WriterError, KeyError (unknown type), OSError
            self._abort()
            raise RecordingError(f'cannot create bag {self.path}: {err}') from err
        self._append = _fast_append(self._writer)

    def write(self, topic: str, log_time_ns: int, data: bytes | memoryview,
              writer_id: str = '') -> None:
        """Append one serialized message.

        Parameters
        ----------
        topic : str
            Topic (one of the recorded ones).
        log_time_ns : int
            Log (receive) time [ns since the epoch].
        data : bytes
            CDR bytes with encapsulation header.
        writer_id : str
            The sample's publisher id ('' = unknown; see :attr:`stream_writer`).
        """
        with self._lock:
            if self._closed:
                return
            if self._append is not None:
                self._append(self._connections[topic], log_time_ns, data)
            else:
                self._writer.write(self._connections[topic], log_time_ns, data)
            self.counts[topic] += 1
            gaps = self.gaps.get(topic)
            if gaps is not None:
                owner = self.stream_writer.setdefault(topic, writer_id)
                if writer_id and owner and writer_id != owner:
                    self.foreign[topic] += 1
                else:
                    stamp = cdr_stamp_ns(data)
                    if stamp is not None:
                        gaps.add(stamp)
            now = time.monotonic()
            if self._dirty_since is None:
                self._dirty_since = now
            elif self.flush_interval_s > 0 and now - self._dirty_since >= self.flush_interval_s:
                self._flush_locked()

    def flush(self, force: bool = False) -> None:
        """Close the open chunk and flush the file if it holds messages older than
        ``flush_interval_s`` (or any, with ``force``): they survive a SIGKILL then."""
        with self._lock:
            if self._closed or self._dirty_since is None:
                return
            if force or (self.flush_interval_s > 0
                         and time.monotonic() - self._dirty_since >= self.flush_interval_s):
                self._flush_locked()

    def _flush_locked(self) -> None:
        if self.slow_disk_s > 0:
            time.sleep(self.slow_disk_s)     # injected fault (parameter fault_slow_disk_s)
        storage = getattr(self._writer, 'storage', None)
        # rosbags' MCAP storage: close_chunk() writes the chunk and its message indexes; the
        # BufferedWriter is then flushed to the kernel (which survives the process).
        # (another rosbags layout: no time-based flush, chunks close at 1 MiB as rosbags does)
        chunk = getattr(storage, 'chunk', None)
        if chunk is not None and hasattr(storage, 'close_chunk') and chunk.bio.tell():
            storage.close_chunk()
            if hasattr(storage, 'bio'):
                storage.bio.flush()
        self._dirty_since = None

    @property
    def lost(self) -> dict[str, int]:
        """Steps missing so far per 1 kHz topic (gaps of the stamps)."""
        return {name: g.missing for name, g in self.gaps.items()}

    def written_until_ns(self) -> int:
        """Sim time [ns] up to which every step topic that has messages is written (-1: none)."""
        lasts = [g.last for g in self.gaps.values() if g.last is not None]
        return min(lasts) if lasts else -1

    def close(self) -> None:
        """Flush and close the bag (idempotent).

        Raises
        ------
        RecordingError
            The bag could not be finalised.
        """
        with self._lock:
            if self._closed or self._writer is None:
                self._closed = True
                return
            self._closed = True
            try:
                lost = {name: g.missing for name, g in self.gaps.items()}
                self._writer.set_custom_data('panto_ros.lost_steps', str(sum(lost.values())))
                for name, n in lost.items():
                    if n:
                        self._writer.set_custom_data(f'panto_ros.lost:{name}', str(n))
                for name, n in self.foreign.items():
                    if n:
                        self._writer.set_custom_data(f'panto_ros.foreign:{name}', str(n))
                self._writer.close()
            except Exception as err:
                raise RecordingError(f'closing bag {self.path} failed: {err}') from err

    def _abort(self) -> None:
        self._closed = True
        writer, self._writer = self._writer, None
        if writer is not None and getattr(writer, 'storage', None) is not None:
            try:
                writer.close()
            except Exception:  # noqa: BLE001 - already failing; keep the first error
                pass

    @property
    def total(self) -> int:
        """Messages written so far."""
        return sum(self.counts.values())


_MESSAGE_HEAD = struct.Struct('<BQHIQQ')   # MCAP Message record: opcode, length, channel, seq, 2 times


def _fast_append(writer: Any) -> Any:
    """A faster ``writer.write`` for rosbags' MCAP storage (None if its layout is not the known
    one, e.g. another rosbags version: then the public ``Writer.write`` is used).

    ``Writer.write`` checks ``connection in self.connections`` (dataclass comparisons, O(topics))
    and writes each record field by field: 60 us per message on this loaded host.  This writes the
    same Message record (MCAP spec: opcode 0x05, length, channel_id u16, sequence u32, log_time
    u64, publish_time u64, data) with one ``struct`` call into the same pending chunk, and keeps
    the same statistics and chunk index that ``close_chunk``/``close`` write out; test_recorder
    reads the result with mcap's indexed reader and rosbags' Reader.
    """
    storage = getattr(writer, 'storage', None)
    chunk = getattr(storage, 'chunk', None)
    needed = ('message_start_time', 'message_end_time', 'channel_stats', 'close_chunk')
    if (chunk is None or not all(hasattr(storage, a) for a in needed)
            or not all(hasattr(chunk, a) for a in ('bio', 'msgs', 'message_start_time'))
            or not hasattr(writer, 'counts') or getattr(writer, 'compression_mode', None) is None
            or writer.compression_mode.name != 'NONE'):
        return None
    head = _MESSAGE_HEAD

    def append(connection: Any, timestamp: int, data: bytes | memoryview) -> None:
        st = storage
        if timestamp < st.message_start_time:
            st.message_start_time = timestamp
        if timestamp > st.message_end_time:
            st.message_end_time = timestamp
        st.channel_stats[connection.id] += 1
        ch = st.chunk
        if timestamp < ch.message_start_time:
            ch.message_start_time = timestamp
        if timestamp > ch.message_end_time:
            ch.message_end_time = timestamp
        bio = ch.bio
        ch.msgs[connection.id].append((timestamp, bio.tell()))
        bio.write(head.pack(0x05, 22 + len(data), connection.id, 0, timestamp, timestamp))
        bio.write(data)
        writer.counts[connection.id] += 1
        if timestamp < writer.min_timestamp:
            writer.min_timestamp = timestamp
        if timestamp > writer.max_timestamp:
            writer.max_timestamp = timestamp
        if bio.tell() > 2**20:
            st.close_chunk()

    return append


@contextmanager
def _signals_deferred() -> Iterator[None]:
    """Ignore SIGINT/SIGTERM while the bag is finalised (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    for s in previous:
        signal.signal(s, signal.SIG_IGN)
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler if handler is not None else signal.SIG_DFL)


def _subscription_qos(profile_name: str, depth: int) -> QosProfile:
    """Requested QoS that matches publishers offering ``profile_name``: reliable readers for
    reliable (and latched) writers, best effort for sensor-data writers; always volatile so
    volatile publishers (e.g. ``ros2 topic pub``) match too; a deep queue."""
    offered = _PROFILE_QOS[profile_name]
    return QosProfile(reliable=offered.reliable, transient_local=False, depth=depth)


def _run(args: Sequence[str] | None) -> int:
    node = create_node(NODE_NAME, args=args, parameters=DEFAULT_PARAMETERS)
    recorder: BagRecorder | None = None
    try:
        recorded = parse_topic_list(node.get_parameter('topics'))
        depth = int(node.get_parameter('queue_depth'))
        if depth < 1:
            raise ParameterError('queue_depth', depth, 'must be >= 1')
        flush_s = float(node.get_parameter('flush_interval_s'))
        if not 0.0 <= flush_s <= 60.0:
            raise ParameterError('flush_interval_s', flush_s, 'must be within 0..60 s')
        bag_path = str(node.get_parameter('bag_path')) or \
            time.strftime('panto_bag_%Y%m%d-%H%M%S')
        recorder = BagRecorder(bag_path, recorded, flush_interval_s=flush_s)
        recorder.slow_disk_s = float(node.get_parameter('fault_slow_disk_s'))
        if not 0.0 <= recorder.slow_disk_s <= 10.0:
            raise ParameterError('fault_slow_disk_s', recorder.slow_disk_s, 'must be within 0..10 s')
        recorder.open()
        status_pub = node.create_publisher(topic_table.RECORDER_STATUS.type,
                                           topic_table.RECORDER_STATUS.name,
                                           qos=topic_table.RECORDER_STATUS.qos)

        def on_timer() -> None:
            recorder.flush()
            lost = recorder.lost
            n_lost = sum(lost.values())
            values: dict[str, Any] = {'written': recorder.total, 'queue_depth': depth,
                                      'written_until_ns': recorder.written_until_ns(),
                                      'lost_steps': n_lost}
            values['unmatched'] = ','.join(name for name, sub in subs.items()
                                           if sub.matched_count() == 0)
            values.update({f'lost:{k}': v for k, v in lost.items() if v})
            values.update({f'foreign:{k}': v for k, v in recorder.foreign.items() if v})
            status_pub.publish(diagnostic(
                node, max(recorder.written_until_ns(), 0), 'panto/recorder', 1 if n_lost else 0,
                f'lost {n_lost} step(s)' if n_lost else 'recording', values))

        node.create_timer(STATUS_PERIOD_S, on_timer)
        subs: dict[str, Any] = {}
        for topic in recorded:
            def on_message(data: bytes, info: MessageInfo, _name: str = topic.name) -> None:
                recorder.write(_name, info.received_timestamp_ns, data, info.publisher_id)

            subs[topic.name] = node.create_subscription(topic.type, topic.name, on_message,
                                     qos=_subscription_qos(topic.qos, depth), raw=True,
                                     with_info=True)
        ready_file = str(node.get_parameter('ready_file'))
        if ready_file:
            Path(ready_file).touch()
        node.logger.info(f'{READY_MESSAGE}: {len(recorded)} topics -> {recorder.path}')
        node.spin()
        node.drain()  # what arrived before the signal but was not taken yet
    finally:
        if recorder is not None:
            with _signals_deferred():
                recorder.close()
            lost = {k: v for k, v in recorder.lost.items() if v}
            foreign = {k: v for k, v in recorder.foreign.items() if v}
            summary = (f'recorded {recorder.total} messages on '
                       f'{sum(1 for n in recorder.counts.values() if n)} topics to '
                       f'{recorder.path}; lost {sum(lost.values())} step(s)'
                       + (f' ({", ".join(f"{k}: {v}" for k, v in lost.items())})' if lost else '')
                       + (f'; samples of a second writer: {", ".join(f"{k}: {v}" for k, v in foreign.items())}'
                          if foreign else ''))
            # After SIGINT/SIGTERM rclpy's context may be shut down already: its logger would
            # fail to publish to /rosout ("Failed to publish log message to rosout"), so the
            # last line goes to the console once shutdown was requested.
            if node.ok():
                node.logger.info(summary)
            else:
                _console_logger().info(f'[INFO] [{NODE_NAME}]: {summary}')
        node.shutdown()
    return 0


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of ``recorder_node``.

    Parameters
    ----------
    args : sequence of str, optional
        Command line without the program name (default ``sys.argv[1:]``).

    Returns
    -------
    int
        Exit code (0 ok, 2 parameter error, 1 other error).
    """
    return run_main(_run, args, name=NODE_NAME)


if __name__ == '__main__':
    sys.exit(main())
