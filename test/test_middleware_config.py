"""Loopback-only DDS configuration, QoS profile names and the topic table (no participants)."""
from __future__ import annotations

import os

import pytest

from rosbags.typesys import Stores, get_typestore

from panto_ros.errors import MiddlewareError
from panto_ros.middleware import base, loopback, msgs, topics


def test_generated_config_is_recognised_as_loopback_only() -> None:
    xml = loopback.loopback_config_xml()
    assert loopback.is_loopback_config(xml)
    for fragment in ('<NetworkInterface name="lo"/>', '<AllowMulticast>false</AllowMulticast>',
                     '<ParticipantIndex>auto</ParticipantIndex>',
                     '<MaxAutoParticipantIndex>64</MaxAutoParticipantIndex>',
                     '<Peer address="127.0.0.1"/>'):
        assert fragment in xml


@pytest.mark.parametrize('uri', [
    None, '', 'file:///etc/cyclonedds.xml',
    '<CycloneDDS><Domain><General><Interfaces><NetworkInterface name="eth0"/></Interfaces>'
    '<AllowMulticast>false</AllowMulticast></General><Discovery><Peers>'
    '<Peer address="127.0.0.1"/></Peers></Discovery></Domain></CycloneDDS>',
    loopback.loopback_config_xml().replace('false</AllowMulticast>', 'true</AllowMulticast>'),
    loopback.loopback_config_xml().replace('127.0.0.1', '10.0.0.7'),
])
def test_configs_that_could_leave_the_machine_are_not_loopback(uri: str | None) -> None:
    assert not loopback.is_loopback_config(uri)


def test_apply_replaces_a_user_uri_unless_network_is_allowed(monkeypatch) -> None:
    monkeypatch.setenv('CYCLONEDDS_URI', '<CycloneDDS/>')
    monkeypatch.delenv(loopback.ALLOW_NETWORK_ENV, raising=False)
    monkeypatch.delenv(loopback.MAX_PARTICIPANTS_ENV, raising=False)
    loopback.apply_loopback_config()
    assert os.environ['CYCLONEDDS_URI'] == loopback.loopback_config_xml()


def test_explicit_network_opt_in_keeps_the_user_uri(monkeypatch) -> None:
    monkeypatch.setenv('CYCLONEDDS_URI', '<CycloneDDS/>')
    monkeypatch.setenv(loopback.ALLOW_NETWORK_ENV, '1')
    loopback.apply_loopback_config()
    assert os.environ['CYCLONEDDS_URI'] == '<CycloneDDS/>'


def test_other_opt_in_values_do_not_allow_the_network(monkeypatch) -> None:
    monkeypatch.setenv('CYCLONEDDS_URI', '<CycloneDDS/>')
    monkeypatch.setenv(loopback.ALLOW_NETWORK_ENV, 'yes')
    monkeypatch.delenv(loopback.MAX_PARTICIPANTS_ENV, raising=False)
    loopback.apply_loopback_config()
    assert loopback.is_loopback_config(os.environ['CYCLONEDDS_URI'])


def test_participant_limit_comes_from_the_environment(monkeypatch) -> None:
    monkeypatch.setenv('CYCLONEDDS_URI', loopback.loopback_config_xml())  # restored afterwards
    monkeypatch.delenv(loopback.ALLOW_NETWORK_ENV, raising=False)
    monkeypatch.setenv(loopback.MAX_PARTICIPANTS_ENV, '32')
    loopback.apply_loopback_config()
    assert '<MaxAutoParticipantIndex>32<' in os.environ['CYCLONEDDS_URI']
    monkeypatch.setenv(loopback.MAX_PARTICIPANTS_ENV, 'many')
    with pytest.raises(MiddlewareError, match='PANTO_DDS_MAX_PARTICIPANTS'):
        loopback.apply_loopback_config()


def test_qos_profiles_follow_the_ros_profiles() -> None:
    assert base.resolve_qos('reliable') == base.QosProfile(True, False, 10)
    assert base.resolve_qos('sensor') == base.QosProfile(False, False, 5)
    assert base.resolve_qos('latched').transient_local
    with pytest.raises(ValueError, match='unknown QoS'):
        base.resolve_qos('fast')


def test_backend_selection_honours_panto_backend(monkeypatch) -> None:
    monkeypatch.setenv(base.BACKEND_ENV, 'dds')
    assert base.select_backend() == 'dds'
    monkeypatch.setenv(base.BACKEND_ENV, 'zenoh')
    with pytest.raises(MiddlewareError, match='PANTO_BACKEND'):
        base.select_backend()
    monkeypatch.delenv(base.BACKEND_ENV)
    assert base.select_backend() == 'dds'  # no rclpy on this machine


def test_topic_table_types_exist_in_the_jazzy_store_and_qos_names_are_known() -> None:
    store = get_typestore(Stores.ROS2_JAZZY)
    for spec in topics.TOPICS:
        assert spec.type in store.fielddefs, spec
        assert spec.type in msgs.MESSAGE_TYPES, spec
        assert spec.qos in base.QOS_PROFILES, spec
        assert spec.name == '/clock' or spec.name.startswith(topics.NAMESPACE + '/')


def test_topic_table_has_the_specified_names_and_types() -> None:
    expected = {
        '/panto/catenary/stiffness': 'sensor_msgs/msg/JointState',
        '/panto/framework/state': 'sensor_msgs/msg/JointState',
        '/panto/head/state': 'sensor_msgs/msg/JointState',
        '/panto/contact/force': 'geometry_msgs/msg/WrenchStamped',
        '/panto/damper/kinematics': 'sensor_msgs/msg/JointState',
        '/panto/damper/force': 'geometry_msgs/msg/WrenchStamped',
        '/panto/sim/status': 'diagnostic_msgs/msg/DiagnosticArray',
        '/panto/sim/timing': 'diagnostic_msgs/msg/DiagnosticArray',
        '/panto/bench/status': 'diagnostic_msgs/msg/DiagnosticArray',
        '/panto/bench/temperature': 'sensor_msgs/msg/Temperature',
        '/panto/bench/fault': 'std_msgs/msg/String',
        '/panto/bench/delay': 'std_msgs/msg/Float64',
        '/panto/estop': 'std_msgs/msg/Bool',
        '/panto/recorder/status': 'diagnostic_msgs/msg/DiagnosticArray',
        '/clock': 'rosgraph_msgs/msg/Clock',
    }
    assert {spec.name: spec.type for spec in topics.TOPICS} == expected


def test_markdown_table_lists_every_topic_with_its_rate() -> None:
    table = topics.markdown_table()
    lines = table.strip().splitlines()
    assert len(lines) == 2 + len(topics.TOPICS)
    for spec in topics.TOPICS:
        row = next(line for line in lines if f'`{spec.name}`' in line)
        assert f'`{spec.type}`' in row
        sim = spec.name in ('/clock',) or spec.name.split('/')[2] in (
            'catenary', 'framework', 'head', 'contact', 'damper')
        rate = '1 kHz' if sim else '1 Hz' if spec is topics.SIM_TIMING else '10 Hz'
        assert f'| {rate} |' in row


def test_by_name_rejects_unknown_topics() -> None:
    assert topics.by_name('/panto/damper/force') is topics.DAMPER_FORCE
    with pytest.raises(KeyError, match='not a panto_ros topic'):
        topics.by_name('/panto/damper/forces')
