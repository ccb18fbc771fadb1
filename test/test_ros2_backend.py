"""The rclpy backend in this process against a REAL rclpy (replaces the former API stand-in).

Skipped (with the reason) where no ROS 2 is sourced. Truths: a plain rclpy node of its own
context (publisher/subscriber written directly against rclpy, not through the backend), rclpy's
own parameter and graph API, and the environment rmw_cyclonedds_cpp reads.
"""
from __future__ import annotations

import os
import time

import pytest

from _ros2_helpers import needs_ros2
from _dds_helpers import DOMAIN_ID

pytestmark = needs_ros2


@pytest.fixture
def peer():
    """A plain rclpy node in its own context (the independent side of each exchange)."""
    import rclpy
    from rclpy.context import Context
    from rclpy.signals import SignalHandlerOptions
    context = Context()
    rclpy.init(context=context, domain_id=DOMAIN_ID, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node('panto_test_peer', context=context)
    yield node
    node.destroy_node()
    context.try_shutdown()


def _node(name: str, args=(), parameters=None):
    from panto_ros.middleware import create_node
    return create_node(name, args=list(args), parameters=parameters or {}, backend='rclpy',
                       install_signal_handlers=False)


def _spin_peer_until(peer, predicate, timeout_s: float) -> bool:
    from rclpy.executors import SingleThreadedExecutor
    executor = SingleThreadedExecutor(context=peer.context)
    executor.add_node(peer)
    deadline = time.monotonic() + timeout_s
    try:
        while time.monotonic() < deadline and not predicate():
            executor.spin_once(timeout_sec=0.02)
    finally:
        executor.remove_node(peer)
    return predicate()


def test_parameters_are_declared_in_rclpy_with_overrides_and_the_node_logs_its_rmw() -> None:
    node = _node('sim_node', ['--ros-args', '-p', 'case:=3', '-r', '__ns:=/t'],
                 {'rate_hz': 1000.0, 'case': 2, 'mode': 'lockstep'})
    try:
        ros = node._node
        assert ros.get_fully_qualified_name() == '/t/sim_node'
        assert ros.get_parameter('case').value == 3 and node.get_parameter('case') == 3
        assert ros.get_parameter('rate_hz').value == 1000.0
        assert ros.has_parameter('use_sim_time')
        assert 'rmw_cyclonedds_cpp' in node.middleware_name
        assert f'domain {DOMAIN_ID}' in node.middleware_name
    finally:
        node.shutdown()


def test_rclpy_backend_keeps_the_loopback_only_configuration() -> None:
    from panto_ros.middleware import loopback
    node = _node('n')
    try:
        assert loopback.is_loopback_config(os.environ['CYCLONEDDS_URI'])
        assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    finally:
        node.shutdown()


def test_publish_subscribe_with_info_raw_and_latched_against_a_plain_rclpy_peer(peer) -> None:
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.serialization import serialize_message
    from std_msgs.msg import Float64

    node = _node('n')
    try:
        got, infos, raws = [], [], []
        node.create_subscription('std_msgs/msg/Float64', '/panto/bench/delay', got.append)
        node.create_subscription('std_msgs/msg/Float64', '/panto/bench/delay',
                                 lambda msg, info: infos.append(info), with_info=True)
        node.create_subscription('std_msgs/msg/Float64', '/panto/bench/delay', raws.append, raw=True)
        pub = peer.create_publisher(Float64, '/panto/bench/delay', 10)
        assert node.wait_for(lambda: pub.get_subscription_count() == 3, 10.0)
        time.sleep(0.3)                             # both sides of discovery
        t0 = time.time_ns()
        pub.publish(Float64(data=0.5))
        assert node.wait_for(lambda: len(got) == len(infos) == len(raws) == 1, 5.0)
        assert got[0].data == 0.5
        assert raws[0] == serialize_message(Float64(data=0.5))      # CDR incl. encapsulation
        assert t0 - 10**9 < infos[0].source_timestamp_ns <= infos[0].received_timestamp_ns

        # latched: a late transient-local reader of the peer gets the last sample
        latched = node.create_publisher('std_msgs/msg/Float64', '/panto/latched', qos='latched')
        latched.publish(node.msg_type('std_msgs/msg/Float64')(data=2.0))
        late = []
        peer.create_subscription(Float64, '/panto/latched', late.append, QoSProfile(
            depth=1, reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL))
        assert _spin_peer_until(peer, lambda: late, 10.0) and late[0].data == 2.0
        assert latched.matched_count() == 1 and latched.wait_for_acked(2.0)
    finally:
        node.shutdown()
        node.shutdown()                             # idempotent


def test_thread_executor_takes_samples_itself_in_source_order_and_the_node_spin_does_not(peer) -> None:
    from geometry_msgs.msg import WrenchStamped
    from sensor_msgs.msg import JointState

    node = _node('sim_node')
    try:
        inputs = node.create_thread_executor()
        order: list[tuple[str, float]] = []
        on_main: list[object] = []
        node.create_subscription('geometry_msgs/msg/WrenchStamped', '/panto/damper/force',
                                 lambda m: order.append(('F', m.wrench.force.z)), executor=inputs)
        node.create_subscription('sensor_msgs/msg/JointState', '/panto/catenary/stiffness',
                                 lambda m: order.append(('k', m.position[0])), executor=inputs)
        node.create_subscription('geometry_msgs/msg/WrenchStamped', '/panto/damper/force', on_main.append)
        f_pub = peer.create_publisher(WrenchStamped, '/panto/damper/force', 10)
        k_pub = peer.create_publisher(JointState, '/panto/catenary/stiffness', 10)
        assert node.wait_for(lambda: f_pub.get_subscription_count() == 2
                             and k_pub.get_subscription_count() == 1, 10.0)
        time.sleep(0.3)
        for i in range(3):
            w = WrenchStamped()
            w.wrench.force.z = float(i)
            f_pub.publish(w)
            k_pub.publish(JointState(name=['k_c'], position=[10.0 + i]))
        time.sleep(0.3)                             # all six arrived
        node.drain()                                # the node's own executor: only its subscription
        assert len(on_main) == 3 and order == []
        n = inputs.spin_once(0.5)
        assert n == 6
        assert order == [('F', 0.0), ('k', 10.0), ('F', 1.0), ('k', 11.0), ('F', 2.0), ('k', 12.0)]
        assert inputs.spin_once(0.0) == 0
        # the helper node is hidden from `ros2 node list` (leading underscore) and not renamed
        names = [name for name, _ in peer.get_node_names_and_namespaces()]
        assert 'sim_node' in names and '_sim_node_rt0' in names
    finally:
        node.shutdown()


def test_timer_and_request_shutdown_end_spin() -> None:
    import threading
    node = _node('n')
    try:
        ticks: list[float] = []
        node.create_timer(0.01, lambda: ticks.append(time.monotonic()))
        threading.Timer(0.3, node.request_shutdown).start()
        t0 = time.monotonic()
        node.spin()
        assert time.monotonic() - t0 < 2.0 and len(ticks) >= 5
        assert not node.ok()
    finally:
        node.shutdown()
