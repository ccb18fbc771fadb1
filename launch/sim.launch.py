"""ROS 2 launch: catenary_node, damper_node, sim_node (and optionally ``ros2 bag record``).

    ros2 launch panto_ros sim.launch.py [scenario:=operating] [case:=2] [mode:=lockstep]
        [speed_kmh:=200.0] [duration:=5.0] [model:=simplified] [realtime_timeout:=0.1]
        [record:=true bag_path:=DIR] [view:=true view_port:=8765]
        [rt_priority:=30 cpus:=0] [secure:=KEYSTORE]

The same graph as ``panto launch sim`` (which starts these processes without ROS 2).
Parameters come from config/sim.yaml; every launch argument overrides it (the nodes get them
node-scoped, :func:`panto_ros.ros_launch.panto_node`). The launch ends when sim_node ends (its
``duration``; ``duration:=0.0`` runs until Ctrl-C). ``record:=true`` records every panto topic and
/clock with one regex (:data:`panto_ros.ros_launch.BAG_TOPIC_REGEX`) and config/bag_qos.yaml (KEEP_ALL
subscriptions: a recorder that lags loses nothing), and sim_node waits for the
recorder's subscription before its first step. ``realtime_timeout`` [s] (> 0): sim_node's
damper-force watchdog (``panto launch --realtime-timeout``). ``rt_priority``/``cpus``: the realtime deployment
of ``panto launch --rt-priority/--cpus``, with the same per-node priorities
(:func:`panto_ros.launcher.realtime_env`); 0 and '' leave it off. ``secure:=KEYSTORE``: DDS
Security, each node as its enclave ``/panto/<node>`` (a sim keystore needs a ``/panto/damper_node``
enclave: ``panto security enclave KEYSTORE /panto/damper_node``).
``view:=true`` also runs the live viewer (``panto view --port view_port``: page and Foxglove
WebSocket on 127.0.0.1; 0 = a free port, logged), as ``panto launch --view`` does: its own
process, normal scheduling, off the CPUs given to the loops. SIGTERM to ``ros2 launch`` stops the
graph as Ctrl-C does (:func:`panto_ros.ros_launch.sigterm_as_shutdown`; Jazzy's launch alone dies
and leaves the nodes).
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction, Shutdown
from launch.substitutions import LaunchConfiguration
from panto_ros.launcher import realtime_env
from panto_ros.ros_launch import panto_node, recorder, sigterm_as_shutdown, truthy, view_process


def _nodes(context):
    """The nodes, each with its realtime environment (needs the launch arguments' values)."""
    arg = lambda name: LaunchConfiguration(name).perform(context)  # noqa: E731
    params = os.path.join(get_package_share_directory('panto_ros'), 'config', 'sim.yaml')
    rt, cpus = int(arg('rt_priority')), arg('cpus')
    common = {'case': int(arg('case'))}
    scen = {'scenario': arg('scenario'), 'speed_kmh': float(arg('speed_kmh'))}
    sim = {'mode': arg('mode'), 'duration': float(arg('duration')),
           'wait_for_subscribers': 1 if truthy(arg('record')) else 0,
           'wait_for_view': truthy(arg('view'))}
    if float(arg('realtime_timeout')) > 0:
        sim['realtime_timeout_s'] = float(arg('realtime_timeout'))
    secure = arg('secure')
    view = [view_process(int(arg('view_port')), rt, cpus, secure)] if truthy(arg('view')) else []
    return ([recorder(arg('bag_path'), secure)] if truthy(arg('record')) else []) + view + [
        panto_node('catenary_node', [params, dict(common, **scen)], realtime_env('catenary_node', rt, cpus),
                   secure),
        panto_node('damper_node', [params, dict(common, model=arg('model'))],
                   realtime_env('damper_node', rt, cpus), secure),
        panto_node('sim_node', [params, dict(common, **scen, **sim)], realtime_env('sim_node', rt, cpus),
                   secure, on_exit=Shutdown(reason='sim_node ended')),
    ]


def generate_launch_description():
    args = [DeclareLaunchArgument(n, default_value=d) for n, d in (
        ('scenario', 'operating'), ('case', '2'), ('mode', 'lockstep'), ('speed_kmh', '-1.0'),
        ('duration', '-1.0'), ('model', 'simplified'), ('realtime_timeout', '0.0'),
        ('record', 'false'), ('bag_path', 'panto_bag'),
        ('rt_priority', '0'), ('cpus', ''), ('secure', ''), ('view', 'false'), ('view_port', '8765'))]
    return LaunchDescription(args + [
        sigterm_as_shutdown(),
        OpaqueFunction(function=_nodes),
    ])
