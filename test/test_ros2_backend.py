"""The rclpy backend in this process against a REAL rclpy (replaces the former API stand-in).

Skipped (with the reason) where no ROS 2 is sourced. Truths: a plain rclpy node of its own
context (publisher/subscriber written directly against rclpy, not through the backend), rclpy's
own parameter and graph API, and the environment rmw_cyclonedds_cpp reads.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from _ros2_helpers import needs_ros2
from _dds_helpers import DOMAIN_ID, REPO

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
    from std_msgs.msg import Float64

    node = _node('sim_node')
    try:
        inputs = node.create_thread_executor()
        order: list[tuple[str, float]] = []
        on_main: list[object] = []
        node.create_subscription('std_msgs/msg/Float64', '/panto/damper/force',
                                 lambda m: order.append(('F', m.data)), executor=inputs)
        node.create_subscription('std_msgs/msg/Float64', '/panto/catenary/stiffness',
                                 lambda m: order.append(('k', m.data)), executor=inputs)
        node.create_subscription('std_msgs/msg/Float64', '/panto/damper/force', on_main.append)
        f_pub = peer.create_publisher(Float64, '/panto/damper/force', 10)
        k_pub = peer.create_publisher(Float64, '/panto/catenary/stiffness', 10)
        assert node.wait_for(lambda: f_pub.get_subscription_count() == 2
                             and k_pub.get_subscription_count() == 1, 10.0)
        time.sleep(0.3)
        for i in range(3):
            f_pub.publish(Float64(data=float(i)))
            k_pub.publish(Float64(data=10.0 + i))
        time.sleep(0.3)                             # all six arrived
        node.drain()                                # the node's own executor: only its subscription
        assert len(on_main) == 3 and order == []
        n = inputs.spin_once(0.5)
        assert n == 6
        assert order == [('F', 0.0), ('k', 10.0), ('F', 1.0), ('k', 11.0), ('F', 2.0), ('k', 12.0)]
        assert inputs.spin_once(0.0) == 0
        # the helper node exists under its hidden name (leading underscore: `ros2 node list`
        # leaves it out), beside the node itself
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


def test_a_parameter_request_ends_the_nodes_wait_without_the_executor_poll(peer, monkeypatch) -> None:
    """The node's own wait set holds its rclpy services: a ``ros2 param``-style request (here a
    plain rclpy client of the peer's context) is answered within the wait, not at rclpy's next
    executor poll -- made 60 s here, so only the service wake-up can answer in time (issue 12:
    the 20 Hz poll it replaces held the GIL 0.1-0.3 ms and set sim_node's p99 period error)."""
    import threading

    from rcl_interfaces.srv import GetParameters

    from panto_ros.middleware.rclpy_backend import RclpyNode
    monkeypatch.setattr(RclpyNode, 'EXECUTOR_POLL_S', 60.0)
    node = _node('param_node', parameters={'answer': 42})
    try:
        node.spin_once(0.0)                 # the first poll (at start) is done: next one in 60 s
        client = peer.create_client(GetParameters, '/param_node/get_parameters')
        assert _spin_peer_until(peer, client.service_is_ready, 10.0)
        request = GetParameters.Request(names=['answer'])
        spinning = threading.Thread(target=lambda: [node.spin_once(2.0) for _ in range(5)])
        spinning.start()
        t0 = time.monotonic()
        future = client.call_async(request)
        assert _spin_peer_until(peer, future.done, 8.0), 'no answer before the 60 s executor poll'
        assert time.monotonic() - t0 < 8.0
        assert future.result().values[0].integer_value == 42
        spinning.join(15)
    finally:
        node.shutdown()


# -- parameter precedence with the real rcl and launch_ros (issue 12 item 1) ---------------------
def _sim_node_values(args: list[str]) -> dict:
    """sim_node's parameters as rclpy resolves them from ``args`` (rcl's precedence)."""
    from panto_ros.nodes.sim_node import PARAMETERS
    node = _node('sim_node', args, PARAMETERS)
    try:
        return {name: node._node.get_parameter(name).value for name in ('duration', 'mode', 'case')}
    finally:
        node.shutdown()


def test_p_override_after_the_packaged_params_file_wins_in_rcl() -> None:
    sim_yaml = str(REPO / 'config' / 'sim.yaml')
    got = _sim_node_values(['--ros-args', '--params-file', sim_yaml, '-p', 'duration:=0.0',
                            '-p', 'mode:=realtime'])
    assert got == {'duration': 0.0, 'mode': 'realtime', 'case': 2}


def test_launch_arguments_are_written_node_scoped_by_launch_ros_and_win_in_rcl() -> None:
    """What launch_ros makes of a launch file's node (panto_node): the packaged file, then the
    dict as a node-scoped temp file; rcl then gives the dict's values (they were lost to
    config/sim.yaml's node-scoped block before)."""
    from launch import LaunchContext
    from panto_ros.ros_launch import panto_node
    sim_yaml = str(REPO / 'config' / 'sim.yaml')
    action = panto_node('sim_node', [sim_yaml, {'duration': 5.0, 'mode': 'realtime', 'case': 3}], {})
    action._perform_substitutions(LaunchContext())       # what launch_ros does before it runs it
    files = [path for path, is_file in action._Node__expanded_parameter_arguments if is_file]
    assert files[0] == sim_yaml and len(files) == 2
    assert open(files[1], encoding='utf-8').read().startswith('/sim_node:')
    args = ['--ros-args', '-r', '__ns:=/'] + [x for f in files for x in ('--params-file', f)]
    assert _sim_node_values(args) == {'duration': 5.0, 'mode': 'realtime', 'case': 3}


# -- signals (issue 12 item 2) ------------------------------------------------------------------
_LOOP_NODE = r'''
import sys, threading, time
from panto_ros.middleware import create_node, run_main

def body(args):
    node = create_node('loop_node', args=args)
    try:
        Float64 = node.msg_type('std_msgs/msg/Float64')
        pub = node.create_publisher('std_msgs/msg/Float64', '/panto/test/loop')
        node.create_subscription('std_msgs/msg/Float64', '/panto/test/loop', lambda m: None)
        stop = threading.Event()
        def loop():                       # a 1 kHz thread that publishes until it is stopped
            while not stop.is_set():
                pub.publish(Float64(data=time.time()))
                time.sleep(0.001)
        worker = threading.Thread(target=loop)
        worker.start()
        node.logger.info('looping')
        node.spin()
        time.sleep(0.05)                  # the loop runs on until the node stops it, and the
        stop.set()                        # node publishes its last status after that (sim_node)
        worker.join()
        pub.publish(Float64(data=-1.0))
        node.logger.info('stopped')
    finally:
        node.shutdown()
    return 0

sys.exit(run_main(body, name='loop_node'))
'''


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_a_signal_ends_an_rclpy_node_with_a_publishing_loop_thread_cleanly(tmp_path, signum) -> None:
    """The issue's failure: rclpy's own handlers shut the context down from the signal, under a
    thread that still publishes and before the node's last publish (RCLError "publisher's
    context is invalid" tracebacks, non-zero exits). Checked to fail on the code before."""
    env = dict(os.environ, PANTO_BACKEND='rclpy', PYTHONUNBUFFERED='1',
               PYTHONPATH=str(REPO) + os.pathsep + os.environ.get('PYTHONPATH', ''))
    proc = subprocess.Popen([sys.executable, '-c', _LOOP_NODE], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        lines = []
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            line = proc.stdout.readline()
            lines.append(line)
            if 'looping' in line or not line:
                break
        time.sleep(0.5)
        os.killpg(proc.pid, signum)
        out, _ = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    out = ''.join(lines) + out
    assert proc.returncode == 0, out
    assert 'stopped' in out and 'Traceback' not in out and '[ERROR]' not in out, out


# -- the DDS backend in the ROS graph (issue 12 item 6) -----------------------------------------
def test_a_dds_backend_node_is_in_the_rclpy_graph_with_its_endpoints(peer, tmp_path) -> None:
    """rclpy's graph API (what ros2 node list/info use) sees a DDS-backend node and its topics,
    from its ros_discovery_info."""
    env = dict(os.environ, PANTO_BACKEND='dds', PYTHONUNBUFFERED='1',
               PYTHONPATH=str(REPO) + os.pathsep + os.environ.get('PYTHONPATH', ''))
    code = ("from panto_ros.middleware import create_node\n"
            "n = create_node('dds_talker', args=['--ros-args', '-r', '__ns:=/panto_test'])\n"
            "n.create_publisher('std_msgs/msg/Float64', '/panto/test/out')\n"
            "n.create_subscription('std_msgs/msg/Float64', '/panto/test/in', lambda m: None)\n"
            "n.spin()\nn.shutdown()\n")
    proc = subprocess.Popen([sys.executable, '-c', code], env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True, start_new_session=True)
    try:
        def endpoints() -> tuple[list, list]:
            if ('dds_talker', '/panto_test') not in peer.get_node_names_and_namespaces():
                return [], []
            return (peer.get_publisher_names_and_types_by_node('dds_talker', '/panto_test'),
                    peer.get_subscriber_names_and_types_by_node('dds_talker', '/panto_test'))

        def seen() -> bool:   # the node is announced first, its endpoints as they are created
            pubs, subs = endpoints()
            return ('/panto/test/out', ['std_msgs/msg/Float64']) in pubs \
                and ('/panto/test/in', ['std_msgs/msg/Float64']) in subs
        assert _spin_peer_until(peer, seen, 20.0), (peer.get_node_names_and_namespaces(),
                                                    endpoints())
    finally:
        os.killpg(proc.pid, signal.SIGINT)
        out, _ = proc.communicate(timeout=30)
    assert proc.returncode == 0, out
