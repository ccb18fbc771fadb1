"""recorder_node: complete, readable MCAP bags after SIGTERM and SIGINT; refusals.

The recorder runs as a child process (DDS backend, loopback-only configuration asserted before
any participant exists); this process publishes with the project's own node interface, waits
until every sample is acknowledged by the recorder, signals it, and reads the bag with rosbags
and, independently, with ``mcap`` + ``mcap_ros2``.
"""
from __future__ import annotations

import os
import signal
import subprocess
from pathlib import Path

import pytest

import _dds_helpers as helpers

LOOPBACK_URI = helpers.require_loopback()

from mcap.reader import make_reader  # noqa: E402
from mcap_ros2.decoder import DecoderFactory  # noqa: E402
from rosbags.rosbag2 import Reader  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

from panto_ros.errors import ParameterError  # noqa: E402
from panto_ros.middleware import create_node, set_stamp, topics  # noqa: E402
from panto_ros.middleware.loopback import is_loopback_config  # noqa: E402
from panto_ros.nodes import recorder_node  # noqa: E402

N_FAST = 200  # per 1 kHz topic
N_SLOW = 5    # per status topic


@pytest.fixture(autouse=True)
def _loopback_only() -> None:
    assert os.environ.get('CYCLONEDDS_URI') == LOOPBACK_URI
    assert is_loopback_config(os.environ['CYCLONEDDS_URI'])


def _start_recorder(bag: Path, ready: Path, *extra: str) -> subprocess.Popen:
    return helpers.start_python(['-m', 'panto_ros.nodes.recorder_node', '--ros-args', '-p',
                                 f'bag_path:={bag}', '-p', f'ready_file:={ready}', *extra])


def _publish_everything(node) -> dict[str, int]:
    """Publish interleaved kinematics, force, clock and diagnostics; return counts per topic."""
    specs = [topics.DAMPER_KINEMATICS, topics.DAMPER_FORCE, topics.CLOCK, topics.SIM_STATUS]
    pubs = {s.name: node.create_publisher(s.type, s.name, qos=s.qos) for s in specs}
    for pub in pubs.values():  # both sides of discovery, so the first samples are not lost
        assert node.wait_for_subscribers(pub, 1, timeout_s=10.0, settle_s=0.0)
    node.wait_for(lambda: False, 0.25)
    Kin = node.msg_type(topics.DAMPER_KINEMATICS.type)
    Force = node.msg_type(topics.DAMPER_FORCE.type)
    Clock = node.msg_type(topics.CLOCK.type)
    Diag = node.msg_type(topics.SIM_STATUS.type)
    Status = node.msg_type('diagnostic_msgs/msg/DiagnosticStatus')
    for i in range(1, N_FAST + 1):
        stamp = i * 1_000_000  # 1 ms steps of sim time
        kin = Kin()
        kin.name = ['s', 'x']
        kin.position = [0.45 - i * 1e-5, i * 1e-5]
        kin.velocity = [-0.01, 0.01]
        set_stamp(kin.header.stamp, stamp)
        pubs[topics.DAMPER_KINEMATICS.name].publish(kin)
        force = Force()
        set_stamp(force.header.stamp, stamp)
        force.wrench.force.z = float(i)
        pubs[topics.DAMPER_FORCE.name].publish(force)
        clock = Clock()
        set_stamp(clock.clock, stamp)
        pubs[topics.CLOCK.name].publish(clock)
        if i % (N_FAST // N_SLOW) == 0:
            diag = Diag()
            set_stamp(diag.header.stamp, stamp)
            diag.status = [Status(level=Status.OK, name='sim', message=f'step {i}')]
            pubs[topics.SIM_STATUS.name].publish(diag)
    for pub in pubs.values():
        assert pub.wait_for_acked(10.0), f'{pub.topic}: not acknowledged by the recorder'
    return {topics.DAMPER_KINEMATICS.name: N_FAST, topics.DAMPER_FORCE.name: N_FAST,
            topics.CLOCK.name: N_FAST, topics.SIM_STATUS.name: N_SLOW}


def _record_and_signal(tmp_path: Path, signum: int) -> tuple[Path, dict[str, int], str]:
    bag, ready = tmp_path / 'bag', tmp_path / 'ready'
    recorder = _start_recorder(bag, ready)
    publisher = create_node('test_publisher', args=[], install_signal_handlers=False)
    try:
        assert helpers.wait_until(ready.exists, 15.0), helpers.stop(recorder)
        expected = _publish_everything(publisher)
        recorder.send_signal(signum)
        out, err = recorder.communicate(timeout=15.0)
    finally:
        publisher.shutdown()
        helpers.stop(recorder)
    assert recorder.returncode == 0, err
    assert recorder_node.READY_MESSAGE in err
    return bag, expected, err


def _check_with_rosbags(bag: Path, expected: dict[str, int]) -> None:
    store = get_typestore(Stores.ROS2_JAZZY)
    with Reader(bag) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections if c.msgcount}
        assert counts.pop(topics.RECORDER_STATUS.name, 0) >= 1  # its own 10 Hz status
        assert counts == expected
        assert {c.topic for c in reader.connections} == {s.name for s in topics.TOPICS}
        last_log = 0
        stamps: dict[str, list[int]] = {}
        for connection, log_time, raw in reader.messages():
            assert log_time >= last_log  # written in arrival order
            last_log = log_time
            msg = store.deserialize_cdr(raw, connection.msgtype)
            stamp = msg.clock if connection.topic == '/clock' else msg.header.stamp
            stamps.setdefault(connection.topic, []).append(stamp.sec * 10**9 + stamp.nanosec)
            if connection.topic == topics.DAMPER_FORCE.name:
                assert msg.wrench.force.z == stamp.nanosec // 1_000_000 + stamp.sec * 1000
    for topic, values in stamps.items():
        assert values == sorted(values), topic
        # the recorder's status repeats its stamp (sim time written up to) while nothing arrives
        assert topic == topics.RECORDER_STATUS.name or len(set(values)) == len(values), topic


def _check_with_mcap(bag: Path, expected: dict[str, int]) -> None:
    files = list(bag.glob('*.mcap'))
    assert len(files) == 1
    counts: dict[str, int] = {}
    with files[0].open('rb') as stream:
        reader = make_reader(stream, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None
        last_status = None
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == topics.RECORDER_STATUS.name:
                last_status = {kv.key: kv.value for kv in decoded.status[0].values}
            assert schema.encoding == 'ros2msg' and channel.message_encoding == 'cdr'
            if channel.topic == topics.DAMPER_KINEMATICS.name:
                assert list(decoded.name) == ['s', 'x'] and len(decoded.position) == 2
            if channel.topic == topics.SIM_STATUS.name:
                assert decoded.status[0].message.startswith('step ')
    n_status = counts.pop(topics.RECORDER_STATUS.name)
    assert summary.statistics.message_count == sum(expected.values()) + n_status
    assert counts == expected
    # the recorder's own account: nothing lost, everything up to the last 1 ms step written
    assert last_status is not None and last_status['lost_steps'] == '0'


def test_sigterm_closes_the_bag_with_every_message_readable(tmp_path: Path) -> None:
    bag, expected, _ = _record_and_signal(tmp_path, signal.SIGTERM)
    assert (bag / 'metadata.yaml').is_file()
    _check_with_rosbags(bag, expected)
    _check_with_mcap(bag, expected)


def test_sigint_closes_the_bag_with_every_message_readable(tmp_path: Path) -> None:
    bag, expected, _ = _record_and_signal(tmp_path, signal.SIGINT)
    _check_with_rosbags(bag, expected)
    _check_with_mcap(bag, expected)


def test_existing_bag_path_is_refused_with_exit_code_2_and_left_untouched(tmp_path: Path) -> None:
    bag = tmp_path / 'existing'
    bag.mkdir()
    (bag / 'keep.txt').write_text('precious')
    recorder = _start_recorder(bag, tmp_path / 'ready')
    out, err = recorder.communicate(timeout=30.0)
    assert recorder.returncode == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and 'bag_path' in lines[0] and 'exists already' in lines[0], err
    assert sorted(p.name for p in bag.iterdir()) == ['keep.txt']
    assert not (tmp_path / 'ready').exists()


def test_default_topics_are_the_whole_topic_table_including_clock() -> None:
    defaults = recorder_node.DEFAULT_PARAMETERS['topics']
    assert defaults == [spec.name for spec in topics.TOPICS] and '/clock' in defaults


def test_topic_list_accepts_table_names_and_name_type_pairs() -> None:
    recorded = recorder_node.parse_topic_list(
        ['/panto/damper/force', '/extra/temp:sensor_msgs/msg/Temperature', '/panto/damper/force'])
    assert recorded == [
        recorder_node.RecordedTopic('/panto/damper/force', 'geometry_msgs/msg/WrenchStamped',
                                    'reliable'),
        recorder_node.RecordedTopic('/extra/temp', 'sensor_msgs/msg/Temperature', 'reliable')]


def test_topic_list_refuses_an_unknown_topic_without_type() -> None:
    with pytest.raises(ParameterError, match='topics'):
        recorder_node.parse_topic_list(['/panto/damper/forse'])


def test_bag_recorder_refuses_an_existing_path(tmp_path: Path) -> None:
    with pytest.raises(ParameterError, match='bag_path'):
        recorder_node.BagRecorder(tmp_path, recorder_node.parse_topic_list(['/clock']))


def test_step_gaps_count_missing_steps_duplicates_and_backwards_stamps() -> None:
    from panto_ros.analysis.bagtools import StepGaps, cdr_stamp_ns
    h = 1_000_000
    steps = [k for k in range(1, 1001) if not (100 <= k < 130 or k == 500)]
    gaps = StepGaps()
    for k in steps[:5] + [steps[4]] + steps[5:] + [3]:   # one re-sent stamp, one going back
        gaps.add(k * h)
    assert gaps.missing == 31 and gaps.duplicates == 1 and gaps.backwards == 1
    assert gaps.step_ns == h and gaps.largest_gap_s == pytest.approx(0.031)
    assert gaps.first == h and gaps.last == 1000 * h
    # the stamp parser against rosbags' serializer (both byte orders it may meet: LE here)
    store = get_typestore(Stores.ROS2_JAZZY)
    Clock, Time = store.types['rosgraph_msgs/msg/Clock'], store.types['builtin_interfaces/msg/Time']
    raw = store.serialize_cdr(Clock(clock=Time(sec=7, nanosec=123456789)), 'rosgraph_msgs/msg/Clock')
    assert cdr_stamp_ns(raw) == 7_123_456_789
    assert cdr_stamp_ns(b'\x00\x01\x00\x00') is None


def test_a_second_writers_samples_are_recorded_but_not_counted_as_lost_steps(tmp_path: Path) -> None:
    """A rogue kinematics publisher stamping with the wall clock (seen in the secured-HIL test)
    was counted as ~1.8e12 lost steps. The step stream is the first writer's; another writer's
    samples are written to the bag, counted apart (``foreign``) and in the bag's metadata."""
    from rosbags.highlevel import AnyReader
    store = get_typestore(Stores.ROS2_JAZZY)
    Wrench = store.types['geometry_msgs/msg/WrenchStamped']
    Header, Time = store.types['std_msgs/msg/Header'], store.types['builtin_interfaces/msg/Time']
    Vec = store.types['geometry_msgs/msg/Vector3']
    W = store.types['geometry_msgs/msg/Wrench']

    def msg(stamp_ns: int) -> bytes:
        m = Wrench(header=Header(stamp=Time(sec=stamp_ns // 10**9, nanosec=stamp_ns % 10**9), frame_id=''),
                   wrench=W(force=Vec(x=0.0, y=1.0, z=0.0), torque=Vec(x=0.0, y=0.0, z=0.0)))
        return bytes(store.serialize_cdr(m, 'geometry_msgs/msg/WrenchStamped'))

    rec = recorder_node.BagRecorder(tmp_path / 'bag', recorder_node.parse_topic_list(['/panto/damper/force']))
    rec.open()
    sim, rogue = 'a' * 32, 'b' * 32
    wall = 1_797_455_186_041_000_000
    for k in range(1, 201):
        if k != 50:                                            # one step really missing
            rec.write('/panto/damper/force', k, msg(k * 1_000_000), sim)
        if k % 20 == 0:
            rec.write('/panto/damper/force', k, msg(wall + k), rogue)
    assert rec.lost == {'/panto/damper/force': 1}
    assert rec.foreign == {'/panto/damper/force': 10}
    assert rec.written_until_ns() == 200 * 1_000_000
    rec.close()
    with AnyReader([tmp_path / 'bag']) as reader:
        assert sum(1 for _ in reader.messages()) == 199 + 10      # every sample is in the bag
    import yaml
    custom = yaml.safe_load((tmp_path / 'bag' / 'metadata.yaml').read_text())['rosbag2_bagfile_information']['custom_data']
    assert custom['panto_ros.foreign:/panto/damper/force'] == '10' and custom['panto_ros.lost_steps'] == '1'
