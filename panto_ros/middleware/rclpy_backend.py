"""rclpy implementation of the node interface (ROS 2 Jazzy).

Thin by design: it mirrors :mod:`panto_ros.middleware.dds_backend` method for method and maps
each call onto the rclpy API; every rclpy call used here is listed with the documentation it was
checked against in ``docs/middleware.md``.  rclpy is imported lazily, inside
:class:`RclpyNode`, so importing this module works without ROS.

Lifecycle
---------
``rclpy.init(args=..., context=own_context, signal_handler_options=NO)`` (SIGINT/SIGTERM are
handled by :func:`~panto_ros.middleware.base.create_node`: they only request shutdown), a
``Node`` with ``declare_parameter(name, default)`` for every declared parameter, a
``SingleThreadedExecutor`` for what rclpy keeps on the node (parameter services, timers); the
node's subscriptions and every ThreadExecutor are served by rclpy's low-level wait set
(:class:`_RclpyThreadExecutor`, see docs/middleware.md). :meth:`RclpyNode.shutdown` does
``destroy_node()`` then ``try_shutdown()`` of the context, once.

Parameters are validated by :mod:`panto_ros.middleware.params` *before* rclpy sees them (same
unknown-name and type rules as the DDS backend); rclpy then applies the same overrides itself.
"""
from __future__ import annotations

import importlib
import os
import threading
import time
from collections.abc import Callable, Mapping
from typing import Any

from panto_ros.errors import MiddlewareError, ParameterError
from panto_ros.middleware import loopback
from panto_ros.middleware.base import (
    MessageInfo, Node, NodeLogger, Publisher, QosProfile, Subscription, ThreadExecutor, Timer,
    resolve_qos,
)
from panto_ros.middleware.params import ParamValue, RosArgs

__all__ = ['RclpyNode', 'import_message_class']


def import_message_class(ros_type: str) -> type:
    """Import the generated Python class of a ROS message type.

    Parameters
    ----------
    ros_type : str
        ``'pkg/msg/Name'``.

    Returns
    -------
    type
        E.g. ``sensor_msgs.msg.JointState``.

    Raises
    ------
    MiddlewareError
        The package is not installed or has no such message.
    """
    parts = ros_type.strip('/').split('/')
    if len(parts) == 2:
        parts = [parts[0], 'msg', parts[1]]
    if len(parts) != 3:
        raise MiddlewareError(f'not a ROS message type name: {ros_type!r}')
    pkg, sub, name = parts
    try:
        module = importlib.import_module(f'{pkg}.{sub}')
        return getattr(module, name)
    except (ImportError, AttributeError) as err:
        raise MiddlewareError(f'message type {ros_type} is not available: {err}') from None


class _Logger(NodeLogger):
    """Adapter over rclpy's RcutilsLogger (same method names)."""

    def __init__(self, logger: Any) -> None:
        self._logger = logger

    def debug(self, message: str) -> Any:
        return self._logger.debug(message)

    def info(self, message: str) -> Any:
        return self._logger.info(message)

    def warning(self, message: str) -> Any:
        return self._logger.warning(message)

    def error(self, message: str) -> Any:
        return self._logger.error(message)

    def fatal(self, message: str) -> Any:
        return self._logger.fatal(message)


class _RclpyPublisher(Publisher):
    def __init__(self, publisher: Any, topic: str, ros_type: str) -> None:
        self._publisher = publisher
        self.topic = topic
        self.msg_type_name = ros_type

    def publish(self, msg: Any) -> None:
        self._publisher.publish(msg)  # raises TypeError for a wrong type, as documented

    def publish_cdr(self, data: bytes) -> None:
        if not isinstance(data, bytes):
            raise TypeError(f'{self.topic}: publish_cdr takes bytes, got {type(data).__name__}')
        self._publisher.publish(data)   # rclpy: bytes -> publish_raw (rmw's serialized message)

    def matched_count(self) -> int:
        return int(self._publisher.get_subscription_count())

    def wait_for_acked(self, timeout_s: float) -> bool:
        from rclpy.duration import Duration
        return bool(self._publisher.wait_for_all_acked(timeout=Duration(
            nanoseconds=max(0, int(timeout_s * 1e9)))))


class _RclpySubscription(Subscription):
    def __init__(self, subscription: Any, topic: str, ros_type: str, node: Any = None) -> None:
        self._subscription = subscription
        self.topic = topic
        self.msg_type_name = ros_type
        self._node = node

    def matched_count(self) -> int:
        return int(self._subscription.get_publisher_count())

    def publisher_ids(self) -> list[str] | None:
        if self._node is None:
            return None
        return [_gid_hex(info.endpoint_gid)
                for info in self._node.get_publishers_info_by_topic(self.topic)]


def _gid_hex(gid: Any) -> str:
    """An rmw gid (bytes or list of ints; 16-byte GUID + padding) as the DDS GUID's hex."""
    return bytes(gid)[:16].hex() if gid is not None else ''


class _RclpyTimer(Timer):
    def __init__(self, timer: Any, period_s: float) -> None:
        self._timer = timer
        self.period_s = float(period_s)

    def cancel(self) -> None:
        self._timer.cancel()

    def is_canceled(self) -> bool:
        return bool(self._timer.is_canceled())


class _RclpyThreadExecutor(ThreadExecutor):
    """Serves its subscriptions from the calling thread with rclpy's own wait set, no executor.

    For a ThreadExecutor the subscriptions live on a hidden helper node (name ``_<node>_rt<k>``,
    hidden from ``ros2 node list`` by the leading underscore) that no executor serves: rclpy
    executors serve whole nodes. The node itself uses one for its own subscriptions too (with its
    wake-up guard condition). :meth:`spin_once` waits in ``_rclpy.WaitSet.wait`` (C, GIL released), then takes
    every sample with ``take_message`` and runs the callbacks in source-timestamp order -- what
    ``rclpy.wait_for_message`` and the executor do inside, without the executor's per-call
    Python (it rebuilds its wait set from every entity of the node, runs one callback per
    ``spin_once`` and wraps it in a task: measured on a 1 kHz round trip, see docs/middleware.md).
    """

    #: Samples taken from one subscription per wake-up (the rest stay queued for the next).
    MAX_TAKE = 64

    def __init__(self, owner: 'RclpyNode', node: Any, guards: tuple[Any, ...] = (),
                 services: Callable[[], Any] | None = None) -> None:
        self._owner = owner
        self._node = node
        self._guards = guards           # rclpy GuardConditions that also end a wait
        self._services = services       # () -> the node's rclpy Services, also waited on
        self._subs: list[tuple[Any, Callable[..., None]]] = []
        self._wait_set: Any = None
        self._handles: tuple[list[Any], list[Any], list[Any]] = ([], [], [])
        self._dispatched = 0
        self.service_ready = False
        """A request for one of ``services`` arrived in a wait (rclpy's executor must take it);
        the owner clears it."""

    def _add(self, subscription: Any, deliver: Callable[..., None]) -> None:
        self._subs.append((subscription, deliver))
        self._wait_set = None           # sized for the subscriptions: rebuilt on the next wait

    def _drain(self) -> int:
        """Take and run what already arrived (also after shutdown was requested)."""
        return self._serve(0.0) if self._subs else 0

    def spin_once(self, timeout_s: float = 0.0) -> int:
        if not self._owner.ok() or not (self._subs or self._guards):
            return 0
        return self._serve(timeout_s)

    def _serve(self, timeout_s: float) -> int:
        """Wait up to ``timeout_s`` for the subscriptions, then take and run what arrived.

        A zero timeout takes from every subscription directly, without the wait set: the 1 kHz
        loop polls like that 5-10 times a cycle while it spins before a deadline, and building
        and waiting on the wait set cost ~25 us a poll in Python and rcl (measured in sim_node's
        loop: 235 us of CPU per cycle), an empty ``take_message`` ~1-2 us.
        """
        try:
            if timeout_s <= 0.0:
                ready: Any = range(len(self._subs))
            else:
                wait_set = self._wait_set
                if wait_set is None:
                    self._handles = ([sub.handle for sub, _ in self._subs],
                                     [guard.handle for guard in self._guards],
                                     [srv.handle for srv in self._services()] if self._services else [])
                    wait_set = self._wait_set = self._owner._rclpy_impl.WaitSet(
                        len(self._subs), len(self._guards), 0, 0, len(self._handles[2]), 0,
                        self._owner._context.handle)
                subs, guards, services = self._handles
                wait_set.clear_entities()
                for handle in subs:
                    wait_set.add_subscription(handle)
                for handle in guards:
                    wait_set.add_guard_condition(handle)
                for handle in services:
                    wait_set.add_service(handle)
                wait_set.wait(max(0, int(timeout_s * 1e9)))
                ready = [i for i in range(len(subs)) if wait_set.is_ready('subscription', i)]
                if services and not self.service_ready:
                    self.service_ready = any(wait_set.is_ready('service', j)
                                             for j in range(len(services)))
            taken = []
            for i in ready:
                sub, deliver = self._subs[i]
                handle = sub.handle
                for _ in range(self.MAX_TAKE):
                    msg_info = handle.take_message(sub.msg_type, sub.raw)
                    if msg_info is None:
                        break
                    taken.append((msg_info[1]['source_timestamp'], i, msg_info, deliver))
        except self._owner._shutdown_errors:
            self._owner._stop.set()
            return 0
        if len(taken) > 1:
            taken.sort(key=lambda item: (item[0], item[1]))   # arrival order across topics
        for _, _, msg_info, deliver in taken:
            deliver(*msg_info)
        return len(taken)

    def _close(self) -> None:
        self._wait_set = None
        self._subs.clear()
        self._node.destroy_node()


class RclpyNode(Node):
    """A node on rclpy.

    Parameters
    ----------
    ros_args : RosArgs
        Parsed command line (its ``ros_args`` are handed to ``rclpy.init``).
    parameters : mapping
        Resolved values (already validated; used for checking rclpy's result).
    declared : mapping
        Declared defaults (what is passed to ``declare_parameter``).
    install_signal_handlers : bool, optional
        Unused here: rclpy's own handlers are never installed (``SignalHandlerOptions.NO``);
        :func:`~panto_ros.middleware.base.create_node` installs the project's handlers.

    Raises
    ------
    MiddlewareError
        rclpy cannot be initialised.
    ParameterError
        rclpy rejected a parameter override (type mismatch).
    """

    backend = 'rclpy'

    def __init__(self, ros_args: RosArgs, parameters: Mapping[str, ParamValue],
                 declared: Mapping[str, ParamValue], *,
                 install_signal_handlers: bool = True) -> None:
        super().__init__(ros_args, parameters)
        import rclpy
        from rclpy.clock import Clock, ClockType
        from rclpy.context import Context
        from rclpy.exceptions import InvalidParameterTypeException
        from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
        from rclpy.node import Node as _RosNode
        from rclpy.signals import SignalHandlerOptions
        from rclpy.exceptions import InvalidHandle
        from rclpy.impl.implementation_singleton import rclpy_implementation

        self._rclpy = rclpy
        self._rclpy_impl = rclpy_implementation
        self._shutdown_errors: tuple[type[BaseException], ...] = (
            KeyboardInterrupt, ExternalShutdownException, InvalidHandle)
        self._stop = threading.Event()
        self._closed = False
        self._dispatched = 0
        self._context = Context()
        # rclpy's own handlers stay off: create_node installs the same handlers as for the DDS
        # backend (the signal requests shutdown; spin returns; shutdown() runs in order), see
        # base.create_node. ``install_signal_handlers`` is honoured there.
        options = SignalHandlerOptions.NO
        # the project's loopback-only rule holds on rclpy too: rmw_cyclonedds_cpp reads
        # CYCLONEDDS_URI, every RMW reads ROS_AUTOMATIC_DISCOVERY_RANGE, both at rclpy.init
        loopback.ensure_loopback_before_participant()
        if not loopback.network_allowed():
            os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
        try:
            rclpy.init(args=['panto_ros'] + list(ros_args.ros_args), context=self._context,
                       signal_handler_options=options)
            # Node name and namespace come from the ROS arguments (-r __node / __ns), which
            # rclpy applies itself from the init arguments.
            self._node = _RosNode(ros_args.node_name, context=self._context)
        except Exception as err:  # rclpy raises RCLError/RuntimeError/ValueError here
            self._context.try_shutdown()
            raise MiddlewareError(f'rclpy could not start node {ros_args.node_name}: {err}') \
                from err
        for name, default in declared.items():
            if self._node.has_parameter(name):  # use_sim_time is declared by rclpy itself
                continue
            try:
                self._node.declare_parameter(name, default)
            except InvalidParameterTypeException as err:
                self.shutdown()
                raise ParameterError(name, parameters.get(name), f'rejected by rclpy: {err}') \
                    from None
        self._parameters = {name: self._node.get_parameter(name).value
                            for name in self._parameters}
        self._logger = _Logger(self._node.get_logger())
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._executor = SingleThreadedExecutor(context=self._context)
        self._executor.add_node(self._node)
        self._wake = self._node.create_guard_condition(lambda: None)
        # the node's own subscriptions are served by a wait set of their own (what a
        # ThreadExecutor does); rclpy's executor serves the rest (parameter services, timers)
        self._fast = _RclpyThreadExecutor(self, self._node, guards=(self._wake,),
                                          services=lambda: list(self._node.services))
        self._timers: list[Any] = []
        self._next_executor_poll = 0.0
        self._thread_executors: list[_RclpyThreadExecutor] = []
        self._make_node = _RosNode

    # -- identity / parameters -------------------------------------------------------------------
    @property
    def logger(self) -> NodeLogger:
        return self._logger

    @property
    def middleware_name(self) -> str:
        try:
            rmw = self._rclpy.get_rmw_implementation_identifier()
        except Exception:  # noqa: BLE001 - only for the log line
            rmw = '?'
        return f'RMW {rmw}, domain {self._context.get_domain_id()}'

    def get_parameter(self, name: str) -> ParamValue:
        if name not in self._parameters:
            return super().get_parameter(name)  # raises ParameterError
        value = self._node.get_parameter(name).value  # may have been set at run time
        return list(value) if isinstance(value, (list, tuple)) or hasattr(value, 'tolist') \
            else value

    # -- endpoints -------------------------------------------------------------------------------
    def resolve_topic_name(self, topic: str) -> str:
        return str(self._node.resolve_topic_name(topic))

    def msg_type(self, ros_type: str) -> type:
        return import_message_class(ros_type)

    def _qos(self, profile: QosProfile) -> Any:
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        return QoSProfile(
            history=HistoryPolicy.KEEP_LAST, depth=profile.depth,
            reliability=ReliabilityPolicy.RELIABLE if profile.reliable
            else ReliabilityPolicy.BEST_EFFORT,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if profile.transient_local
            else DurabilityPolicy.VOLATILE)

    def create_publisher(self, ros_type: str, topic: str,
                         qos: str | QosProfile = 'reliable') -> Publisher:
        # rclpy expands and remaps the name itself (-r from:=to in the init arguments)
        publisher = self._node.create_publisher(self.msg_type(ros_type), topic,
                                                self._qos(resolve_qos(qos)))
        return _RclpyPublisher(publisher, self.resolve_topic_name(topic), ros_type)

    def create_subscription(self, ros_type: str, topic: str, callback: Callable[..., None],
                            qos: str | QosProfile = 'reliable', *, raw: bool = False,
                            with_info: bool = False,
                            executor: ThreadExecutor | None = None) -> Subscription:
        if executor is not None and executor not in self._thread_executors:
            raise MiddlewareError("executor= must come from this node's create_thread_executor()")
        counter: Any = self if executor is None else executor
        if with_info:
            def deliver(msg: Any, info: Any) -> None:  # two parameters: rclpy passes MessageInfo
                counter._dispatched += 1
                callback(msg, MessageInfo(int(info['source_timestamp']),
                                          int(info['received_timestamp']),
                                          _gid_hex(info.get('publisher_gid'))))
        else:
            def deliver(msg: Any) -> None:  # type: ignore[misc]
                counter._dispatched += 1
                callback(msg)
        def deliver_taken(msg: Any, info: Any) -> None:   # (msg, info) from take_message
            counter._dispatched += 1
            if with_info:
                callback(msg, MessageInfo(int(info['source_timestamp']),
                                          int(info['received_timestamp']),
                                          _gid_hex(info.get('publisher_gid'))))
            else:
                callback(msg)

        full = self.resolve_topic_name(topic)
        if executor is None:
            # on the node itself (``ros2 node info`` lists it); taken by the wait-set server in
            # spin/spin_once, and by rclpy's executor if that gets to a sample first
            subscription = self._node.create_subscription(
                self.msg_type(ros_type), topic, deliver, self._qos(resolve_qos(qos)), raw=raw)
            self._fast._add(subscription, deliver_taken)
        else:  # the helper node ignores the command line: give it the name resolved here
            subscription = executor._node.create_subscription(  # type: ignore[attr-defined]
                self.msg_type(ros_type), full, deliver_taken, self._qos(resolve_qos(qos)),
                raw=raw)
            executor._add(subscription, deliver_taken)  # type: ignore[attr-defined]
        return _RclpySubscription(subscription, full, ros_type, self._node)

    def create_thread_executor(self) -> ThreadExecutor:
        name = f'_{self._node.get_name()}_rt{len(self._thread_executors)}'
        try:
            helper = self._make_node(name, namespace=self._node.get_namespace(),
                                     context=self._context, use_global_arguments=False,
                                     start_parameter_services=False)
        except Exception as err:  # noqa: BLE001 - rclpy raises RCLError/ValueError here
            raise MiddlewareError(f'rclpy could not create helper node {name}: {err}') from err
        thread_executor = _RclpyThreadExecutor(self, helper)
        self._thread_executors.append(thread_executor)
        return thread_executor

    def create_timer(self, period_s: float, callback: Callable[[], None]) -> Timer:
        if not period_s > 0.0:
            raise ValueError(f'timer period must be > 0 s, got {period_s}')
        def tick() -> None:
            self._dispatched += 1
            callback()

        timer = self._node.create_timer(period_s, tick, clock=self._steady)
        self._timers.append(timer)
        return _RclpyTimer(timer, period_s)

    # -- execution -------------------------------------------------------------------------------
    def ok(self) -> bool:
        return not self._stop.is_set() and not self._closed and self._context.ok()

    def request_shutdown(self) -> None:
        self._stop.set()
        try:
            self._wake.trigger()
        except Exception:  # noqa: BLE001 - already destroyed: nothing to wake
            pass

    #: rclpy's executor is run when one of the node's services has a request (our wait set
    #: waits on them too), when a timer is due, and otherwise this often [s], for what only it
    #: waits on (rclpy's QoS-event waitables, a service created after our wait set).  Each run
    #: rebuilds its wait set in Python with the GIL held for ~0.1-0.3 ms: polled at 20 Hz
    #: (0.05 s, before), that alone put sim_node's p99 period error at 0.26-0.57 ms on rclpy
    #: (the loop thread waiting for the GIL; 0.04-0.06 ms at 1 Hz, 30 s runs, `--cpus 0/1`) and
    #: delayed the damper's answer in the same cycles.
    EXECUTOR_POLL_S = 1.0

    def _serve(self, timeout_s: float | None) -> None:
        """Wait up to ``timeout_s`` (None: one poll period) for our subscriptions, run what
        arrived, then poll rclpy's executor if a timer is due or the poll period has passed."""
        self._log_backend_once()
        now = time.monotonic()
        wait = self.EXECUTOR_POLL_S if timeout_s is None else max(0.0, timeout_s)
        wait = min(wait, max(0.0, self._next_executor_poll - now))
        for timer in self._timers:
            if not timer.is_canceled():
                wait = min(wait, max(0.0, timer.time_until_next_call() * 1e-9))
        self._fast.spin_once(wait)
        now = time.monotonic()
        due = self._fast.service_ready or now >= self._next_executor_poll or any(
            not t.is_canceled() and t.time_until_next_call() <= 0 for t in self._timers)
        if due:
            self._fast.service_ready = False
            for _ in range(100):                  # one callback per rclpy spin_once
                before = self._dispatched
                self._executor.spin_once(timeout_sec=0.0)
                if self._dispatched == before:
                    break
            self._next_executor_poll = now + self.EXECUTOR_POLL_S

    def spin(self) -> None:
        try:
            while self.ok():
                self._serve(None)
        except self._shutdown_errors:
            self._stop.set()

    def drain(self) -> int:
        executed = 0
        if self._closed or not self._context.ok():
            return 0  # after an rclpy-level shutdown the middleware queues are gone
        try:
            for _ in range(10_000):
                before = self._dispatched
                self._fast._drain()
                self._executor.spin_once(timeout_sec=0.0)
                if self._dispatched == before:
                    break
                executed += self._dispatched - before
        except self._shutdown_errors:
            pass
        return executed

    def spin_once(self, timeout_s: float | None = None) -> None:
        if not self.ok():
            return
        try:
            self._serve(timeout_s)
        except self._shutdown_errors:
            self._stop.set()

    # -- time ------------------------------------------------------------------------------------
    def now_ns(self) -> int:
        return int(self._node.get_clock().now().nanoseconds)

    # -- shutdown --------------------------------------------------------------------------------
    def shutdown(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._stop.set()
        self._run_shutdown_hooks()
        try:
            for thread_executor in getattr(self, '_thread_executors', ()):
                thread_executor._close()
            fast = getattr(self, '_fast', None)
            if fast is not None:
                fast._wait_set = None
                fast._subs.clear()
            executor = getattr(self, '_executor', None)
            if executor is not None:
                executor.shutdown(timeout_sec=1.0)
            node = getattr(self, '_node', None)
            if node is not None:
                node.destroy_node()
        finally:
            self._context.try_shutdown()
