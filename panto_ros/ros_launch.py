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


def bag_record_cmd(bag_path: Any) -> list[Any]:
    """``ros2 bag record`` of :data:`BAG_TOPIC_REGEX` into ``bag_path`` (MCAP, Jazzy's default)."""
    return ['ros2', 'bag', 'record', '-s', 'mcap', '-o', bag_path, '--regex', BAG_TOPIC_REGEX]


def panto_node(executable: str, parameters: list[Any], env: dict[str, str], **kwargs: Any) -> Any:
    """A ``launch_ros.actions.Node`` of this package named ``executable`` in namespace ``/``
    (so its dict parameters are node-scoped and beat the packaged files, see the module doc)."""
    from launch_ros.actions import Node
    return Node(package='panto_ros', executable=executable, name=executable, namespace='/',
                parameters=parameters, output='screen', additional_env=env, **kwargs)


def truthy(text: str) -> bool:
    """A launch argument's boolean value (``true``/``1``/``yes``/``on``, any case)."""
    return str(text).strip().lower() in ('true', '1', 'yes', 'on')
