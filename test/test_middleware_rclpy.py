"""The rclpy backend against a minimal stand-in of the rclpy API (no ROS 2 on this machine).

The stand-in implements only the documented signatures the backend relies on (see
docs/middleware.md for the pages they were checked against) and fails loudly on anything else,
so these tests catch a wrong call shape, a missing argument or a wrong callback arity -- not
rclpy's behaviour itself.  No DDS participant is created.
"""
from __future__ import annotations

import inspect
import sys
import types
from dataclasses import dataclass

import pytest

from panto_ros.errors import MiddlewareError, ParameterError
from panto_ros.middleware import MessageInfo, create_node

CALLS: list[tuple] = []


class InvalidParameterTypeException(Exception):
    def __init__(self, parameter: object, expected_type: str) -> None:
        self.parameter = parameter
        super().__init__(f'{parameter} expected {expected_type}')


class ExternalShutdownException(Exception):
    pass


class Context:
    def __init__(self) -> None:
        self._ok = False
        self.nodes: list = []   # every node of the context (a publisher reaches all of them)

    def ok(self) -> bool:
        return self._ok

    def try_shutdown(self) -> None:
        CALLS.append(('try_shutdown',))
        self._ok = False


def init(*, args=None, context=None, domain_id=None, signal_handler_options=None) -> None:
    CALLS.append(('init', list(args), signal_handler_options))
    context._ok = True


class _Param:
    def __init__(self, value: object) -> None:
        self.value = value


class _Time:
    def __init__(self, ns: int) -> None:
        self.nanoseconds = ns


class _Clock:
    def __init__(self, *, clock_type=None) -> None:
        self.clock_type = clock_type

    def now(self) -> _Time:
        return _Time(42)


class _Logger:
    def __init__(self) -> None:
        self.lines: list[tuple[str, str]] = []

    def __getattr__(self, level: str):
        if level not in ('debug', 'info', 'warning', 'warn', 'error', 'fatal'):
            raise AttributeError(level)
        return lambda message: self.lines.append((level, message))


class _Publisher:
    def __init__(self, node: _Node, msg_type: type, topic: str) -> None:
        self.node, self.msg_type, self.topic = node, msg_type, topic

    def publish(self, msg: object) -> None:
        if not isinstance(msg, self.msg_type):
            raise TypeError('wrong type')
        for node in self.node.context.nodes:
            for sub in node.subs:
                if sub.topic == self.topic:
                    node.queue.append((sub, msg))

    def get_subscription_count(self) -> int:
        return sum(1 for n in self.node.context.nodes for s in n.subs if s.topic == self.topic)

    def wait_for_all_acked(self, timeout) -> bool:
        CALLS.append(('wait_for_all_acked', timeout.nanoseconds))
        return True


class _Subscription:
    def __init__(self, topic: str, callback, raw: bool) -> None:
        self.topic, self.callback, self.raw = topic, callback, raw
        try:  # rclpy's arity detection (subscription.py callback setter)
            inspect.signature(callback).bind(object())
            self.with_info = False
        except TypeError:
            inspect.signature(callback).bind(object(), object())
            self.with_info = True

    def get_publisher_count(self) -> int:
        return 1


class _Timer:
    def __init__(self, period: float, callback, clock) -> None:
        self.period, self.callback, self.clock, self.canceled = period, callback, clock, False

    def cancel(self) -> None:
        self.canceled = True

    def is_canceled(self) -> bool:
        return self.canceled


class _Guard:
    def __init__(self, callback) -> None:
        self.callback = callback
        self.triggered = 0

    def trigger(self) -> None:
        self.triggered += 1


#: Keyword arguments of rclpy.node.Node.__init__ (Jazzy) that the backend may pass.
_NODE_KWARGS = {'namespace', 'use_global_arguments', 'start_parameter_services', 'enable_rosout'}


class _Node:
    def __init__(self, node_name: str, *, context=None, **kwargs) -> None:
        assert set(kwargs) <= _NODE_KWARGS, kwargs
        self.name, self.context = node_name, context
        self.namespace = kwargs.get('namespace', '/')
        context.nodes.append(self)
        CALLS.append(('Node.kwargs', node_name, kwargs))
        self.params: dict[str, _Param] = {'use_sim_time': _Param(False)}
        self.subs: list[_Subscription] = []
        self.timers: list[_Timer] = []
        self.queue: list[tuple[_Subscription, object]] = []
        self.logger = _Logger()
        self.overrides: dict[str, object] = {}
        CALLS.append(('Node', node_name))

    def has_parameter(self, name: str) -> bool:
        return name in self.params

    def declare_parameter(self, name: str, value=None, descriptor=None, ignore_override=False):
        assert name not in self.params, f'{name} declared twice'
        if name in self.overrides:
            if type(self.overrides[name]) is not type(value):
                raise InvalidParameterTypeException(name, type(value).__name__)
            value = self.overrides[name]
        self.params[name] = _Param(value)
        CALLS.append(('declare_parameter', name, value))
        return self.params[name]

    def get_parameter(self, name: str) -> _Param:
        return self.params[name]

    def get_logger(self) -> _Logger:
        return self.logger

    def get_name(self) -> str:
        return self.name

    def get_namespace(self) -> str:
        return self.namespace

    def resolve_topic_name(self, topic: str, *, only_expand: bool = False) -> str:
        return topic if topic.startswith('/') else f'/{topic}'

    def get_clock(self) -> _Clock:
        return _Clock()

    def create_publisher(self, msg_type, topic, qos_profile, **kwargs) -> _Publisher:
        CALLS.append(('create_publisher', topic, qos_profile))
        return _Publisher(self, msg_type, topic)

    def create_subscription(self, msg_type, topic, callback, qos_profile, *, raw=False):
        sub = _Subscription(topic, callback, raw)
        self.subs.append(sub)
        CALLS.append(('create_subscription', topic, qos_profile, raw))
        return sub

    def create_timer(self, timer_period_sec, callback, callback_group=None, clock=None,
                     autostart=True) -> _Timer:
        timer = _Timer(timer_period_sec, callback, clock)
        self.timers.append(timer)
        return timer

    def create_guard_condition(self, callback, callback_group=None) -> _Guard:
        return _Guard(callback)

    def destroy_node(self) -> None:
        CALLS.append(('destroy_node',))
        CALLS.append(('destroy_node', self.name))


class SingleThreadedExecutor:
    def __init__(self, *, context=None) -> None:
        self.context = context
        self.nodes: list[_Node] = []

    def add_node(self, node: _Node) -> bool:
        self.nodes.append(node)
        return True

    def spin_once(self, timeout_sec=None) -> None:
        if not self.context.ok():
            raise ExternalShutdownException()
        for node in self.nodes:
            if node.queue:
                sub, msg = node.queue.pop(0)
                payload = b'\x00\x01\x00\x00raw' if sub.raw else msg
                if sub.with_info:
                    sub.callback(payload, {'source_timestamp': 1, 'received_timestamp': 2})
                else:
                    sub.callback(payload)
                return
            for timer in node.timers:
                if not timer.canceled:
                    timer.callback()
                    return

    def shutdown(self, timeout_sec=None) -> bool:
        CALLS.append(('executor.shutdown',))
        return True


@dataclass
class Float64:
    data: float = 0.0


class _Enum:
    def __init__(self, *names: str) -> None:
        for name in names:
            setattr(self, name, name)


def _qos_profile(**kwargs):
    assert set(kwargs) <= {'history', 'depth', 'reliability', 'durability'}, kwargs
    return dict(kwargs)


class _Duration:
    def __init__(self, *, seconds=0, nanoseconds=0) -> None:
        self.nanoseconds = int(seconds * 1e9) + nanoseconds


@pytest.fixture
def fake_rclpy(monkeypatch):
    CALLS.clear()
    modules = {
        'rclpy': types.SimpleNamespace(init=init),
        'rclpy.clock': types.SimpleNamespace(Clock=_Clock, ClockType=_Enum('STEADY_TIME')),
        'rclpy.context': types.SimpleNamespace(Context=Context),
        'rclpy.exceptions': types.SimpleNamespace(
            InvalidParameterTypeException=InvalidParameterTypeException),
        'rclpy.executors': types.SimpleNamespace(
            ExternalShutdownException=ExternalShutdownException,
            SingleThreadedExecutor=SingleThreadedExecutor),
        'rclpy.node': types.SimpleNamespace(Node=_Node),
        'rclpy.signals': types.SimpleNamespace(SignalHandlerOptions=_Enum('ALL', 'NO')),
        'rclpy.qos': types.SimpleNamespace(
            QoSProfile=_qos_profile, HistoryPolicy=_Enum('KEEP_LAST'),
            ReliabilityPolicy=_Enum('RELIABLE', 'BEST_EFFORT'),
            DurabilityPolicy=_Enum('VOLATILE', 'TRANSIENT_LOCAL')),
        'rclpy.duration': types.SimpleNamespace(Duration=_Duration),
        'std_msgs': types.SimpleNamespace(),
        'std_msgs.msg': types.SimpleNamespace(Float64=Float64),
    }
    for name, module in modules.items():
        monkeypatch.setitem(sys.modules, name, module)
    yield


def test_node_declares_every_parameter_with_its_default_and_passes_ros_args(fake_rclpy) -> None:
    node = create_node('sim_node', args=['--ros-args', '-p', 'case:=3'],
                       parameters={'rate_hz': 1000.0, 'case': 2}, backend='rclpy')
    assert ('init', ['panto_ros', '--ros-args', '-p', 'case:=3'], 'ALL') in CALLS
    assert ('declare_parameter', 'rate_hz', 1000.0) in CALLS
    assert not any(c[:2] == ('declare_parameter', 'use_sim_time') for c in CALLS)
    assert node.get_parameter('rate_hz') == 1000.0
    node.shutdown()


def test_rclpy_type_rejection_becomes_a_parameter_error_naming_it(fake_rclpy, monkeypatch) -> None:
    original = _Node.__init__

    def with_override(self, *args, **kwargs):
        original(self, *args, **kwargs)
        self.overrides = {'case': 'three'}

    monkeypatch.setattr(_Node, '__init__', with_override)
    with pytest.raises(ParameterError, match='case'):
        create_node('sim_node', args=[], parameters={'case': 2}, backend='rclpy')
    assert ('try_shutdown',) in CALLS


def test_publish_subscribe_timer_and_shutdown_map_onto_rclpy(fake_rclpy) -> None:
    node = create_node('n', args=[], backend='rclpy', install_signal_handlers=False)
    assert ('init', ['panto_ros'], 'NO') in CALLS
    Float64_ = node.msg_type('std_msgs/msg/Float64')
    pub = node.create_publisher('std_msgs/msg/Float64', '/panto/bench/delay', qos='sensor')
    got: list[object] = []
    node.create_subscription('std_msgs/msg/Float64', '/panto/bench/delay', got.append)
    infos: list[tuple[bytes, MessageInfo]] = []
    node.create_subscription('std_msgs/msg/Float64', '/panto/bench/delay',
                             lambda data, info: infos.append((data, info)), raw=True,
                             with_info=True, qos='latched')
    pub.publish(Float64_(data=0.5))
    assert node.wait_for(lambda: len(got) == 1 and len(infos) == 1, 1.0)
    assert got[0].data == 0.5
    assert infos[0] == (b'\x00\x01\x00\x00raw', MessageInfo(1, 2))
    qos_of = {c[1]: c[2] for c in CALLS if c[0] == 'create_publisher'}
    assert qos_of['/panto/bench/delay'] == {'history': 'KEEP_LAST', 'depth': 5,
                                            'reliability': 'BEST_EFFORT',
                                            'durability': 'VOLATILE'}
    sub_calls = [c for c in CALLS if c[0] == 'create_subscription']
    assert sub_calls[1][2]['durability'] == 'TRANSIENT_LOCAL' and sub_calls[1][3] is True
    assert pub.matched_count() == 2 and pub.wait_for_acked(0.5)
    ticks: list[int] = []
    timer = node.create_timer(0.01, lambda: ticks.append(1))
    node.spin_once(0.0)
    assert ticks == [1]
    timer.cancel()
    assert timer.is_canceled()
    assert node.now_ns() == 42
    node.request_shutdown()
    node.spin()  # returns at once
    node.shutdown()
    node.shutdown()
    assert CALLS.count(('destroy_node',)) == 1 and CALLS[-1] == ('try_shutdown',)


def test_external_shutdown_ends_spin_like_the_jazzy_idiom(fake_rclpy) -> None:
    node = create_node('n', args=[], backend='rclpy')
    node._context._ok = False  # what rclpy's SIGTERM handler does
    node.spin()
    assert not node.ok()
    node.shutdown()


def test_importing_the_backend_needs_no_rclpy() -> None:
    sys.modules.pop('panto_ros.middleware.rclpy_backend', None)
    import panto_ros.middleware.rclpy_backend as backend
    assert hasattr(backend, 'RclpyNode')


def test_thread_executor_serves_its_subscriptions_on_a_hidden_helper_node_only(fake_rclpy) -> None:
    node = create_node('sim_node', args=[], backend='rclpy', install_signal_handlers=False)
    Float64_ = node.msg_type('std_msgs/msg/Float64')
    inputs = node.create_thread_executor()
    helper = [c for c in CALLS if c[0] == 'Node'][-1]
    assert helper == ('Node', '_sim_node_rt0')  # leading underscore: hidden from ros2 node list
    kwargs = [c[2] for c in CALLS if c[:2] == ('Node.kwargs', '_sim_node_rt0')][0]
    assert kwargs['use_global_arguments'] is False and kwargs['namespace'] == '/'
    main_got: list[object] = []
    loop_got: list[object] = []
    node.create_subscription('std_msgs/msg/Float64', 'panto/damper/force', loop_got.append,
                             executor=inputs)
    node.create_subscription('std_msgs/msg/Float64', '/panto/damper/force', main_got.append)
    pub = node.create_publisher('std_msgs/msg/Float64', '/panto/damper/force')
    pub.publish(Float64_(data=1.5))
    pub.publish(Float64_(data=2.5))
    node.drain()
    assert [m.data for m in main_got] == [1.5, 2.5] and loop_got == []
    assert inputs.spin_once(0.0) == 2          # every ready callback, not only rclpy's one
    assert [m.data for m in loop_got] == [1.5, 2.5]
    # the helper got the name resolved by the main node, and ignores the command line
    sub_topics = [c[1] for c in CALLS if c[0] == 'create_subscription']
    assert sub_topics[0] == '/panto/damper/force'
    node.shutdown()
    assert ('destroy_node', '_sim_node_rt0') in CALLS and ('destroy_node', 'sim_node') in CALLS


def test_a_thread_executor_of_another_node_is_refused(fake_rclpy) -> None:
    a = create_node('a', args=[], backend='rclpy', install_signal_handlers=False)
    b = create_node('b', args=[], backend='rclpy', install_signal_handlers=False)
    with pytest.raises(MiddlewareError, match='create_thread_executor'):
        b.create_subscription('std_msgs/msg/Float64', '/x', print, executor=a.create_thread_executor())
    a.shutdown()
    b.shutdown()
