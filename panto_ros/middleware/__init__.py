"""Pub/sub middleware of panto_ros: one node interface, two backends.

* :mod:`~panto_ros.middleware.base` -- the interface node code uses (:func:`create_node`,
  :class:`Node`, QoS profile names, stamp helpers, :func:`run_main`).
* :mod:`~panto_ros.middleware.topics` -- the topic table (names, types, QoS, units).
* :mod:`~panto_ros.middleware.params` -- ROS command-line and parameter-file parsing.
* :mod:`~panto_ros.middleware.dds_backend` -- Cyclone DDS with ROS 2 wire conventions, always on
  the loopback-only configuration of :mod:`~panto_ros.middleware.loopback`.
* :mod:`~panto_ros.middleware.rclpy_backend` -- rclpy (a sourced ROS 2 Jazzy).
* :mod:`~panto_ros.middleware.msgs` -- ROS message types as Cyclone DDS IdlStructs.

Importing this package imports neither rclpy nor cyclonedds; the backend is loaded by
:func:`create_node`.
"""
from __future__ import annotations

from panto_ros.middleware import topics
from panto_ros.middleware.base import (
    QOS_PROFILES, MessageInfo, Node, Publisher, QosProfile, Subscription, ThreadExecutor,
    Timer, create_node, run_main, select_backend, set_stamp, stamp_to_ns,
)

__all__ = [
    'QOS_PROFILES', 'MessageInfo', 'Node', 'Publisher', 'QosProfile', 'Subscription',
    'ThreadExecutor', 'Timer',
    'create_node', 'run_main', 'select_backend', 'set_stamp', 'stamp_to_ns', 'topics',
]
