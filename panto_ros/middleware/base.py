"""The one pub/sub/timer/parameter interface that panto_ros node code uses.

Node programs never import rclpy or cyclonedds.  They call :func:`create_node` and use the
returned :class:`Node`; the backend is rclpy when it can be imported (a sourced ROS 2 Jazzy) and
Cyclone DDS otherwise, speaking the ROS 2 wire conventions either way.  ``PANTO_BACKEND=dds`` or
``PANTO_BACKEND=rclpy`` forces one.  Node code must not branch on the backend.

Usage
-----
1. Create the node with its declared parameters (defaults define the types)::

       node = create_node('sim_node', args=sys.argv[1:],
                          parameters={'rate_hz': 1000.0, 'case': 2})

   ``--ros-args --params-file F``, ``-p name:=value`` and ``-r __node:=other`` are honoured;
   an unknown parameter for this node or a wrong type raises
   :class:`~panto_ros.errors.ParameterError` naming it (see :func:`run_main` for the exit code).
2. Read parameters: ``node.get_parameter('rate_hz')`` returns the plain Python value.
3. Message classes: ``JointState = node.msg_type('sensor_msgs/msg/JointState')``; build with
   ``JointState()`` and set fields; set stamps with :func:`set_stamp`.
4. Endpoints: ``pub = node.create_publisher(type, topic, qos='reliable')``,
   ``node.create_subscription(type, topic, callback, qos='reliable')``,
   ``node.create_timer(period_s, callback)``.
5. Run: ``node.spin()`` until shutdown (SIGINT/SIGTERM or :meth:`Node.request_shutdown`), or
   ``node.spin_once(timeout_s)`` / ``node.wait_for(predicate, timeout_s)`` from your own loop.
   Callbacks always run in the thread that spins.
6. Always finish with ``node.shutdown()`` (idempotent), e.g. in ``finally`` or via ``with``.

QoS profiles
------------
``'reliable'``
    ROS default: RELIABLE, VOLATILE, KEEP_LAST 10.
``'sensor'``
    ``qos_profile_sensor_data``: BEST_EFFORT, VOLATILE, KEEP_LAST 5.  Note that a best-effort
    writer does not match a reliable reader.
``'latched'``
    RELIABLE, TRANSIENT_LOCAL, KEEP_LAST 1: late joiners get the last sample.  A transient-local
    reader does not match a volatile writer.
"""
from __future__ import annotations

import abc
import importlib
import logging
import os
import re
import signal
import sys
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

from panto_ros.errors import MiddlewareError, ParameterError, PantoError
from panto_ros.middleware import params as _params
from panto_ros.middleware.params import ParamValue, RosArgs

__all__ = [
    'BACKEND_ENV', 'QosProfile', 'QOS_PROFILES', 'resolve_qos', 'MessageInfo', 'Publisher',
    'Subscription', 'Timer', 'Node', 'create_node', 'select_backend', 'set_stamp', 'stamp_to_ns',
    'run_main', 'NodeLogger',
]

#: Environment variable that forces the backend: ``dds`` or ``rclpy``.
BACKEND_ENV = 'PANTO_BACKEND'
_NODE_NAME = re.compile(r'^[A-Za-z_][A-Za-z0-9_]*$')


@dataclass(frozen=True)
class QosProfile:
    """A backend-neutral QoS profile (the subset panto_ros uses).

    Attributes
    ----------
    reliable : bool
        RELIABLE (True) or BEST_EFFORT.
    transient_local : bool
        TRANSIENT_LOCAL (True) or VOLATILE durability.
    depth : int
        KEEP_LAST history depth.
    """

    reliable: bool = True
    transient_local: bool = False
    depth: int = 10

    @property
    def reliability_name(self) -> str:
        """``'reliable'`` or ``'best_effort'``."""
        return 'reliable' if self.reliable else 'best_effort'

    @property
    def durability_name(self) -> str:
        """``'transient_local'`` or ``'volatile'``."""
        return 'transient_local' if self.transient_local else 'volatile'


#: The named profiles accepted wherever a ``qos`` argument is taken.
QOS_PROFILES: dict[str, QosProfile] = {
    'reliable': QosProfile(reliable=True, transient_local=False, depth=10),
    'sensor': QosProfile(reliable=False, transient_local=False, depth=5),
    'latched': QosProfile(reliable=True, transient_local=True, depth=1),
}


def resolve_qos(qos: str | QosProfile) -> QosProfile:
    """Return the profile for a name or a profile.

    Parameters
    ----------
    qos : str or QosProfile
        ``'reliable'``, ``'sensor'``, ``'latched'`` or an explicit profile.

    Returns
    -------
    QosProfile
        The profile.

    Raises
    ------
    ValueError
        Unknown profile name, or depth < 1.
    """
    if isinstance(qos, QosProfile):
        profile = qos
    else:
        try:
            profile = QOS_PROFILES[qos]
        except KeyError:
            raise ValueError(f'unknown QoS profile {qos!r}; use one of '
                             f'{", ".join(QOS_PROFILES)} or a QosProfile') from None
    if profile.depth < 1:
        raise ValueError(f'QoS depth must be >= 1, got {profile.depth}')
    return profile


class MessageInfo(NamedTuple):
    """Reception metadata handed to callbacks created with ``with_info=True``.

    Attributes
    ----------
    source_timestamp_ns : int
        Writer's time of publication, ns since the Unix epoch.
    received_timestamp_ns : int
        Time the sample was taken from the middleware by this process, ns since the epoch.
    publisher_id : str
        Identity of the writer of this sample, as :meth:`Subscription.publisher_ids` lists it:
        its DDS GUID as 32 hex digits; ``''`` where the backend cannot tell (rclpy up to Jazzy
        passes no publisher gid with a message).
    """

    source_timestamp_ns: int
    received_timestamp_ns: int
    publisher_id: str = ''


class NodeLogger(abc.ABC):
    """What ``node.logger`` offers (rclpy's RcutilsLogger has the same methods)."""

    @abc.abstractmethod
    def debug(self, message: str) -> Any:
        """Log at DEBUG."""

    @abc.abstractmethod
    def info(self, message: str) -> Any:
        """Log at INFO."""

    @abc.abstractmethod
    def warning(self, message: str) -> Any:
        """Log at WARN."""

    @abc.abstractmethod
    def error(self, message: str) -> Any:
        """Log at ERROR."""

    @abc.abstractmethod
    def fatal(self, message: str) -> Any:
        """Log at FATAL."""

    def warn(self, message: str) -> Any:
        """Alias of :meth:`warning` (rclpy spelling)."""
        return self.warning(message)


class Publisher(abc.ABC):
    """A publisher returned by :meth:`Node.create_publisher`."""

    #: Fully qualified topic name (after remapping).
    topic: str
    #: ROS message type name.
    msg_type_name: str

    @abc.abstractmethod
    def publish(self, msg: Any) -> None:
        """Publish one message (thread-safe; may be called from any thread).

        Parameters
        ----------
        msg : message
            An instance of ``node.msg_type(self.msg_type_name)``.

        Raises
        ------
        TypeError
            ``msg`` is not of the publisher's type.
        MiddlewareError
            The middleware refused the sample.
        """

    def publish_cdr(self, data: bytes) -> None:
        """Publish one message already serialized: plain CDR with its 4-byte encapsulation
        header (what :mod:`panto_ros.middleware.cdr` encodes and a rosbag2 MCAP stores).

        The bytes are sent as they are: they must be a message of the publisher's type.

        Raises
        ------
        TypeError
            ``data`` is not bytes.
        MiddlewareError
            The middleware refused the sample.
        """
        raise NotImplementedError(f'{type(self).__name__} cannot publish serialized messages')

    @abc.abstractmethod
    def matched_count(self) -> int:
        """Return the number of subscriptions currently matched with this publisher."""

    @abc.abstractmethod
    def wait_for_acked(self, timeout_s: float) -> bool:
        """Block until every reliable subscriber acknowledged all samples sent so far.

        Parameters
        ----------
        timeout_s : float
            Maximum wait [s].

        Returns
        -------
        bool
            True if everything was acknowledged in time (also when nothing is matched).
        """


class Subscription(abc.ABC):
    """A subscription returned by :meth:`Node.create_subscription`."""

    topic: str
    msg_type_name: str

    @abc.abstractmethod
    def matched_count(self) -> int:
        """Return the number of publishers currently matched with this subscription."""

    def publisher_ids(self) -> list[str] | None:
        """Identities of the matched writers (see :attr:`MessageInfo.publisher_id`).

        ``None`` if the backend cannot list them.
        """
        return None


class Timer(abc.ABC):
    """A periodic timer returned by :meth:`Node.create_timer`."""

    period_s: float

    @abc.abstractmethod
    def cancel(self) -> None:
        """Stop calling the callback (idempotent)."""

    @abc.abstractmethod
    def is_canceled(self) -> bool:
        """Return True once :meth:`cancel` was called."""


class ThreadExecutor(abc.ABC):
    """Runs the callbacks of its subscriptions in the one thread that calls :meth:`spin_once`.

    Returned by :meth:`Node.create_thread_executor`.  Subscriptions created with
    ``executor=`` this are never served by the node's own :meth:`Node.spin`: a realtime loop
    thread waits for its inputs itself, so a sample that arrives wakes the loop thread directly
    instead of being handed over from the spinning thread (one wake-up and one GIL hand-off
    fewer on the latency path).
    """

    @abc.abstractmethod
    def spin_once(self, timeout_s: float = 0.0) -> int:
        """Wait up to ``timeout_s`` [s] for a sample (0: do not wait), run the callbacks of
        everything received, in arrival order, and return how many ran."""


class Node(abc.ABC):
    """A ROS-style node on one backend.

    Subclasses implement the abstract methods; parameter handling, topic-name resolution and
    :meth:`wait_for` are shared here so both backends behave the same.
    """

    #: 'dds' or 'rclpy' (for diagnostics and logs only; never branch on it).
    backend: str = ''

    @property
    def middleware_name(self) -> str:
        """What carries the samples, for the start-up log line (e.g. ``RMW rmw_cyclonedds_cpp``)."""
        return ''

    def _log_backend_once(self) -> None:
        """Log ``backend <name>, <middleware>`` at INFO once, when the node first spins (not at
        creation: a node that stops on a bad parameter keeps its one-line error)."""
        if not getattr(self, '_backend_logged', False):
            self._backend_logged = True
            self.logger.info(f'backend {self.backend}, {self.middleware_name}')

    def __init__(self, ros_args: RosArgs, parameters: Mapping[str, ParamValue]) -> None:
        self._ros_args = ros_args
        self._parameters: dict[str, ParamValue] = dict(parameters)
        self._shutdown_hooks: list[Callable[[], None]] = []

    def _run_shutdown_hooks(self) -> None:
        """Run (once) the callables registered in ``_shutdown_hooks``, newest first."""
        hooks, self._shutdown_hooks = self._shutdown_hooks, []
        for hook in reversed(hooks):
            hook()

    # -- identity --------------------------------------------------------------------------------
    @property
    def name(self) -> str:
        """Node name (after ``-r __node:=`` remapping)."""
        return self._ros_args.node_name

    @property
    def namespace(self) -> str:
        """Node namespace, ``'/'`` by default."""
        return self._ros_args.namespace

    @property
    def fully_qualified_name(self) -> str:
        """``/namespace/name``."""
        return self._ros_args.fully_qualified_name

    @property
    def extra_args(self) -> list[str]:
        """Command-line arguments that were not ROS arguments."""
        return list(self._ros_args.unparsed)

    @property
    @abc.abstractmethod
    def logger(self) -> NodeLogger:
        """The node's logger (``info``, ``warn``/``warning``, ``error``, ``debug``, ``fatal``)."""

    # -- parameters ------------------------------------------------------------------------------
    def get_parameter(self, name: str) -> ParamValue:
        """Return a parameter's current value.

        Parameters
        ----------
        name : str
            Declared parameter name (dotted for nested names).

        Returns
        -------
        bool, int, float, str or list
            The value (lists are copies).

        Raises
        ------
        ParameterError
            The parameter was not declared.
        """
        try:
            value = self._parameters[name]
        except KeyError:
            raise ParameterError(name, None, f'not declared by node {self.name}') from None
        return list(value) if isinstance(value, list) else value

    @property
    def parameters(self) -> dict[str, ParamValue]:
        """All declared parameters and their values (a copy)."""
        return {name: self.get_parameter(name) for name in self._parameters}

    # -- names -----------------------------------------------------------------------------------
    def resolve_topic_name(self, topic: str) -> str:
        """Expand a topic name as ROS does and apply ``-r from:=to`` remaps.

        Parameters
        ----------
        topic : str
            Absolute (``/a/b``), relative (``a/b``, resolved in the node's namespace) or private
            (``~/a``) name.

        Returns
        -------
        str
            Fully qualified name.

        Raises
        ------
        ValueError
            An invalid topic name.
        """
        ns = self.namespace.rstrip('/')
        if topic.startswith('~'):
            full = f'{ns}/{self.name}{topic[1:]}'
        elif topic.startswith('/'):
            full = topic
        else:
            full = f'{ns}/{topic}'
        if not re.fullmatch(r'(/[A-Za-z_][A-Za-z0-9_]*)+', full):
            raise ValueError(f'invalid topic name {topic!r} (expanded {full!r})')
        for source, target in self._ros_args.remaps.items():
            source_full = source if source.startswith('/') else f'{ns}/{source}'
            if source_full == full:
                return target if target.startswith('/') else f'{ns}/{target}'
        return full

    # -- endpoints -------------------------------------------------------------------------------
    @abc.abstractmethod
    def msg_type(self, ros_type: str) -> type:
        """Return the message class of a ROS type on this backend.

        Parameters
        ----------
        ros_type : str
            ``'pkg/msg/Name'``.

        Returns
        -------
        type
            The IdlStruct class (DDS) or the generated ROS class (rclpy).

        Raises
        ------
        MiddlewareError
            The type is not available on this backend.
        """

    @abc.abstractmethod
    def create_publisher(self, ros_type: str, topic: str,
                         qos: str | QosProfile = 'reliable') -> Publisher:
        """Create a publisher.

        Parameters
        ----------
        ros_type : str
            ``'pkg/msg/Name'``.
        topic : str
            Topic name (see :meth:`resolve_topic_name`).
        qos : str or QosProfile, optional
            ``'reliable'`` (default), ``'sensor'`` or ``'latched'``.

        Returns
        -------
        Publisher
            The publisher.
        """

    @abc.abstractmethod
    def create_subscription(self, ros_type: str, topic: str, callback: Callable[..., None],
                            qos: str | QosProfile = 'reliable', *, raw: bool = False,
                            with_info: bool = False,
                            executor: ThreadExecutor | None = None) -> Subscription:
        """Create a subscription.

        Parameters
        ----------
        ros_type : str
            ``'pkg/msg/Name'``.
        topic : str
            Topic name.
        callback : callable
            ``callback(msg)``, or ``callback(msg, info)`` with ``with_info=True`` where ``info``
            is a :class:`MessageInfo`.  Runs in the spinning thread (or the ``executor``'s).
        qos : str or QosProfile, optional
            Requested QoS; must be compatible with the publishers' (see the module docstring).
        raw : bool, optional
            Deliver the serialized CDR bytes (with the 4-byte encapsulation header, as stored in
            rosbag2) instead of a message object.
        with_info : bool, optional
            Pass a :class:`MessageInfo` as the second argument.
        executor : ThreadExecutor, optional
            Serve this subscription from that executor's thread instead of the node's spin.

        Returns
        -------
        Subscription
            The subscription.
        """

    @abc.abstractmethod
    def create_thread_executor(self) -> ThreadExecutor:
        """Create a :class:`ThreadExecutor` (for the inputs of a realtime loop thread).

        Its owner must stop calling :meth:`ThreadExecutor.spin_once` before :meth:`shutdown`.
        """

    @abc.abstractmethod
    def create_timer(self, period_s: float, callback: Callable[[], None]) -> Timer:
        """Create a periodic timer on the steady clock.

        Missed periods are skipped, not replayed; the callback runs in the spinning thread.

        Parameters
        ----------
        period_s : float
            Period [s], > 0.
        callback : callable
            ``callback()``.

        Returns
        -------
        Timer
            The timer.
        """

    # -- execution -------------------------------------------------------------------------------
    @abc.abstractmethod
    def spin(self) -> None:
        """Execute callbacks until shutdown is requested (SIGINT, SIGTERM or
        :meth:`request_shutdown`); returns normally then."""

    @abc.abstractmethod
    def spin_once(self, timeout_s: float | None = None) -> None:
        """Wait up to ``timeout_s`` for work, and execute what is ready.

        Parameters
        ----------
        timeout_s : float or None, optional
            Maximum wait [s]; None waits until something is ready or shutdown is requested.
        """

    def wait_for(self, predicate: Callable[[], bool], timeout_s: float) -> bool:
        """Spin until ``predicate()`` is true, the timeout expires or shutdown is requested.

        Parameters
        ----------
        predicate : callable
            Condition, evaluated before each wait.
        timeout_s : float
            Maximum total wait [s].

        Returns
        -------
        bool
            Whether the predicate became true.
        """
        deadline = time.monotonic() + timeout_s
        while True:
            if predicate():
                return True
            remaining = deadline - time.monotonic()
            if remaining <= 0.0 or not self.ok():
                return bool(predicate())
            self.spin_once(min(remaining, 0.05))

    @abc.abstractmethod
    def drain(self) -> int:
        """Run the callbacks of every sample already received, without waiting.

        Unlike :meth:`spin_once` this also works after shutdown was requested (until
        :meth:`shutdown`), so a recorder can write what arrived before the signal.

        Returns
        -------
        int
            Number of callbacks executed.
        """

    def wait_for_subscribers(self, publisher: Publisher, count: int = 1, timeout_s: float = 10.0,
                             settle_s: float = 0.25) -> bool:
        """Wait until ``publisher`` has ``count`` matched subscriptions, then settle.

        DDS discovery is asymmetric: the writer can see a reader (``matched_count``) a moment
        before that reader has matched the writer, and a sample written in between is not
        delivered to it.  After the count is reached this keeps spinning ``settle_s`` more so
        the subscribers' side has matched too.  (A 1 kHz loop that must not lose its first
        samples should call this before it starts.)

        Parameters
        ----------
        publisher : Publisher
            A publisher of this node.
        count : int, optional
            Subscriptions to wait for.
        timeout_s : float, optional
            Maximum wait for the count [s].
        settle_s : float, optional
            Extra spinning after the count is reached [s].

        Returns
        -------
        bool
            Whether the count was reached.
        """
        if not self.wait_for(lambda: publisher.matched_count() >= count, timeout_s):
            return False
        self.wait_for(lambda: not self.ok(), settle_s)
        return publisher.matched_count() >= count

    @abc.abstractmethod
    def ok(self) -> bool:
        """Return False once shutdown was requested."""

    @abc.abstractmethod
    def request_shutdown(self) -> None:
        """Make :meth:`spin` return and :meth:`ok` false; safe from any thread or a signal."""

    @abc.abstractmethod
    def now_ns(self) -> int:
        """Return the node's ROS time in ns since the epoch (sim time if ``use_sim_time``)."""

    @abc.abstractmethod
    def shutdown(self) -> None:
        """Release every endpoint and the middleware context; idempotent."""

    def __enter__(self) -> Node:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.shutdown()


# -- helpers shared by node code -----------------------------------------------------------------
def set_stamp(time_msg: Any, ns: int) -> Any:
    """Set a ``builtin_interfaces/Time`` (``header.stamp``, ``clock``) from ns since the epoch.

    Parameters
    ----------
    time_msg : builtin_interfaces/msg/Time
        Either backend's Time instance; modified in place.
    ns : int
        Time [ns], >= 0.

    Returns
    -------
    builtin_interfaces/msg/Time
        ``time_msg``.
    """
    ns = int(ns)
    if ns < 0:
        raise ValueError(f'negative time stamp: {ns} ns')
    time_msg.sec, time_msg.nanosec = divmod(ns, 1_000_000_000)
    return time_msg


def stamp_to_ns(time_msg: Any) -> int:
    """Return a ``builtin_interfaces/Time`` as ns since the epoch.

    Parameters
    ----------
    time_msg : builtin_interfaces/msg/Time
        Either backend's Time instance.

    Returns
    -------
    int
        ``sec * 1e9 + nanosec``.
    """
    return int(time_msg.sec) * 1_000_000_000 + int(time_msg.nanosec)


def select_backend() -> str:
    """Choose the backend: ``PANTO_BACKEND`` if set, else rclpy if importable, else dds.

    Returns
    -------
    str
        ``'rclpy'`` or ``'dds'``.

    Raises
    ------
    MiddlewareError
        ``PANTO_BACKEND`` has another value, or names a backend that cannot be imported.
    """
    forced = os.environ.get(BACKEND_ENV, '').strip().lower()
    if forced:
        if forced not in ('dds', 'rclpy'):
            raise MiddlewareError(f'{BACKEND_ENV}={forced!r}: expected dds or rclpy')
        return forced
    try:
        importlib.import_module('rclpy')
    except ImportError:
        return 'dds'
    return 'rclpy'


def create_node(name: str, args: Sequence[str] | None = None,
                parameters: Mapping[str, ParamValue] | None = None, *,
                backend: str | None = None, install_signal_handlers: bool = True) -> Node:
    """Create a node on the selected backend.

    Parameters
    ----------
    name : str
        Default node name (``-r __node:=other`` overrides it).
    args : sequence of str, optional
        Command line without the program name (``sys.argv[1:]``); ROS arguments follow
        ``--ros-args``.
    parameters : mapping, optional
        Declared parameters ``{name: default}``; each default fixes the parameter's type.
        ``use_sim_time`` (default False) is always declared.
    backend : str, optional
        ``'dds'`` or ``'rclpy'``; default :func:`select_backend`.
    install_signal_handlers : bool, optional
        Make SIGINT and SIGTERM request shutdown so that :meth:`Node.spin` returns and the
        caller's ``finally`` runs (only possible from the main thread).

    Returns
    -------
    Node
        The node.

    Raises
    ------
    ParameterError
        Bad ROS arguments, an unknown parameter or a wrong type (names the parameter).
    MiddlewareError
        The backend cannot start.
    ValueError
        Invalid node name or a bad declared default.
    """
    if not _NODE_NAME.match(name):
        raise ValueError(f'invalid node name {name!r}')
    ros_args = _params.parse_ros_args(args, name)
    if not _NODE_NAME.match(ros_args.node_name):
        raise ParameterError('__node', ros_args.node_name, 'invalid node name')
    values = _params.resolve_parameters(parameters or {}, ros_args)
    _apply_process_scheduling()
    chosen = backend or select_backend()
    if chosen == 'dds':
        from panto_ros.middleware import dds_backend
        node: Node = dds_backend.DdsNode(ros_args, values)
    elif chosen == 'rclpy':
        from panto_ros.middleware import rclpy_backend
        node = rclpy_backend.RclpyNode(ros_args, values, dict(parameters or {}),
                                       install_signal_handlers=install_signal_handlers)
    else:
        raise MiddlewareError(f'unknown backend {chosen!r}')
    if install_signal_handlers:
        # Both backends: the signal only requests shutdown; spin() returns, the caller's finally
        # runs node.shutdown() in order. (rclpy's own handlers, SignalHandlerOptions.ALL, shut
        # the context down from the signal -- under a loop thread that still publishes that gave
        # "RCLError: publisher's context is invalid" tracebacks and non-zero exits; they are not
        # installed, see rclpy_backend.)
        _install_signal_handlers(node)
    return node


#: Environment variable: SCHED_FIFO priority (1-99) for node processes; unset or 0 = off.
RT_PRIORITY_ENV = 'PANTO_RT_PRIORITY'
#: Environment variable: the CPUs a node process may run on (``'0'``, ``'0,2'``, ``'0-1'``);
#: unset = all.
CPUS_ENV = 'PANTO_CPUS'


def parse_cpu_list(text: str) -> set[int]:
    """CPU numbers of a Linux cpu-list (``'0'``, ``'0,2'``, ``'0-3'``, ``'0-1,4'``).

    Raises
    ------
    ValueError
        The text is not such a list (the message says which part).
    """
    cpus: set[int] = set()
    for part in text.split(','):
        part = part.strip()
        lo, dash, hi = part.partition('-')
        if not (lo.isdigit() and (not dash or hi.isdigit())):
            raise ValueError(f'{part!r} is not a CPU number or range (e.g. 0, 0-1, 0,2)')
        first, last = int(lo), int(hi) if dash else int(lo)
        if last < first:
            raise ValueError(f'range {part!r} runs backwards')
        cpus.update(range(first, last + 1))
    return cpus


def _apply_process_scheduling() -> None:
    """Pin this process (``PANTO_CPUS``) and run it under SCHED_FIFO (``PANTO_RT_PRIORITY``).

    Called before the backend starts its threads, so every thread of the process -- the
    middleware's receive threads included -- inherits both. Opt-in, for the realtime deployment
    of a 1 kHz loop (``panto launch --rt-priority P --cpus L`` sets them per node role). A
    malformed value is a :class:`ParameterError` naming the variable; a host that refuses a
    valid one (no privilege, no RT support, no such CPU) gets a warning and keeps the defaults.
    """
    log = logging.getLogger('panto_ros')
    cpus_text = os.environ.get(CPUS_ENV, '').strip()
    if cpus_text:
        try:
            cpus = parse_cpu_list(cpus_text)
        except ValueError as err:
            raise ParameterError(CPUS_ENV, cpus_text, str(err)) from None
        try:
            os.sched_setaffinity(0, cpus)
        except (AttributeError, OSError) as err:
            log.warning(f'{CPUS_ENV}={cpus_text!r}: CPU affinity not applied ({err}); all CPUs')
    value = os.environ.get(RT_PRIORITY_ENV, '').strip()
    if not value or value == '0':
        return
    try:
        prio = int(value)
    except ValueError:
        prio = -1
    if not 1 <= prio <= 99:
        raise ParameterError(RT_PRIORITY_ENV, value, 'must be an integer 1..99 (0 or unset: off)')
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(prio))
    except (AttributeError, OSError) as err:
        log.warning(f'{RT_PRIORITY_ENV}={value!r}: SCHED_FIFO not applied ({err}); normal scheduling')


#: A SIGINT this long [s] after shutdown was requested raises KeyboardInterrupt (the escape
#: hatch for a node that hangs in its shutdown). Earlier repeats are ignored: under
#: ``ros2 launch`` a Ctrl-C reaches each node twice (the terminal's process group, then launch).
FORCE_INTERRUPT_AFTER_S = 3.0


def _install_signal_handlers(node: Node) -> None:
    """SIGINT/SIGTERM -> node.request_shutdown(); restored by node.shutdown().

    A SIGINT more than :data:`FORCE_INTERRUPT_AFTER_S` after the first request raises
    KeyboardInterrupt (a callback that never returns can still be interrupted); :func:`run_main`
    turns that into exit code 130 without a traceback.
    """
    if threading.current_thread() is not threading.main_thread():
        return
    first: list[float] = []

    def handler(signum: int, _frame: object) -> None:
        if first and signum == signal.SIGINT \
                and time.monotonic() - first[0] > FORCE_INTERRUPT_AFTER_S:
            raise KeyboardInterrupt
        if not first:
            first.append(time.monotonic())
        node.request_shutdown()

    previous = {signum: signal.getsignal(signum) for signum in (signal.SIGINT, signal.SIGTERM)}
    for signum in previous:
        signal.signal(signum, handler)

    def late(signum: int, frame: object) -> None:
        # after a signal-requested shutdown: a repeat within FORCE_INTERRUPT_AFTER_S is the same
        # stop (ros2 launch's SIGINT after the terminal's), later ones go to the old handler
        if time.monotonic() - first[0] <= FORCE_INTERRUPT_AFTER_S:
            return
        for num, old in previous.items():
            signal.signal(num, old if old is not None else signal.SIG_DFL)
        signal.raise_signal(signum)

    def restore() -> None:
        if threading.current_thread() is threading.main_thread():
            for signum, old in previous.items():
                # stopped by a signal: the process is ending, and a second SIGINT (under
                # ros2 launch one arrives right after the first) must not turn the clean end
                # into a KeyboardInterrupt (exit 130) or a SIGTERM into death by signal
                signal.signal(signum, late if first else (old if old is not None else signal.SIG_DFL))

    node._shutdown_hooks.append(restore)


def run_main(body: Callable[[Sequence[str] | None], Any], args: Sequence[str] | None = None,
             name: str = 'panto_ros') -> int:
    """Run a node's body and turn project errors into exit codes with a one-line message.

    Parameters
    ----------
    body : callable
        ``body(args)``; its return value is ignored unless it is an int (the exit code).
    args : sequence of str, optional
        Command line without the program name; default ``sys.argv[1:]``.
    name : str, optional
        Program name for the message.

    Returns
    -------
    int
        0 on success (also when stopped by SIGINT/SIGTERM: the node's spin returns and its body
        ends normally), 2 for a :class:`~panto_ros.errors.ParameterError` (bad configuration),
        1 for any other :class:`~panto_ros.errors.PantoError`, 130 for a KeyboardInterrupt (a
        SIGINT during start-up, or the forced interrupt of a hung shutdown), without traceback.
    """
    if args is None:
        args = sys.argv[1:]
    console = _console_logger()
    try:
        code = body(args)
    except KeyboardInterrupt:
        # a SIGINT before the node installed its handlers (start-up) or the forced interrupt of
        # a hung shutdown (see _install_signal_handlers): stopped by the user, no traceback
        console.warning(f'{name}: interrupted')
        return 130
    except ParameterError as err:
        console.debug('parameter error', exc_info=True)
        console.error(f'{name}: parameter error: {err}')
        return 2
    except PantoError as err:
        console.debug('error', exc_info=True)
        console.error(f'{name}: error: {err}')
        return 1
    return code if isinstance(code, int) else 0


def _console_logger() -> logging.Logger:
    """Logger for one-line fatal messages of node programs (plain text on stderr)."""
    logger = logging.getLogger('panto_ros.console')
    if not logger.handlers:
        handler = logging.StreamHandler()
        handler.setFormatter(logging.Formatter('%(message)s'))
        logger.addHandler(handler)
        logger.propagate = False
        logger.setLevel(logging.INFO)
    return logger
