"""ROS 2 launch: catenary_node, damper_node, sim_node (and optionally the recorder).

    ros2 launch panto_ros sim.launch.py [scenario:=operating] [case:=2] [mode:=lockstep] [record:=true]
        [rt_priority:=30 cpus:=0]

The same graph as ``panto launch sim`` (which starts these processes without ROS 2).
Parameters come from config/sim.yaml; the launch arguments override the common ones.
``rt_priority``/``cpus``: the realtime deployment of ``panto launch --rt-priority/--cpus``, with the
same per-node priorities (:func:`panto_ros.launcher.realtime_env`); 0 and '' leave it off.
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, ExecuteProcess, OpaqueFunction
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node
from panto_ros.launcher import realtime_env


def _nodes(context):
    """The nodes, each with its realtime environment (needs the launch arguments' values)."""
    share = get_package_share_directory('panto_ros')
    params = os.path.join(share, 'config', 'sim.yaml')
    rt = int(LaunchConfiguration('rt_priority').perform(context))
    cpus = LaunchConfiguration('cpus').perform(context)
    common = {'case': LaunchConfiguration('case')}
    scen = {'scenario': LaunchConfiguration('scenario'), 'speed_kmh': LaunchConfiguration('speed_kmh')}
    return [
        Node(package='panto_ros', executable='catenary_node', name='catenary_node',
             parameters=[params, common, scen], output='screen',
             additional_env=realtime_env('catenary_node', rt, cpus)),
        Node(package='panto_ros', executable='damper_node', name='damper_node',
             parameters=[params, common], output='screen',
             additional_env=realtime_env('damper_node', rt, cpus)),
        Node(package='panto_ros', executable='sim_node', name='sim_node',
             parameters=[params, common, scen, {'mode': LaunchConfiguration('mode'),
                                                'duration': LaunchConfiguration('duration')}],
             output='screen', additional_env=realtime_env('sim_node', rt, cpus)),
    ]


def generate_launch_description():
    args = [DeclareLaunchArgument(n, default_value=d) for n, d in (
        ('scenario', 'operating'), ('case', '2'), ('mode', 'lockstep'), ('speed_kmh', '-1.0'),
        ('duration', '-1.0'), ('record', 'false'), ('bag_path', 'panto_bag'),
        ('rt_priority', '0'), ('cpus', ''))]
    return LaunchDescription(args + [
        OpaqueFunction(function=_nodes),
        ExecuteProcess(cmd=['ros2', 'bag', 'record', '-s', 'mcap', '-o', LaunchConfiguration('bag_path'),
                            '/clock', '--regex', '/panto/.*'],
                       condition=IfCondition(LaunchConfiguration('record')), output='screen'),
    ])
