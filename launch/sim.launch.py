"""ROS 2 launch: catenary_node, damper_node, sim_node (and optionally the recorder).

    ros2 launch panto_ros sim.launch.py [scenario:=operating] [case:=2] [mode:=lockstep] [record:=true]

The same graph as ``panto launch sim`` (which starts these processes without ROS 2).
Parameters come from config/sim.yaml; the launch arguments override the common ones.
"""
import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, ExecuteProcess
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    share = get_package_share_directory('panto_ros')
    params = os.path.join(share, 'config', 'sim.yaml')
    args = [DeclareLaunchArgument(n, default_value=d) for n, d in (
        ('scenario', 'operating'), ('case', '2'), ('mode', 'lockstep'), ('speed_kmh', '-1.0'),
        ('duration', '-1.0'), ('record', 'false'), ('bag_path', 'panto_bag'))]
    common = {'case': LaunchConfiguration('case')}
    scen = {'scenario': LaunchConfiguration('scenario'), 'speed_kmh': LaunchConfiguration('speed_kmh')}
    return LaunchDescription(args + [
        Node(package='panto_ros', executable='catenary_node', name='catenary_node',
             parameters=[params, common, scen], output='screen'),
        Node(package='panto_ros', executable='damper_node', name='damper_node',
             parameters=[params, common], output='screen'),
        Node(package='panto_ros', executable='sim_node', name='sim_node',
             parameters=[params, common, scen, {'mode': LaunchConfiguration('mode'),
                                                'duration': LaunchConfiguration('duration')}],
             output='screen'),
        ExecuteProcess(cmd=['ros2', 'bag', 'record', '-s', 'mcap', '-o', LaunchConfiguration('bag_path'),
                            '/clock', '--regex', '/panto/.*'],
                       condition=IfCondition(LaunchConfiguration('record')), output='screen'),
    ])
