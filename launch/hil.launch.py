"""ROS 2 launch: sim_node (realtime), catenary_node, damper_bridge_node (and the recorder).

    ros2 launch panto_ros hil.launch.py can_interface:=socketcan can_channel:=can0 [record:=true]
        [rt_priority:=30 cpus:=0]

With ``can_interface:=virtual`` (default) the bench emulator runs inside the bridge process on a
python-can virtual channel (as ``panto launch hil`` does when no bench is named). Bridge and
emulator parameters come from config/bench.yaml. ``rt_priority``/``cpus``: the realtime
deployment, as in sim.launch.py (:func:`panto_ros.launcher.realtime_env`).
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, ExecuteProcess, OpaqueFunction
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node
from panto_ros.launcher import realtime_env, require_cpus_for_loops


def _nodes(context):
    """The nodes, each with its realtime environment (needs the launch arguments' values)."""
    share = get_package_share_directory('panto_ros')
    sim_params = os.path.join(share, 'config', 'sim.yaml')
    bench_params = os.path.join(share, 'config', 'bench.yaml')
    rt = int(LaunchConfiguration('rt_priority').perform(context))
    cpus = LaunchConfiguration('cpus').perform(context)
    iface = LaunchConfiguration('can_interface')
    emulated = PythonExpression(["'", iface, "' == 'virtual'"])
    require_cpus_for_loops(cpus, ['sim_node', 'damper_bridge_node']
                           + (['bench emulator'] if iface.perform(context) == 'virtual' else []))
    common = {'case': LaunchConfiguration('case')}
    return [
        Node(package='panto_ros', executable='catenary_node', name='catenary_node',
             parameters=[sim_params, common, {'scenario': LaunchConfiguration('scenario')}], output='screen',
             additional_env=realtime_env('catenary_node', rt, cpus)),
        Node(package='panto_ros', executable='damper_bridge_node', name='damper_bridge_node',
             parameters=[bench_params, {'can.interface': iface, 'can.channel': LaunchConfiguration('can_channel'),
                                        'compensation.enabled': LaunchConfiguration('compensation'),
                                        'emulator.enabled': emulated,
                                        'emulator.can.interface': iface,
                                        'emulator.can.channel': LaunchConfiguration('can_channel')}],
             output='screen', additional_env=realtime_env('damper_bridge_node', rt, cpus)),
        Node(package='panto_ros', executable='sim_node', name='sim_node',
             parameters=[sim_params, common, {'scenario': LaunchConfiguration('scenario'), 'mode': 'realtime',
                                              'duration': LaunchConfiguration('duration')}],
             output='screen', additional_env=realtime_env('sim_node', rt, cpus)),
    ]


def generate_launch_description():
    args = [DeclareLaunchArgument(n, default_value=d) for n, d in (
        ('scenario', 'operating'), ('case', '2'), ('duration', '-1.0'), ('can_interface', 'virtual'),
        ('can_channel', 'panto_hil'), ('compensation', 'false'), ('record', 'false'),
        ('bag_path', 'panto_hil_bag'), ('rt_priority', '0'), ('cpus', ''))]
    return LaunchDescription(args + [
        OpaqueFunction(function=_nodes),
        ExecuteProcess(cmd=['ros2', 'bag', 'record', '-s', 'mcap', '-o', LaunchConfiguration('bag_path'),
                            '/clock', '--regex', '/panto/.*'],
                       condition=IfCondition(LaunchConfiguration('record')), output='screen'),
    ])
