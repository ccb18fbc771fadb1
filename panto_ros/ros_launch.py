"""What ``launch/sim.launch.py`` and ``launch/hil.launch.py`` share (ROS 2 launch API; imported
only by those files, i.e. on a ROS 2 install).

Parameter precedence (measured on ROS 2 Jazzy, rcl + launch_ros): a node-scoped block of a
parameter file (``sim_node:``) beats ``/**`` whatever the order, and launch_ros writes a Node's
``parameters=[{...}]`` dicts under ``/**`` unless the node's name *and namespace* are given --
then under ``/<ns>/<name>``. :func:`panto_node` always gives both (namespace ``/``), so the
launch arguments are node-scoped, come after the packaged files, and win over them (within one
scope the last assignment wins) -- whether a packaged file is node-scoped (config/bench.yaml) or
``/**`` (config/sim.yaml).
"""
from __future__ import annotations

from typing import Any

#: One regex for ``ros2 bag record``: every panto topic and /clock. (rosbag2 Jazzy stops
#: discovering once it has as many subscriptions as topics were *listed*, so topics and
#: ``--regex`` must not be mixed: ``/clock --regex '/panto/.*'`` recorded one topic.)
BAG_TOPIC_REGEX = '^/clock$|^/panto/.*'


def bag_record_cmd(bag_path: Any, secure: str = '') -> list[Any]:
    """``ros2 bag record`` of :data:`BAG_TOPIC_REGEX` into ``bag_path`` (MCAP, Jazzy's default);
    with ``secure`` (a keystore) as the recorder's enclave (:func:`secure_args`)."""
    cmd = ['ros2', 'bag', 'record', '-s', 'mcap', '-o', bag_path, '--regex', BAG_TOPIC_REGEX]
    return cmd + (['--ros-args'] + secure_args(secure, 'recorder_node')[1] if secure else [])


def secure_args(keystore: str, name: str) -> tuple[dict[str, str], list[str]]:
    """``secure:=KEYSTORE`` of the launch files: (environment, ROS arguments) of node ``name``.

    Its enclave ``/panto/<name>`` must exist (:func:`panto_ros.security.check_enclave`); ``''``
    gives nothing (security off).
    """
    if not keystore:
        return {}, []
    from panto_ros import security
    enclave = security.node_enclave(name)
    security.check_enclave(keystore, enclave)
    return security.ros_security_env(keystore), ['--enclave', enclave]


def panto_node(executable: str, parameters: list[Any], env: dict[str, str], secure: str = '',
               **kwargs: Any) -> Any:
    """A ``launch_ros.actions.Node`` of this package named ``executable`` in namespace ``/``
    (so its dict parameters are node-scoped and beat the packaged files, see the module doc);
    ``secure``: a keystore, the node runs as its enclave (:func:`secure_args`)."""
    from launch_ros.actions import Node
    sec_env, ros_arguments = secure_args(secure, executable)
    return Node(package='panto_ros', executable=executable, name=executable, namespace='/',
                parameters=parameters, output='screen', additional_env=dict(env, **sec_env),
                ros_arguments=ros_arguments, **kwargs)


def recorder(bag_path: str, secure: str = '') -> Any:
    """``ros2 bag record`` as a launch action (``record:=true``), secured like the nodes."""
    from launch.actions import ExecuteProcess
    return ExecuteProcess(cmd=bag_record_cmd(bag_path, secure), output='screen',
                          additional_env=secure_args(secure, 'recorder_node')[0])


def truthy(text: str) -> bool:
    """A launch argument's boolean value (``true``/``1``/``yes``/``on``, any case)."""
    return str(text).strip().lower() in ('true', '1', 'yes', 'on')
