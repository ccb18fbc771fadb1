"""Cyclone DDS implementation of the node interface, speaking ROS 2 Jazzy's wire conventions.

A process using this backend is a bare DDS application that ROS 2 nodes see as ordinary
publishers and subscriptions (``ros2 topic list/echo``, ``ros2 bag record`` work):

* ROS topic ``/a/b`` is DDS topic ``rt/a/b``; type ``pkg/msg/Name`` is DDS type
  ``pkg::msg::dds_::Name_`` (:mod:`panto_ros.middleware.msgs`), keyless, final, XCDR1.
* QoS follow the ROS profiles (``reliable``: RELIABLE/VOLATILE/KEEP_LAST 10, ...) and every
  endpoint carries ``typehash=RIHS01_<hex>;`` in its USER_DATA, as Jazzy's rmw does.
* The domain is ``ROS_DOMAIN_ID`` (default 0), and the participant is always created under the
  loopback-only configuration of :mod:`panto_ros.middleware.loopback` (unless the user set
  ``PANTO_DDS_ALLOW_NETWORK=1``).

Execution model
---------------
There are no Python listener threads.  The thread that calls :meth:`DdsNode.spin_once` (or
``spin``/``wait_for``) blocks in a Cyclone ``WaitSet`` -- in C, without the GIL -- on one
read condition per reader plus a guard condition; when it wakes it takes every available sample
from the triggered readers, orders the batch by source timestamp (arrival order across topics),
skips invalid samples (a writer going away), and runs the callbacks, then the due timers.  So
callbacks run only in the spinning thread and node code is single-threaded unless it starts
its own threads (publishing from any thread is safe).  Waits are cut into slices of
``_WAIT_SLICE_NS`` so Python signal handlers run promptly.

A :class:`ThreadExecutor` (``node.create_thread_executor()``) is a second WaitSet with its own
readers: the thread that calls its ``spin_once`` (a realtime loop) blocks in it and runs those
readers' callbacks itself; the node's spin never sees them.
"""
from __future__ import annotations

import logging
import os
import threading
import time
from collections.abc import Callable, Mapping
from typing import Any

from panto_ros.errors import MiddlewareError
from panto_ros.middleware import dds_compat as _compat
from panto_ros.middleware import loopback
from panto_ros.middleware.base import (
    MessageInfo, Node, NodeLogger, Publisher, QosProfile, Subscription, ThreadExecutor, Timer,
    resolve_qos,
)
from panto_ros.middleware.params import ParamValue, RosArgs

try:  # cyclonedds is optional for the package as a whole, required for this backend
    from cyclonedds.core import (
        DDSException, GuardCondition, InstanceState, Policy, Qos, ReadCondition, SampleState,
        ViewState, WaitSet,
    )
    from cyclonedds.domain import DomainParticipant
    from cyclonedds.internal import InvalidSample
    from cyclonedds.pub import DataWriter
    from cyclonedds.sub import DataReader
    from cyclonedds.topic import Topic
    from cyclonedds.util import duration
except ImportError as _err:  # pragma: no cover - exercised only without cyclonedds
    raise MiddlewareError(f'the DDS backend needs the cyclonedds package ({_err})') from _err

try:  # the raw (serialized) take of the binding; falls back to re-serializing
    from cyclonedds._clayer import ddspy_take as _ddspy_take
except ImportError:  # pragma: no cover
    _ddspy_take = None
#: ddspy_take(reader, mask, N) from binding 0.11 on; 0.10.x has ddspy_take(reader, N).
_TAKE_HAS_MASK = _compat.binding_version() >= (0, 11)
# the raw write (what DataWriter.write calls after serializing; the same in 0.10 and 11): publish_cdr
from cyclonedds._clayer import ddspy_write as _ddspy_write  # noqa: E402

from panto_ros.middleware import msgs as _msgs

__all__ = ['DdsNode', 'ros_topic_to_dds', 'dds_qos', 'domain_id_from_env']


# --- the ROS 2 graph: rmw_dds_common's ros_discovery_info (types in discovery.py) -------------
from panto_ros.middleware.discovery import (  # noqa: E402
    DISCOVERY_TOPIC, Gid as _Gid, NodeEntitiesInfo as _NodeEntitiesInfo,
    ParticipantEntitiesInfo as _ParticipantEntitiesInfo,
)


def _gid(entity: Any) -> _Gid:
    """The rmw gid of a DDS entity: its 16-byte GUID."""
    return _Gid(data=list(entity.guid.bytes))

#: Longest uninterrupted wait in the WaitSet [ns]: bounds the reaction time to signals.
_WAIT_SLICE_NS = 50_000_000
#: Maximum samples taken from one reader per wake-up.
_TAKE_BATCH = 256
#: Writer blocking bound when a reliable history is full [ns] (KEEP_LAST rarely blocks).
_MAX_BLOCKING_NS = duration(milliseconds=100)
_ANY_STATE = SampleState.Any | ViewState.Any | InstanceState.Any

_LOG_LEVELS = {'debug': logging.DEBUG, 'info': logging.INFO, 'warn': logging.WARNING,
               'warning': logging.WARNING, 'error': logging.ERROR, 'fatal': logging.CRITICAL,
               'unset': logging.INFO}


def security_config(ros_args: RosArgs) -> str:
    """The ``<Security>`` element of this participant when ``ROS_SECURITY_ENABLE=true`` ('' else).

    As rcl: ``ROS_SECURITY_KEYSTORE``, the enclave from ``--enclave`` (or
    ``ROS_SECURITY_ENCLAVE_OVERRIDE``, default ``/``); always enforced (a missing enclave is an
    error, never an unsecured start, whatever ``ROS_SECURITY_STRATEGY`` says).

    Raises
    ------
    MiddlewareError
        No keystore, or the enclave is missing or unusable.
    """
    from panto_ros import security
    if not security.security_enabled():
        return ''
    keystore = os.environ.get('ROS_SECURITY_KEYSTORE', '')
    enclave = os.environ.get('ROS_SECURITY_ENCLAVE_OVERRIDE', '') or ros_args.enclave or '/'
    if not keystore:
        raise MiddlewareError('ROS_SECURITY_ENABLE=true but ROS_SECURITY_KEYSTORE is not set')
    try:
        return security.cyclone_security_xml(keystore, enclave)
    except security.SecurityError as err:
        raise MiddlewareError(f'DDS Security: {err}') from None


#: What a secured participant that cannot be created is told (the PyPI wheel: no plugins).
NO_SECURITY_HINT = (
    'DDS Security is not available in this Cyclone DDS binding (the PyPI cyclonedds wheel has no '
    'security plugins): run the secured graph on the rclpy backend, or install the cyclonedds '
    '0.10.2 binding built on Debian\'s libddsc0debian (README "Security of a HIL setup")')


def ros_topic_to_dds(topic: str) -> str:
    """Return the DDS topic name of a fully qualified ROS topic: ``/a/b`` -> ``rt/a/b``.

    Parameters
    ----------
    topic : str
        Fully qualified ROS topic name.

    Returns
    -------
    str
        DDS topic name.
    """
    if not topic.startswith('/'):
        raise ValueError(f'not a fully qualified ROS topic name: {topic!r}')
    return f'rt{topic}'


def domain_id_from_env() -> int:
    """Return ``ROS_DOMAIN_ID`` (default 0).

    Returns
    -------
    int
        Domain id in 0..232.

    Raises
    ------
    MiddlewareError
        A malformed or out-of-range value.
    """
    text = os.environ.get('ROS_DOMAIN_ID', '').strip()
    if not text:
        return 0
    try:
        value = int(text)
    except ValueError:
        raise MiddlewareError(f'ROS_DOMAIN_ID={text!r} is not an integer') from None
    if not 0 <= value <= 232:
        raise MiddlewareError(f'ROS_DOMAIN_ID={value} outside 0..232')
    return value


def dds_qos(profile: QosProfile, ros_type: str) -> Qos:
    """Translate a profile into Cyclone DDS QoS as rmw_cyclonedds does, plus the type hash.

    Parameters
    ----------
    profile : QosProfile
        Reliability, durability, depth.
    ros_type : str
        ROS type name (for the ``typehash=`` USER_DATA).

    Returns
    -------
    cyclonedds.core.Qos
        QoS for a reader or writer.
    """
    policies = [
        Policy.Reliability.Reliable(max_blocking_time=_MAX_BLOCKING_NS) if profile.reliable
        else Policy.Reliability.BestEffort,
        Policy.Durability.TransientLocal if profile.transient_local
        else Policy.Durability.Volatile,
        Policy.History.KeepLast(depth=profile.depth),
        # Jazzy's rmw accepts plain CDR (XCDR1) only.
        Policy.DataRepresentation(use_cdrv0_representation=True),
    ]
    type_hash = _msgs.TYPE_HASHES.get(ros_type)
    if type_hash:
        policies.append(Policy.Userdata(data=f'typehash={type_hash};'.encode('ascii')))
    return Qos(*policies)


class _Logger(NodeLogger):
    """ROS-console-like logger on :mod:`logging` (``[LEVEL] [time] [node]: message``)."""

    def __init__(self, node_name: str, level: str | None) -> None:
        self._logger = logging.getLogger(f'panto_ros.node.{node_name}')
        if level:
            self._logger.setLevel(_LOG_LEVELS[level])
        elif self._logger.level == logging.NOTSET:
            self._logger.setLevel(logging.INFO)
        parent = logging.getLogger('panto_ros.node')
        if not parent.handlers:
            handler = logging.StreamHandler()
            handler.setFormatter(_RosFormatter())
            parent.addHandler(handler)
            parent.propagate = False
        self._node_name = node_name

    def _log(self, level: int, message: str) -> None:
        self._logger.log(level, message, extra={'ros_node': self._node_name})

    def debug(self, message: str) -> None:
        self._log(logging.DEBUG, message)

    def info(self, message: str) -> None:
        self._log(logging.INFO, message)

    def warning(self, message: str) -> None:
        self._log(logging.WARNING, message)

    def error(self, message: str) -> None:
        self._log(logging.ERROR, message)

    def fatal(self, message: str) -> None:
        self._log(logging.CRITICAL, message)


class _RosFormatter(logging.Formatter):
    _NAMES = {logging.DEBUG: 'DEBUG', logging.INFO: 'INFO', logging.WARNING: 'WARN',
              logging.ERROR: 'ERROR', logging.CRITICAL: 'FATAL'}

    def format(self, record: logging.LogRecord) -> str:
        level = self._NAMES.get(record.levelno, record.levelname)
        node = getattr(record, 'ros_node', record.name)
        text = f'[{level}] [{record.created:.9f}] [{node}]: {record.getMessage()}'
        if record.exc_info:
            text += '\n' + self.formatException(record.exc_info)
        return text


class _DdsPublisher(Publisher):
    def __init__(self, writer: DataWriter, cls: type, topic: str, ros_type: str) -> None:
        self._writer = writer
        self._cls = cls
        self.topic = topic
        self.msg_type_name = ros_type

    def publish(self, msg: Any) -> None:
        if not isinstance(msg, self._cls):
            raise TypeError(f'{self.topic} publishes {self.msg_type_name}, got '
                            f'{type(msg).__name__}')
        writer = self._writer
        if writer is None:
            raise MiddlewareError(f'publisher on {self.topic} is shut down')
        try:
            writer.write(msg)
        except DDSException as err:
            raise MiddlewareError(f'write on {self.topic} failed: {err}') from err

    def publish_cdr(self, data: bytes) -> None:
        if not isinstance(data, bytes):
            raise TypeError(f'{self.topic}: publish_cdr takes bytes, got {type(data).__name__}')
        writer = self._writer
        if writer is None:
            raise MiddlewareError(f'publisher on {self.topic} is shut down')
        # what DataWriter.write does after serializing (pad to 4, ddspy_write)
        ret = _ddspy_write(writer._ref, data.ljust((len(data) + 3) & ~3, b'\0'))
        if ret < 0:
            raise MiddlewareError(f'write on {self.topic} failed: {DDSException(ret)}')

    def matched_count(self) -> int:
        writer = self._writer
        if writer is None:
            return 0
        return _compat.publication_matched_count(writer)

    def wait_for_acked(self, timeout_s: float) -> bool:
        return self._wait_for_acks(max(0, int(timeout_s * 1e9)))

    def _wait_for_acks(self, timeout_ns: int) -> bool:
        writer = self._writer
        if writer is None:
            return True
        try:
            return bool(writer.wait_for_acks(timeout_ns))
        except DDSException:
            return False
        except AttributeError:
            # cyclonedds-python 11.0.1 (pub.py) compares the timeout return code with
            # ``Exception.DDS_RETCODE_TIMEOUT``, which does not exist: a timeout raises this
            return False

    def _release(self) -> None:
        self._writer = None


class _DdsSubscription(Subscription):
    def __init__(self, reader: DataReader, condition: ReadCondition, cls: type, topic: str,
                 ros_type: str, callback: Callable[..., None], raw: bool,
                 with_info: bool) -> None:
        self._reader = reader
        self._condition = condition
        self._cls = cls
        self.topic = topic
        self.msg_type_name = ros_type
        self._callback = callback
        self._raw = raw
        self._with_info = with_info
        #: Invalid samples skipped (a writer disposing or going away); for diagnostics.
        self.invalid_skipped = 0
        self._writer_ids: dict[int, str] = {}

    def matched_count(self) -> int:
        reader = self._reader
        if reader is None:
            return 0
        return _compat.subscription_matched_count(reader)

    def publisher_ids(self) -> list[str] | None:
        reader = self._reader
        if reader is None:
            return []
        return [self._writer_id(h) for h in _compat.matched_publications(reader)]

    def _writer_id(self, handle: int) -> str:
        """GUID (32 hex digits) of the matched writer with instance handle ``handle``."""
        known = self._writer_ids.get(handle)
        if known is None and self._reader is not None:
            try:
                known = _compat.matched_publication_guid(self._reader, handle)
            except DDSException:
                known = ''
            if known:
                self._writer_ids[handle] = known
        return known or ''

    def _release(self) -> None:
        self._reader = None
        self._condition = None

    def _take(self, received_ns: int, out: list) -> None:
        """Append (source_ts, received_ns, payload, self) for every valid available sample."""
        if self._raw and _ddspy_take is not None:
            result = (_ddspy_take(self._reader._ref, _ANY_STATE, _TAKE_BATCH) if _TAKE_HAS_MASK
                      else _ddspy_take(self._reader._ref, _TAKE_BATCH))     # binding 0.10.x
            if isinstance(result, int):
                raise MiddlewareError(f'take on {self.topic} failed (code {result})')
            for data, info in result:
                if info.valid_data:
                    out.append((info.source_timestamp, received_ns, data, self,
                                info.publication_handle))
                else:
                    self.invalid_skipped += 1
            return
        for sample in self._reader.take(N=_TAKE_BATCH):
            if isinstance(sample, InvalidSample):
                self.invalid_skipped += 1
                continue
            info = sample.sample_info
            payload = sample.serialize() if self._raw else sample
            out.append((info.source_timestamp, received_ns, payload, self,
                        info.publication_handle))

    def _deliver(self, payload: Any, source_ns: int, received_ns: int, writer: int = 0) -> None:
        if self._with_info:
            self._callback(payload, MessageInfo(source_ns, received_ns, self._writer_id(writer)))
        else:
            self._callback(payload)


class _DdsTimer(Timer):
    def __init__(self, period_s: float, callback: Callable[[], None]) -> None:
        if not period_s > 0.0:
            raise ValueError(f'timer period must be > 0 s, got {period_s}')
        self.period_s = float(period_s)
        self._period_ns = max(1, int(round(period_s * 1e9)))
        self._callback = callback
        self._next_ns = time.monotonic_ns() + self._period_ns
        self._canceled = False
        self.skipped = 0

    def cancel(self) -> None:
        self._canceled = True

    def is_canceled(self) -> bool:
        return self._canceled

    def _fire_if_due(self, now_ns: int) -> bool:
        if self._canceled or now_ns < self._next_ns:
            return False
        self._next_ns += self._period_ns
        if self._next_ns <= now_ns:  # fell behind: skip the missed periods, keep the phase
            missed = (now_ns - self._next_ns) // self._period_ns + 1
            self.skipped += missed
            self._next_ns += missed * self._period_ns
        self._callback()
        return True


def _deliver_samples(subscriptions: list[_DdsSubscription]) -> int:
    """Take all available samples of ``subscriptions`` and run their callbacks in arrival order."""
    received_ns = time.time_ns()
    batch: list[tuple[int, int, Any, _DdsSubscription, int]] = []
    for subscription in subscriptions:
        condition = subscription._condition
        if condition is not None and condition.triggered:
            subscription._take(received_ns, batch)
    if len(batch) > 1:
        batch.sort(key=lambda item: item[0])
    for source_ns, recv_ns, payload, subscription, writer in batch:
        subscription._deliver(payload, source_ns, recv_ns, writer)
    return len(batch)


def _detach_all(waitset: WaitSet, subscriptions: list[_DdsSubscription]) -> None:
    """Detach every subscription's read condition from ``waitset`` (closing: errors ignored)."""
    for subscription in subscriptions:
        try:
            waitset.detach(subscription._condition)
        except DDSException:
            pass


class _DdsThreadExecutor(ThreadExecutor):
    """A WaitSet of its own; its readers are served only by the thread calling spin_once."""

    def __init__(self, participant: DomainParticipant) -> None:
        self._waitset: WaitSet | None = WaitSet(participant)
        self._subscriptions: list[_DdsSubscription] = []
        self._lock = threading.Lock()

    def _attach(self, subscription: _DdsSubscription) -> None:
        with self._lock:
            if self._waitset is None:
                raise MiddlewareError('thread executor is shut down')
            self._waitset.attach(subscription._condition)
            self._subscriptions.append(subscription)

    def spin_once(self, timeout_s: float = 0.0) -> int:
        with self._lock:
            waitset = self._waitset
            if waitset is None:
                return 0
            if timeout_s > 0.0:
                waitset.wait(min(_WAIT_SLICE_NS, int(timeout_s * 1e9)))
            return _deliver_samples(self._subscriptions)

    def _close(self) -> None:
        with self._lock:
            if self._waitset is not None:
                _detach_all(self._waitset, self._subscriptions)
            self._subscriptions.clear()
            self._waitset = None


class DdsNode(Node):
    """A node on Cyclone DDS (see the module docstring for the execution model).

    Parameters
    ----------
    ros_args : RosArgs
        Parsed command line.
    parameters : mapping
        Resolved parameter values.

    Raises
    ------
    MiddlewareError
        The loopback configuration cannot be applied or the participant cannot be created.
    """

    backend = 'dds'

    def __init__(self, ros_args: RosArgs, parameters: Mapping[str, ParamValue]) -> None:
        super().__init__(ros_args, parameters)
        self._logger = _Logger(ros_args.node_name, ros_args.log_level)
        secured = security_config(ros_args)
        loopback.ensure_loopback_before_participant(secured)
        try:
            self._participant = DomainParticipant(domain_id_from_env())
            self._waitset = WaitSet(self._participant)
            self._guard = GuardCondition(self._participant)
            self._waitset.attach(self._guard)
        except DDSException as err:
            if secured:
                raise MiddlewareError(f'cannot create the secured DDS participant ({err}): '
                                      f'{NO_SECURITY_HINT}') from err
            raise MiddlewareError(f'cannot create the DDS participant: {err}') from err
        self.secured = bool(secured)
        self._topics: dict[str, Topic] = {}
        self._publishers: list[_DdsPublisher] = []
        self._subscriptions: list[_DdsSubscription] = []   # served by spin()
        self._executors: list[_DdsThreadExecutor] = []      # each serves its own
        self._timers: list[_DdsTimer] = []
        self._stop = threading.Event()
        self._closed = False
        self._close_pending = False
        self._spin_lock = threading.Lock()
        self._spin_owner: int | None = None
        self._entity_lock = threading.Lock()
        self._sim_time_ns: int | None = None
        self._use_sim_time = bool(self._parameters.get('use_sim_time', False))
        try:
            discovery = Topic(self._participant, DISCOVERY_TOPIC, _ParticipantEntitiesInfo)
            self._discovery: DataWriter | None = DataWriter(self._participant, discovery, qos=Qos(
                Policy.Reliability.Reliable(max_blocking_time=_MAX_BLOCKING_NS),
                Policy.Durability.TransientLocal, Policy.History.KeepLast(depth=1),
                Policy.DataRepresentation(use_cdrv0_representation=True)))
            self._announce()
        except DDSException as err:  # the graph entry is a convenience: the node works without
            self._discovery = None
            self._logger.warning(f'not announced in the ROS graph ({DISCOVERY_TOPIC}): {err}')
        if self._use_sim_time:
            self._sim_time_ns = 0
            self.create_subscription('rosgraph_msgs/msg/Clock', '/clock', self._on_clock)

    def _announce(self) -> None:
        """Publish this node and its endpoints on ``ros_discovery_info`` (see _Gid)."""
        writer = getattr(self, '_discovery', None)
        if writer is None:
            return
        node = _NodeEntitiesInfo(
            node_namespace=self.namespace, node_name=self.name,
            reader_gid_seq=[_gid(sub._reader) for sub in self._all_subscriptions()
                            if getattr(sub, '_reader', None) is not None],
            writer_gid_seq=[_gid(pub._writer) for pub in self._publishers
                            if getattr(pub, '_writer', None) is not None])
        writer.write(_ParticipantEntitiesInfo(gid=_gid(self._participant),
                                              node_entities_info_seq=[node]))

    def _all_subscriptions(self) -> list[Any]:
        subs = list(self._subscriptions)
        for executor in self._executors:
            subs.extend(executor._subscriptions)
        return subs

    # -- identity / logging ----------------------------------------------------------------------
    @property
    def logger(self) -> NodeLogger:
        return self._logger

    @property
    def middleware_name(self) -> str:
        try:
            from importlib.metadata import version
            release = version('cyclonedds')
        except Exception:  # noqa: BLE001 - only for the log line
            release = '?'
        secured = ', DDS Security enforced' if getattr(self, 'secured', False) else ''
        return (f'Eclipse Cyclone DDS {release} (cyclonedds-python, ROS 2 wire conventions; '
                f'no parameter services), domain {domain_id_from_env()}{secured}')

    # -- endpoints -------------------------------------------------------------------------------
    def msg_type(self, ros_type: str) -> type:
        try:
            return _msgs.get_message_class(ros_type)
        except (KeyError, ValueError) as err:
            raise MiddlewareError(str(err).strip('"')) from None

    def _topic(self, topic: str, ros_type: str) -> tuple[Topic, type]:
        cls = self.msg_type(ros_type)
        dds_name = ros_topic_to_dds(topic)
        existing = self._topics.get(dds_name)
        if existing is not None:
            if existing.data_type is not cls:
                raise MiddlewareError(f'{topic} already used with type '
                                      f'{existing.data_type.__idl_typename__}')
            return existing, cls
        try:
            created = Topic(self._participant, dds_name, cls)
        except DDSException as err:
            raise MiddlewareError(f'cannot create DDS topic {dds_name}: {err}') from err
        self._topics[dds_name] = created
        return created, cls

    def _check_open(self) -> None:
        if self._closed or self._close_pending:
            raise MiddlewareError(f'node {self.name} is shut down')

    def create_publisher(self, ros_type: str, topic: str,
                         qos: str | QosProfile = 'reliable') -> Publisher:
        full = self.resolve_topic_name(topic)
        profile = resolve_qos(qos)
        with self._entity_lock:
            self._check_open()
            dds_topic, cls = self._topic(full, _msgs.normalize_type_name(ros_type))
            try:
                writer = DataWriter(self._participant, dds_topic,
                                    qos=dds_qos(profile, _msgs.normalize_type_name(ros_type)))
            except DDSException as err:
                raise MiddlewareError(f'cannot create a writer on {full}: {err}') from err
            publisher = _DdsPublisher(writer, cls, full, _msgs.normalize_type_name(ros_type))
            self._publishers.append(publisher)
            self._announce()
        return publisher

    def create_subscription(self, ros_type: str, topic: str, callback: Callable[..., None],
                            qos: str | QosProfile = 'reliable', *, raw: bool = False,
                            with_info: bool = False,
                            executor: ThreadExecutor | None = None) -> Subscription:
        if executor is not None and executor not in self._executors:
            raise MiddlewareError('executor= must come from this node\'s create_thread_executor()')
        full = self.resolve_topic_name(topic)
        profile = resolve_qos(qos)
        name = _msgs.normalize_type_name(ros_type)
        with self._entity_lock:
            self._check_open()
            dds_topic, cls = self._topic(full, name)
            try:
                reader = DataReader(self._participant, dds_topic, qos=dds_qos(profile, name))
                condition = ReadCondition(reader, _ANY_STATE)
                subscription = _DdsSubscription(reader, condition, cls, full, name, callback, raw,
                                                with_info)
                if executor is None:
                    self._waitset.attach(condition)
                    self._subscriptions.append(subscription)
                else:
                    executor._attach(subscription)  # type: ignore[attr-defined]
                self._announce()
            except DDSException as err:
                raise MiddlewareError(f'cannot create a reader on {full}: {err}') from err
        self._guard.set(True)  # let a blocked spinner pick the new reader up
        return subscription

    def create_thread_executor(self) -> ThreadExecutor:
        with self._entity_lock:
            self._check_open()
            try:
                executor = _DdsThreadExecutor(self._participant)
            except DDSException as err:
                raise MiddlewareError(f'cannot create a wait set: {err}') from err
            self._executors.append(executor)
        return executor

    def create_timer(self, period_s: float, callback: Callable[[], None]) -> Timer:
        timer = _DdsTimer(period_s, callback)
        with self._entity_lock:
            self._check_open()
            self._timers.append(timer)
        self._guard.set(True)
        return timer

    # -- execution -------------------------------------------------------------------------------
    def ok(self) -> bool:
        return not self._stop.is_set()

    def request_shutdown(self) -> None:
        self._stop.set()
        try:
            self._guard.set(True)
        except (DDSException, AttributeError):
            pass

    def spin(self) -> None:
        while self.ok():
            self.spin_once(None)

    def spin_once(self, timeout_s: float | None = None) -> None:
        self._log_backend_once()
        me = threading.get_ident()
        if self._spin_owner == me:
            raise MiddlewareError('spin_once()/wait_for() called from inside a callback')
        if self._closed:
            return
        with self._spin_lock:
            self._spin_owner = me
            try:
                self._spin_once_locked(timeout_s)
            finally:
                self._spin_owner = None
                if self._close_pending:
                    self._close()

    def _spin_once_locked(self, timeout_s: float | None) -> None:
        start = time.monotonic_ns()
        deadline = None if timeout_s is None else start + max(0, int(timeout_s * 1e9))
        while self.ok() and not self._closed:
            if self._execute_ready():
                return
            now = time.monotonic_ns()
            if deadline is not None and now >= deadline:
                return
            wake = now + _WAIT_SLICE_NS
            if deadline is not None:
                wake = min(wake, deadline)
            for timer in self._timers:
                if not timer._canceled:
                    wake = min(wake, timer._next_ns)
            if wake > now:
                self._waitset.wait(wake - now)
            if timeout_s is None and not self.ok():
                return

    def drain(self) -> int:
        me = threading.get_ident()
        if self._spin_owner == me:
            raise MiddlewareError('drain() called from inside a callback')
        if self._closed:
            return 0
        executed = 0
        with self._spin_lock:
            self._spin_owner = me
            try:
                for _ in range(10_000):  # bounded: a fast publisher cannot keep us here forever
                    count = self._deliver_samples()
                    if not count:
                        break
                    executed += count
            finally:
                self._spin_owner = None
                if self._close_pending:
                    self._close()
        return executed

    def _deliver_samples(self) -> int:
        """Take all available samples and run their callbacks in arrival order."""
        return _deliver_samples(list(self._subscriptions))

    def _execute_ready(self) -> bool:
        """Take all available samples, run their callbacks in arrival order, then due timers."""
        self._guard.take()
        delivered = self._deliver_samples()
        fired = False
        now = time.monotonic_ns()
        for timer in list(self._timers):
            if timer._fire_if_due(now):
                fired = True
        self._timers = [t for t in self._timers if not t._canceled]
        return bool(delivered) or fired

    # -- time ------------------------------------------------------------------------------------
    def _on_clock(self, msg: Any) -> None:
        self._sim_time_ns = int(msg.clock.sec) * 1_000_000_000 + int(msg.clock.nanosec)

    def now_ns(self) -> int:
        if self._use_sim_time:
            return int(self._sim_time_ns or 0)
        return time.time_ns()

    # -- shutdown --------------------------------------------------------------------------------
    def shutdown(self) -> None:
        if self._closed:
            return
        self.request_shutdown()
        if self._spin_owner == threading.get_ident():
            self._close_pending = True  # called from a callback: close when the spin returns
            return
        with self._spin_lock:
            self._close()

    def _close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._close_pending = False
        self._run_shutdown_hooks()
        for publisher in self._publishers:  # let reliable readers get the last samples
            publisher._wait_for_acks(duration(milliseconds=200))
        with self._entity_lock:
            _detach_all(self._waitset, self._subscriptions)
            for executor in self._executors:
                self._subscriptions.extend(executor._subscriptions)
                executor._close()
            for endpoint in (*self._subscriptions, *self._publishers):
                endpoint._release()  # wrappers held by node code must not keep DDS entities
            self._subscriptions.clear()
            self._executors.clear()
            self._publishers.clear()
            self._timers.clear()
            self._topics.clear()
            # Entities are deleted when their Python objects go; drop children before parents.
            self._waitset = None  # type: ignore[assignment]
            self._guard = None  # type: ignore[assignment]
            self._discovery = None
            self._participant = None  # type: ignore[assignment]
        self._logger.debug('DDS node shut down')
