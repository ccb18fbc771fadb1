"""recorder_node: record panto_ros topics into a rosbag2 (MCAP) bag, ``ros2 bag record``-style.

The node subscribes to every topic of parameter ``topics`` (default: the whole topic table of
:mod:`panto_ros.middleware.topics`, ``/clock`` included) with QoS compatible with the
publishers' (reliable, deep queue), receives the serialized CDR bytes without decoding them,
and writes them with ``rosbags`` into a new MCAP bag (rosbag2 metadata version 9, the Jazzy
format) in arrival order, with the receive time as log time.  SIGINT and SIGTERM end the
recording cleanly: the bag is closed (MCAP summary and ``metadata.yaml`` written) before the
process exits, so nothing received is lost.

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
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any, NamedTuple

from panto_ros.errors import ParameterError, RecordingError
from panto_ros.middleware import topics as topic_table
from panto_ros.middleware.base import QOS_PROFILES as _PROFILE_QOS
from panto_ros.middleware.base import MessageInfo, QosProfile, create_node, run_main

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
}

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

    Raises
    ------
    ParameterError
        ``path`` exists already (never overwritten).
    """

    def __init__(self, path: str | Path, recorded: Sequence[RecordedTopic]) -> None:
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

    def write(self, topic: str, log_time_ns: int, data: bytes | memoryview) -> None:
        """Append one serialized message.

        Parameters
        ----------
        topic : str
            Topic (one of the recorded ones).
        log_time_ns : int
            Log (receive) time [ns since the epoch].
        data : bytes
            CDR bytes with encapsulation header.
        """
        with self._lock:
            if self._closed:
                return
            self._writer.write(self._connections[topic], log_time_ns, data)
            self.counts[topic] += 1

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
        bag_path = str(node.get_parameter('bag_path')) or \
            time.strftime('panto_bag_%Y%m%d-%H%M%S')
        recorder = BagRecorder(bag_path, recorded)
        recorder.open()
        for topic in recorded:
            def on_message(data: bytes, info: MessageInfo, _name: str = topic.name) -> None:
                recorder.write(_name, info.received_timestamp_ns, data)

            node.create_subscription(topic.type, topic.name, on_message,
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
            node.logger.info(f'recorded {recorder.total} messages on '
                             f'{sum(1 for n in recorder.counts.values() if n)} topics to '
                             f'{recorder.path}')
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
