"""ROS 2 launch: sim_node (realtime), catenary_node, damper_bridge_node (and ``ros2 bag record``).

    ros2 launch panto_ros hil.launch.py can_interface:=socketcan can_channel:=can0 [record:=true]
        [duration:=10.0] [scenario:=operating] [case:=2] [compensation:=true]
        [relax_watchdogs:=auto|true|false] [watchdog_s:=S] [realtime_timeout:=S] [view:=true]
        [rt_priority:=30 cpus:=0,1] [secure:=KEYSTORE]

With ``can_interface:=virtual`` (default) the bench emulator runs inside the bridge process on a
python-can virtual channel (``emulator_delay`` [s] its transport delay), the same wiring as
``panto launch hil`` when no bench is named (:func:`panto_ros.bench.launch.hil_processes`).
Bridge and emulator parameters come from config/bench.yaml, the launch arguments override them
(node-scoped, :func:`panto_ros.ros_launch.panto_node`). ``relax_watchdogs``: ``auto`` (default)
gives an emulated bench on a shared host the slack of ``panto launch hil``
(:data:`panto_ros.launcher.EMULATED_HIL_WATCHDOGS`, and sim_node's damper-force watchdog
:data:`~panto_ros.launcher.SIM_REALTIME_TIMEOUT_HIL_S`) and keeps config/bench.yaml's 10/20 ms
for a real bench; ``true``/``false`` force it. ``realtime_timeout`` [s] (> 0) sets sim_node's
watchdog explicitly; ``watchdog_s`` [s] (> 0, at most 1) every time watchdog of the bench
(:data:`~panto_ros.launcher.BENCH_WATCHDOG_KEYS`: the bridge's feedback, cycle and heartbeat
watchdogs, its target timeout, the emulator's command timeout) -- for a slow or shared host, where
a 1 kHz emulated bench sharing one CPU with sim_node saw 50 ms cycle gaps and 0.5 s without a
heartbeat. ``rt_priority``/``cpus``: the realtime deployment, as in sim.launch.py.
``view:=true`` (``view_port``, default 8765) also runs the live viewer, as in sim.launch.py.
``secure:=KEYSTORE`` (``panto security init``): every node, ``ros2 bag record`` and the viewer
run as their enclaves ``/panto/<node>`` with DDS Security enforced
(:func:`panto_ros.ros_launch.secure_args`). The launch ends when sim_node ends; SIGTERM to
``ros2 launch`` stops it as Ctrl-C does (:func:`panto_ros.ros_launch.sigterm_as_shutdown`).
"""
import argparse
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction, Shutdown
from launch.substitutions import LaunchConfiguration
from panto_ros.bench.launch import hil_processes
from panto_ros.errors import ParameterError
from panto_ros.launcher import (BENCH_WATCHDOG_KEYS, EMULATED_HIL_WATCHDOGS,
                                SIM_REALTIME_TIMEOUT_HIL_S, realtime_env, require_cpus_for_loops)
from panto_ros.ros_launch import panto_node, recorder, sigterm_as_shutdown, truthy, view_process


def _nodes(context):
    """The nodes, each with its realtime environment (needs the launch arguments' values)."""
    arg = lambda name: LaunchConfiguration(name).perform(context)  # noqa: E731
    share = get_package_share_directory('panto_ros')
    sim_params = os.path.join(share, 'config', 'sim.yaml')
    bench_params = os.path.join(share, 'config', 'bench.yaml')
    rt, cpus = int(arg('rt_priority')), arg('cpus')
    iface = arg('can_interface')
    emulated = iface == 'virtual'
    relax = arg('relax_watchdogs').strip().lower()
    if relax not in ('auto', 'true', 'false'):
        raise ParameterError('relax_watchdogs', relax, 'expected auto, true or false')
    relax = emulated if relax == 'auto' else relax == 'true'
    common = {'case': int(arg('case'))}
    (name, _module, bridge), = hil_processes(argparse.Namespace(
        bench_interface='' if emulated else iface, bench_channel=arg('can_channel'),
        emulator_delay=float(arg('emulator_delay')), compensation=truthy(arg('compensation')),
        case=common['case'], params_file=''))
    loops = ['sim_node', name] + (['bench emulator'] if emulated else [])
    require_cpus_for_loops(cpus, loops)
    sim = {'scenario': arg('scenario'), 'mode': 'realtime', 'duration': float(arg('duration')),
           'wait_for_subscribers': 1 if truthy(arg('record')) else 0,
           'wait_for_view': truthy(arg('view'))}
    if relax:
        bridge.update(EMULATED_HIL_WATCHDOGS)
        sim['realtime_timeout_s'] = SIM_REALTIME_TIMEOUT_HIL_S
    if float(arg('watchdog_s')) > 0:
        bridge.update(dict.fromkeys(BENCH_WATCHDOG_KEYS, float(arg('watchdog_s'))))
    if float(arg('realtime_timeout')) > 0:
        sim['realtime_timeout_s'] = float(arg('realtime_timeout'))
    secure = arg('secure')
    view = [view_process(int(arg('view_port')), rt, cpus, secure)] if truthy(arg('view')) else []
    return ([recorder(arg('bag_path'), secure)] if truthy(arg('record')) else []) + view + [
        panto_node('catenary_node', [sim_params, dict(common, scenario=sim['scenario'])],
                   realtime_env('catenary_node', rt, cpus), secure),
        panto_node(name, [bench_params, bridge], realtime_env(name, rt, cpus), secure),
        panto_node('sim_node', [sim_params, dict(common, **sim)], realtime_env('sim_node', rt, cpus),
                   secure, on_exit=Shutdown(reason='sim_node ended')),
    ]


def generate_launch_description():
    args = [DeclareLaunchArgument(n, default_value=d) for n, d in (
        ('scenario', 'operating'), ('case', '2'), ('duration', '-1.0'), ('can_interface', 'virtual'),
        ('can_channel', 'can0'), ('emulator_delay', '0.0'), ('compensation', 'false'),
        ('relax_watchdogs', 'auto'), ('watchdog_s', '0.0'), ('realtime_timeout', '0.0'),
        ('record', 'false'), ('bag_path', 'panto_hil_bag'), ('rt_priority', '0'), ('cpus', ''),
        ('secure', ''), ('view', 'false'), ('view_port', '8765'))]
    return LaunchDescription(args + [
        sigterm_as_shutdown(),
        OpaqueFunction(function=_nodes),
    ])
