"""launch/*.launch.py against a stand-in of the ROS 2 launch API (no ROS 2 here).

The stand-in records what the documented constructors get (``launch_ros.actions.Node(package,
executable, name, parameters, output, additional_env)``, ``launch.actions.OpaqueFunction(function)``,
``LaunchConfiguration(name).perform(context)``), so the test checks what the launch files ask
ROS 2 to start: the console scripts of setup.py, one node each, and the realtime environment of
:func:`panto_ros.launcher.realtime_env` per node.
"""
from __future__ import annotations

import os
import re
import runpy
import sys
import types

import pytest

from panto_ros.launcher import realtime_env

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


class _Recorded:
    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


class LaunchConfiguration(_Recorded):
    def perform(self, context):
        return context[self.args[0]]


def _stand_in(monkeypatch) -> None:
    mods = {name: types.ModuleType(name) for name in (
        'launch', 'launch.actions', 'launch.conditions', 'launch.substitutions', 'launch_ros',
        'launch_ros.actions', 'ament_index_python', 'ament_index_python.packages')}
    mods['launch'].LaunchDescription = lambda entities: list(entities)
    for name in ('DeclareLaunchArgument', 'ExecuteProcess', 'OpaqueFunction', 'Shutdown'):
        setattr(mods['launch.actions'], name, type(name, (_Recorded,), {}))
    mods['launch.conditions'].IfCondition = type('IfCondition', (_Recorded,), {})
    mods['launch.substitutions'].LaunchConfiguration = LaunchConfiguration
    mods['launch.substitutions'].PythonExpression = type('PythonExpression', (_Recorded,), {})
    mods['launch_ros.actions'].Node = type('Node', (_Recorded,), {})
    mods['ament_index_python.packages'].get_package_share_directory = lambda pkg: f'/share/{pkg}'
    for name, mod in mods.items():
        monkeypatch.setitem(sys.modules, name, mod)


def _nodes(monkeypatch, path: str, **values: str) -> list[_Recorded]:
    _stand_in(monkeypatch)
    entities = runpy.run_path(os.path.join(ROOT, 'launch', path))['generate_launch_description']()
    defaults = {e.args[0]: e.kwargs['default_value'] for e in entities
                if type(e).__name__ == 'DeclareLaunchArgument'}
    opaque = [e for e in entities if type(e).__name__ == 'OpaqueFunction'
              and e.kwargs['function'].__name__ == '_nodes']
    assert len(opaque) == 1
    return opaque[0].kwargs['function'](dict(defaults, **values))


def _console_scripts() -> set[str]:
    with open(os.path.join(ROOT, 'setup.py'), encoding='utf-8') as fh:
        return set(re.findall(r"'(\w+) = panto_ros", fh.read()))


@pytest.mark.parametrize('path, expected', [
    ('sim.launch.py', ['catenary_node', 'damper_node', 'sim_node']),
    ('hil.launch.py', ['catenary_node', 'damper_bridge_node', 'sim_node'])])
def test_launch_file_starts_console_scripts_with_their_node_names(monkeypatch, path, expected) -> None:
    nodes = _nodes(monkeypatch, path)
    assert [n.kwargs['executable'] for n in nodes] == expected
    assert [n.kwargs['name'] for n in nodes] == expected
    assert set(expected) <= _console_scripts()


@pytest.mark.parametrize('path', ['sim.launch.py', 'hil.launch.py'])
def test_launch_file_leaves_scheduling_alone_by_default(monkeypatch, path) -> None:
    assert all(n.kwargs['additional_env'] == {} for n in _nodes(monkeypatch, path))


@pytest.mark.parametrize('path', ['sim.launch.py', 'hil.launch.py'])
def test_launch_file_realtime_arguments_give_each_node_its_role_environment(monkeypatch, path) -> None:
    nodes = _nodes(monkeypatch, path, rt_priority='30', cpus='0-2')
    for n in nodes:
        assert n.kwargs['additional_env'] == realtime_env(n.kwargs['name'], 30, '0-2')
    sim = next(n for n in nodes if n.kwargs['name'] == 'sim_node')
    assert sim.kwargs['additional_env']['PANTO_RT_PRIORITY'] == '30'


@pytest.mark.parametrize('iface, cpus', [('virtual', '0-1'), ('socketcan', '0')])
def test_hil_launch_file_refuses_fewer_cpus_than_its_1khz_loops(monkeypatch, iface, cpus) -> None:
    from panto_ros.errors import ParameterError
    with pytest.raises(ParameterError, match='1 kHz loops'):
        _nodes(monkeypatch, 'hil.launch.py', rt_priority='30', cpus=cpus, can_interface=iface)


@pytest.mark.parametrize('iface, relax, relaxed', [
    ('virtual', 'auto', True), ('socketcan', 'auto', False), ('socketcan', 'true', True),
    ('virtual', 'false', False)])
def test_hil_launch_file_runs_realtime_and_relaxes_watchdogs_as_panto_launch(
        monkeypatch, iface, relax, relaxed) -> None:
    from panto_ros.launcher import EMULATED_HIL_WATCHDOGS, SIM_REALTIME_TIMEOUT_HIL_S
    nodes = {n.kwargs['name']: n for n in _nodes(monkeypatch, 'hil.launch.py', can_interface=iface,
                                                  can_channel='can0', relax_watchdogs=relax,
                                                  duration='3.0')}
    bridge = nodes['damper_bridge_node'].kwargs['parameters'][-1]
    sim = nodes['sim_node'].kwargs['parameters'][-1]
    assert sim['mode'] == 'realtime' and sim['duration'] == 3.0
    assert bridge.get('emulator.enabled', False) is (iface == 'virtual')
    for key, value in EMULATED_HIL_WATCHDOGS.items():
        assert (bridge.get(key) == value) is relaxed
    assert (sim.get('realtime_timeout_s') == SIM_REALTIME_TIMEOUT_HIL_S) is relaxed


def test_launch_files_give_every_node_a_namespace_so_overrides_are_node_scoped(monkeypatch) -> None:
    """launch_ros writes dict parameters under /<ns>/<name> only when both are given (then they
    beat the packaged files' node-scoped blocks; see panto_ros/ros_launch.py)."""
    for path in ('sim.launch.py', 'hil.launch.py'):
        for n in _nodes(monkeypatch, path):
            assert n.kwargs['namespace'] == '/' and n.kwargs['name'] == n.kwargs['executable']
            assert isinstance(n.kwargs['parameters'][-1], dict)


@pytest.mark.parametrize('path', ['sim.launch.py', 'hil.launch.py'])
def test_launch_file_view_true_adds_the_viewer_off_the_loops_cpus(monkeypatch, path) -> None:
    """``view:=true``: ``panto view`` as its own process, as ``panto launch --view`` starts it."""
    from panto_ros.launcher import view_command, view_env
    entities = _nodes(monkeypatch, path, view='true', view_port='0', cpus='1-3',
                      can_interface='socketcan')
    views = [e for e in entities if type(e).__name__ == 'ExecuteProcess']
    assert len(views) == 1
    assert views[0].kwargs['cmd'] == view_command(0)
    assert views[0].kwargs['cmd'][1:3] == ['-m', 'panto_ros.view']
    assert views[0].kwargs['additional_env'] == view_env(0, '1-3')
    assert not any(type(e).__name__ == 'ExecuteProcess' for e in _nodes(monkeypatch, path))


def test_hil_launch_file_watchdog_s_sets_every_relaxed_watchdog(monkeypatch) -> None:
    from panto_ros.launcher import BENCH_WATCHDOG_KEYS, EMULATED_HIL_WATCHDOGS
    nodes = {n.kwargs['name']: n for n in _nodes(monkeypatch, 'hil.launch.py', watchdog_s='0.5')}
    bridge = nodes['damper_bridge_node'].kwargs['parameters'][-1]
    assert set(EMULATED_HIL_WATCHDOGS) < set(BENCH_WATCHDOG_KEYS)
    assert {key: bridge[key] for key in BENCH_WATCHDOG_KEYS} == dict.fromkeys(BENCH_WATCHDOG_KEYS, 0.5)


def test_packaged_bag_qos_file_is_the_topic_tables_keep_all_profile() -> None:
    """config/bag_qos.yaml (``ros2 bag record --qos-profile-overrides-path``) covers every topic
    of the table with KEEP_ALL (rosbag2's own default, KEEP_LAST 10, loses samples when it lags)."""
    import yaml

    from panto_ros.middleware.topics import TOPICS
    from panto_ros.ros_launch import BAG_QOS_FILE, bag_qos_overrides
    with open(os.path.join(ROOT, BAG_QOS_FILE), encoding='utf-8') as fh:
        packaged = yaml.safe_load(fh)
    assert packaged == bag_qos_overrides()
    assert set(packaged) == {t.name for t in TOPICS}
    assert all(q['history'] == 'keep_all' for q in packaged.values())


@pytest.mark.parametrize('path', ['sim.launch.py', 'hil.launch.py'])
def test_record_runs_ros2_bag_record_with_one_regex_and_the_qos_file(monkeypatch, path) -> None:
    entities = _nodes(monkeypatch, path, record='true', bag_path='b1')
    (rec,) = [e for e in entities if type(e).__name__ == 'ExecuteProcess']
    cmd = rec.kwargs['cmd']
    assert cmd[:3] == ['ros2', 'bag', 'record'] and '--regex' in cmd
    # no topic listed beside the regex (rosbag2 would stop discovering after that many)
    listed = [c for i, c in enumerate(cmd) if isinstance(c, str) and c.startswith('/')
              and cmd[i - 1] not in ('--qos-profile-overrides-path',)]
    assert listed == []
    assert cmd[cmd.index('--qos-profile-overrides-path') + 1] == '/share/panto_ros/config/bag_qos.yaml'
