"""The Cyclone DDS backend: ROS wire names, QoS, delivery, threading and shutdown.

All DDS here runs under the project's loopback-only configuration (asserted at import time,
before any participant exists, and again before each test).  The round-trip latency
measurement is a benchmark, skipped unless ``PANTO_BENCH=1``.
"""
from __future__ import annotations

import os
import threading
import time

import pytest

import _dds_helpers as helpers

LOOPBACK_URI = helpers.require_loopback()  # before cyclonedds creates anything

from cyclonedds.builtin import BuiltinDataReader, BuiltinTopicDcpsPublication  # noqa: E402
from cyclonedds.core import Policy, Qos  # noqa: E402
from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.sub import DataReader  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

from panto_ros.errors import MiddlewareError  # noqa: E402
from panto_ros.middleware import create_node, msgs, set_stamp, stamp_to_ns, topics  # noqa: E402
from panto_ros.middleware.base import QosProfile  # noqa: E402
from panto_ros.middleware.loopback import is_loopback_config  # noqa: E402


@pytest.fixture(autouse=True)
def _loopback_only() -> None:
    assert os.environ.get('CYCLONEDDS_URI') == LOOPBACK_URI
    assert is_loopback_config(os.environ['CYCLONEDDS_URI'])


@pytest.fixture
def node():
    created = create_node('test_node', args=[], install_signal_handlers=False)
    yield created
    created.shutdown()


def test_two_process_exchange_uses_rt_topics_ros_type_names_and_type_hash() -> None:
    echo = helpers.start_python(['-m', 'panto_ros.middleware.latency', '--echo'])
    raw = DomainParticipant(int(os.environ['ROS_DOMAIN_ID']))
    publications = BuiltinDataReader(raw, BuiltinTopicDcpsPublication)
    raw_force = DataReader(raw, Topic(raw, 'rt/panto/damper/force', msgs.WrenchStamped),
                           qos=Qos(Policy.Reliability.Reliable(0), Policy.History.KeepLast(20)))
    sim = create_node('sim_under_test', args=[], install_signal_handlers=False)
    try:
        Kin = sim.msg_type(topics.DAMPER_KINEMATICS.type)
        pub = sim.create_publisher(topics.DAMPER_KINEMATICS.type, topics.DAMPER_KINEMATICS.name)
        forces: list[object] = []
        sub = sim.create_subscription(topics.DAMPER_FORCE.type, topics.DAMPER_FORCE.name,
                                      forces.append)
        assert sim.wait_for(lambda: sub.matched_count() >= 1 and
                            raw_force.get_subscription_matched_status().current_count >= 1,
                            10.0)
        assert sim.wait_for_subscribers(pub, 1, timeout_s=10.0)
        for i in range(1, 6):
            msg = Kin()
            msg.name = ['s', 'x']
            msg.position = [0.45, 0.0]
            msg.velocity = [0.1 * i, 0.1 * i]
            set_stamp(msg.header.stamp, i)
            pub.publish(msg)
        assert sim.wait_for(lambda: len(forces) == 5, 5.0)
        assert [stamp_to_ns(f.header.stamp) for f in forces] == [1, 2, 3, 4, 5]
        assert [round(f.wrench.force.z, 9) for f in forces] == [10.0, 20.0, 30.0, 40.0, 50.0]

        raw_samples: list[object] = []
        assert helpers.wait_until(
            lambda: raw_samples.extend(s for s in raw_force.take(N=10)
                                       if isinstance(s, msgs.WrenchStamped)) or
            len(raw_samples) >= 5, 5.0)
        assert raw_force.topic.get_name() == 'rt/panto/damper/force'
        assert raw_force.topic.get_type_name() == 'geometry_msgs::msg::dds_::WrenchStamped_'

        endpoints: list[object] = []

        def echo_writer_seen() -> bool:
            endpoints.extend(publications.take(N=50))
            return any(e.topic_name == 'rt/panto/damper/force' for e in endpoints)

        assert helpers.wait_until(echo_writer_seen, 5.0)
        writer = next(e for e in endpoints if e.topic_name == 'rt/panto/damper/force')
        assert writer.type_name == 'geometry_msgs::msg::dds_::WrenchStamped_'
        hash_ = get_typestore(Stores.ROS2_JAZZY).hash_rihs01('geometry_msgs/msg/WrenchStamped')
        assert writer.qos[Policy.Userdata].data == f'typehash={hash_};'.encode()
        assert writer.qos[Policy.History] == Policy.History.KeepLast(depth=10)
        assert isinstance(writer.qos[Policy.Reliability], Policy.Reliability.Reliable)
        assert writer.qos[Policy.Durability] == Policy.Durability.Volatile
    finally:
        sim.shutdown()
        helpers.stop(echo)


def test_writer_going_away_is_skipped_not_delivered(node) -> None:
    script = (
        'from panto_ros.middleware import create_node\n'
        'n = create_node("short_lived", args=[])\n'
        'p = n.create_publisher("std_msgs/msg/Float64", "/panto/bench/delay")\n'
        'F = n.msg_type("std_msgs/msg/Float64")\n'
        'assert n.wait_for_subscribers(p, 1, timeout_s=10.0)\n'
        'for i in range(3):\n'
        '    p.publish(F(data=float(i)))\n'
        'assert p.wait_for_acked(5.0)\n'
        'n.shutdown()\n')
    received: list[float] = []
    sub = node.create_subscription('std_msgs/msg/Float64', '/panto/bench/delay',
                                   lambda m: received.append(m.data))
    child = helpers.start_python(['-c', script])
    try:
        assert node.wait_for(lambda: len(received) == 3, 10.0)
        child.wait(timeout=10.0)
        assert child.returncode == 0, helpers.stop(child)
        # the writer going away arrives as an invalid sample (valid_data False): skipped
        assert node.wait_for(lambda: sub.invalid_skipped >= 1, 5.0)
        assert received == [0.0, 1.0, 2.0]
    finally:
        helpers.stop(child)


def test_callbacks_run_in_the_thread_that_spins(node) -> None:
    pub = node.create_publisher('std_msgs/msg/Bool', '/panto/estop')
    threads: list[int] = []
    node.create_subscription('std_msgs/msg/Bool', '/panto/estop',
                             lambda m: threads.append(threading.get_ident()))
    spinner = threading.Thread(target=lambda: node.wait_for(lambda: len(threads) >= 3, 5.0))
    spinner.start()
    Bool = node.msg_type('std_msgs/msg/Bool')
    for _ in range(3):
        pub.publish(Bool(data=True))
    spinner.join(10.0)
    assert threads and set(threads) == {spinner.ident}


def test_thread_executor_runs_its_callbacks_in_its_own_thread_and_never_in_spin(node) -> None:
    inputs = node.create_thread_executor()
    pub = node.create_publisher('std_msgs/msg/Float64', '/test/loop_input')
    loop_threads: list[int] = []
    got: list[float] = []

    def on_input(msg) -> None:
        loop_threads.append(threading.get_ident())
        got.append(msg.data)

    node.create_subscription('std_msgs/msg/Float64', '/test/loop_input', on_input,
                             qos=QosProfile(depth=100), executor=inputs)
    Float64 = node.msg_type('std_msgs/msg/Float64')
    for i in range(5):
        pub.publish(Float64(data=float(i)))
    node.spin_once(0.1)
    assert node.drain() == 0 and got == []      # the node's spin never serves them

    def loop() -> None:
        t_end = time.monotonic() + 5.0
        while len(got) < 5 and time.monotonic() < t_end:
            inputs.spin_once(0.01)

    worker = threading.Thread(target=loop)
    worker.start()
    worker.join(10.0)
    assert got == [float(i) for i in range(5)]
    assert set(loop_threads) == {worker.ident}


def test_thread_executor_wait_returns_when_a_sample_arrives(node) -> None:
    inputs = node.create_thread_executor()
    pub = node.create_publisher('std_msgs/msg/Float64', '/test/wake')
    got: list[float] = []
    node.create_subscription('std_msgs/msg/Float64', '/test/wake', lambda m: got.append(m.data),
                             executor=inputs)
    assert inputs.spin_once(0.05) == 0          # nothing there: waits, then returns 0
    Float64 = node.msg_type('std_msgs/msg/Float64')
    threading.Timer(0.05, lambda: pub.publish(Float64(data=7.0))).start()
    t0 = time.monotonic()
    ran = 0
    while not ran and time.monotonic() - t0 < 5.0:
        ran = inputs.spin_once(1.0)
    assert ran == 1 and got == [7.0]
    assert time.monotonic() - t0 < 0.9          # woke on the sample, not at the timeout


def test_executor_of_another_node_is_refused(node) -> None:
    other = create_node('other_node', args=[], install_signal_handlers=False)
    try:
        with pytest.raises(MiddlewareError, match='create_thread_executor'):
            node.create_subscription('std_msgs/msg/Float64', '/x', print,
                                     executor=other.create_thread_executor())
    finally:
        other.shutdown()


def test_wait_for_acked_times_out_with_false_when_a_reader_vanished(node) -> None:
    script = (
        'import time\n'
        'from panto_ros.middleware import create_node\n'
        'n = create_node("vanishing_reader", args=[])\n'
        'n.create_subscription("std_msgs/msg/Float64", "/test/acks", lambda m: None)\n'
        'time.sleep(60)\n')
    pub = node.create_publisher('std_msgs/msg/Float64', '/test/acks')
    child = helpers.start_python(['-c', script])
    try:
        assert node.wait_for_subscribers(pub, 1, timeout_s=10.0)
        child.kill()                            # no goodbye: stays matched until its lease ends
        child.wait(10.0)
        Float64 = node.msg_type('std_msgs/msg/Float64')
        pub.publish(Float64(data=1.0))
        assert pub.wait_for_acked(0.2) is False  # cyclonedds 11.0.1 itself raises AttributeError
    finally:
        helpers.stop(child)


def test_best_effort_writer_does_not_match_a_reliable_reader(node) -> None:
    pub = node.create_publisher('std_msgs/msg/Float64', '/test/qos', qos='sensor')
    sub = node.create_subscription('std_msgs/msg/Float64', '/test/qos', lambda m: None,
                                   qos='reliable')
    node.wait_for(lambda: False, 0.3)
    assert pub.matched_count() == 0 and sub.matched_count() == 0
    best_effort = node.create_subscription('std_msgs/msg/Float64', '/test/qos', lambda m: None,
                                           qos='sensor')
    assert node.wait_for(lambda: best_effort.matched_count() == 1, 2.0)


def test_transient_local_reader_does_not_match_a_volatile_writer(node) -> None:
    pub = node.create_publisher('std_msgs/msg/String', '/test/durability', qos='reliable')
    latched = node.create_subscription('std_msgs/msg/String', '/test/durability', lambda m: None,
                                       qos='latched')
    node.wait_for(lambda: False, 0.3)
    assert pub.matched_count() == 0 and latched.matched_count() == 0


def test_latched_topic_reaches_a_late_subscriber(node) -> None:
    pub = node.create_publisher('std_msgs/msg/String', '/test/latched', qos='latched')
    String = node.msg_type('std_msgs/msg/String')
    pub.publish(String(data='first'))
    pub.publish(String(data='fault: overtemperature'))
    got: list[str] = []
    node.create_subscription('std_msgs/msg/String', '/test/latched', lambda m: got.append(m.data),
                             qos='latched')
    assert node.wait_for(lambda: bool(got), 2.0)
    assert got == ['fault: overtemperature']


def test_timer_fires_at_its_period_on_the_spinning_thread(node) -> None:
    ticks: list[float] = []
    node.create_timer(0.02, lambda: ticks.append(time.monotonic()))
    node.wait_for(lambda: len(ticks) >= 11, 2.0)
    periods = [b - a for a, b in zip(ticks, ticks[1:])]
    assert len(ticks) >= 11
    assert 0.015 < sum(periods) / len(periods) < 0.03


def test_raw_subscription_delivers_the_cdr_bytes_rosbags_reads(node) -> None:
    pub = node.create_publisher('sensor_msgs/msg/JointState', '/test/raw')
    raw: list[tuple[bytes, object]] = []
    node.create_subscription('sensor_msgs/msg/JointState', '/test/raw',
                             lambda data, info: raw.append((bytes(data), info)), raw=True,
                             with_info=True)
    JointState = node.msg_type('sensor_msgs/msg/JointState')
    msg = JointState(name=['y_h'], position=[1.719], velocity=[0.01], effort=[-0.2])
    set_stamp(msg.header.stamp, 7_000_000_123)
    before = time.time_ns()
    pub.publish(msg)
    assert node.wait_for(lambda: bool(raw), 2.0)
    data, info = raw[0]
    decoded = get_typestore(Stores.ROS2_JAZZY).deserialize_cdr(data, 'sensor_msgs/msg/JointState')
    assert decoded.name == ['y_h'] and decoded.position.tolist() == [1.719]
    assert decoded.header.stamp.sec == 7 and decoded.header.stamp.nanosec == 123
    assert before <= info.source_timestamp_ns <= info.received_timestamp_ns <= time.time_ns()


def test_messages_of_several_topics_are_delivered_in_publication_order(node) -> None:
    order: list[str] = []
    pubs = {}
    for name in ('/test/a', '/test/b', '/test/c'):
        pubs[name] = node.create_publisher('std_msgs/msg/Float64', name)
        node.create_subscription('std_msgs/msg/Float64', name,
                                 lambda m, _n=name: order.append(_n))
    Float64 = node.msg_type('std_msgs/msg/Float64')
    sequence = ['/test/c', '/test/a', '/test/b', '/test/a', '/test/c', '/test/b']
    for name in sequence:  # all written before the node spins: one batch
        pubs[name].publish(Float64(data=1.0))
    node.wait_for(lambda: len(order) == len(sequence), 2.0)
    assert order == sequence


def test_request_shutdown_ends_spin_and_shutdown_is_idempotent() -> None:
    node = create_node('stopper', args=[], install_signal_handlers=False)
    node.create_timer(0.05, node.request_shutdown)
    started = time.monotonic()
    node.spin()
    assert time.monotonic() - started < 1.0 and not node.ok()
    node.shutdown()
    node.shutdown()
    with pytest.raises(MiddlewareError, match='shut down'):
        node.create_publisher('std_msgs/msg/Bool', '/panto/estop')


def test_spinning_from_inside_a_callback_is_refused(node) -> None:
    errors: list[Exception] = []

    def nested() -> None:
        try:
            node.spin_once(0.0)
        except MiddlewareError as err:
            errors.append(err)

    node.create_timer(0.01, nested)
    node.wait_for(lambda: bool(errors), 1.0)
    assert errors and 'inside a callback' in str(errors[0])


def test_drain_delivers_what_arrived_after_shutdown_was_requested(node) -> None:
    pub = node.create_publisher('std_msgs/msg/Float64', '/test/drain')
    got: list[float] = []
    node.create_subscription('std_msgs/msg/Float64', '/test/drain', lambda m: got.append(m.data),
                             qos=QosProfile(depth=100))
    Float64 = node.msg_type('std_msgs/msg/Float64')
    for i in range(20):
        pub.publish(Float64(data=float(i)))
    node.request_shutdown()
    node.spin_once(0.1)  # no longer runs callbacks
    assert got == []
    assert node.drain() == 20
    assert got == [float(i) for i in range(20)]


def test_use_sim_time_makes_now_follow_clock(node) -> None:
    sim_time = create_node('sim_time_user', args=['--ros-args', '-p', 'use_sim_time:=true'],
                           install_signal_handlers=False)
    try:
        pub = node.create_publisher('rosgraph_msgs/msg/Clock', '/clock')
        assert node.wait_for_subscribers(pub, 1, timeout_s=5.0, settle_s=0.05)
        assert sim_time.now_ns() == 0
        clock = node.msg_type('rosgraph_msgs/msg/Clock')()
        set_stamp(clock.clock, 12_345_000_000)
        pub.publish(clock)
        assert sim_time.wait_for(lambda: sim_time.now_ns() == 12_345_000_000, 2.0)
        assert abs(node.now_ns() - time.time_ns()) < 1e9  # the other node keeps wall time
    finally:
        sim_time.shutdown()


def test_unknown_message_type_is_a_middleware_error(node) -> None:
    with pytest.raises(MiddlewareError, match='no DDS message class'):
        node.msg_type('nav_msgs/msg/Odometry')


@pytest.mark.skipif(os.environ.get('PANTO_BENCH') != '1', reason='benchmark: set PANTO_BENCH=1')
def test_benchmark_sim_damper_sim_round_trip_latency() -> None:
    from panto_ros.middleware.latency import measure_round_trips, summarize
    stats = summarize(measure_round_trips(count=2000, warmup=200))
    print(f"\nround trip p50 {stats['p50'] * 1e3:.3f} ms, p99 {stats['p99'] * 1e3:.3f} ms")
    assert stats['p50'] < 1e-3


def test_publish_cdr_delivers_the_message_the_bytes_encode(node) -> None:
    from panto_ros.middleware.cdr import JointStateEncoder
    pub = node.create_publisher('sensor_msgs/msg/JointState', '/test/cdr')
    got: list = []
    node.create_subscription('sensor_msgs/msg/JointState', '/test/cdr', got.append)
    assert node.wait_for(lambda: pub.matched_count() >= 1, 5.0)
    pub.publish_cdr(JointStateEncoder(['s', 'x'], 2, 2).encode(3_000_000_001, [0.25, -0.5], [1.5, 2.0]))
    assert node.wait_for(lambda: bool(got), 5.0)
    msg = got[0]
    assert list(msg.name) == ['s', 'x'] and list(msg.position) == [0.25, -0.5]
    assert list(msg.velocity) == [1.5, 2.0] and list(msg.effort) == []
    assert stamp_to_ns(msg.header.stamp) == 3_000_000_001
    with pytest.raises(TypeError):
        pub.publish_cdr(bytearray(b'\x00\x01\x00\x00'))
