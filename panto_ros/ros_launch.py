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

import signal
from typing import Any

#: One regex for ``ros2 bag record``: every panto topic and /clock. (rosbag2 Jazzy stops
#: discovering once it has as many subscriptions as topics were *listed*, so topics and
#: ``--regex`` must not be mixed: ``/clock --regex '/panto/.*'`` recorded one topic.)
BAG_TOPIC_REGEX = '^/clock$|^/panto/.*'
#: The packaged subscription QoS of ``ros2 bag record`` (share/panto_ros/config/...).
BAG_QOS_FILE = 'config/bag_qos.yaml'


def bag_qos_overrides() -> dict[str, dict[str, str]]:
    """``--qos-profile-overrides-path`` content: every topic of the topic table with its
    publishers' reliability and durability and KEEP_ALL history.

    Without it rosbag2 subscribes KEEP_LAST 10 (its default depth), and a recorder that lags
    10 steps behind a 1 kHz topic loses samples from its reader queue -- on a loaded host it
    did. A reliable KEEP_ALL reader loses nothing: its queue has room, so it acknowledges, and
    Cyclone DDS keeps every unacknowledged sample in the writer (blocking the writer when that
    history is full) -- in lockstep the graph waits for the recorder. config/bag_qos.yaml is
    this function's output (test_launch_files.py checks it); override files do not count as
    listed topics, so discovery keeps going.
    """
    from panto_ros.middleware.base import resolve_qos
    from panto_ros.middleware.topics import TOPICS
    out = {}
    for spec in TOPICS:
        q = resolve_qos(spec.qos)
        out[spec.name] = {'history': 'keep_all', 'reliability': q.reliability_name,
                          'durability': q.durability_name}
    return out


def bag_record_cmd(bag_path: Any, qos_file: Any, secure: str = '') -> list[Any]:
    """``ros2 bag record`` of :data:`BAG_TOPIC_REGEX` into ``bag_path`` (MCAP, Jazzy's default)
    with the subscription QoS of ``qos_file`` (:func:`bag_qos_overrides`); with ``secure`` (a
    keystore) as the recorder's enclave (:func:`secure_args`)."""
    cmd = ['ros2', 'bag', 'record', '-s', 'mcap', '-o', bag_path, '--regex', BAG_TOPIC_REGEX,
           '--qos-profile-overrides-path', qos_file]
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
    """``ros2 bag record`` as a launch action (``record:=true``) with the packaged QoS file
    (:data:`BAG_QOS_FILE`), secured like the nodes."""
    import os

    from ament_index_python.packages import get_package_share_directory
    from launch.actions import ExecuteProcess
    qos_file = os.path.join(get_package_share_directory('panto_ros'), BAG_QOS_FILE)
    return ExecuteProcess(cmd=bag_record_cmd(bag_path, qos_file, secure), output='screen',
                          additional_env=secure_args(secure, 'recorder_node')[0])


def sigterm_as_shutdown() -> Any:
    """A launch action that makes SIGTERM to ``ros2 launch`` a clean shutdown, as Ctrl-C is.

    Jazzy's launch (3.4) registers a SIGTERM callback on its signal manager but installs no
    Python handler for SIGTERM, so the signal kills ``ros2 launch`` at once (exit -15) and leaves
    every node running (ros2/launch#666; measured here: the 1 kHz realtime loop kept going after
    ``kill <launch pid>``); with a handler its callback logs at ERROR and cancels the launch
    without stopping the nodes. This action installs a no-op Python handler (so the signal
    reaches launch's wakeup socket) and replaces launch's callback by one that emits
    ``Shutdown`` -- the event a node's end emits here: every process gets SIGINT, launch waits
    for them (escalating after ``sigterm_timeout``) and exits 0. A second SIGTERM is ignored.
    Where launch's internals differ (another version) it logs a warning and changes nothing.
    """
    from launch.actions import OpaqueFunction

    def install(context: Any) -> None:
        import logging

        from launch.events import Shutdown
        from launch.utilities.signal_management import AsyncSafeSignalManager
        log = logging.getLogger('launch.panto_ros')
        manager = getattr(AsyncSafeSignalManager, '_AsyncSafeSignalManager__current', None)
        if manager is None or not hasattr(manager, 'handle'):
            log.warning('SIGTERM left to launch (no signal manager found): nodes may outlive it')
            return
        done: list[int] = []

        def on_sigterm(signum: int) -> None:
            if done:
                return
            done.append(signum)
            context.emit_event_sync(Shutdown(reason='SIGTERM', due_to_sigint=False))

        try:
            signal.signal(signal.SIGTERM, lambda _signum, _frame: None)
        except ValueError:                  # not the main thread (an embedded LaunchService)
            log.warning('SIGTERM left to launch (not in the main thread): nodes may outlive it')
            return
        manager.handle(signal.SIGTERM, on_sigterm)

    return OpaqueFunction(function=install)


def view_process(port: int, rt_priority: int, cpus: str, secure: str = '') -> Any:
    """``view:=true``: the live viewer (``panto view``, :mod:`panto_ros.view`) as a launch
    process, as ``panto launch --view`` starts it (its own process, normal scheduling, pinned
    off the loops' CPUs ``cpus``); it ends with the launch. ``secure``: as ``panto launch
    --secure`` runs it, as its enclave through rcl's override variable."""
    from launch.actions import ExecuteProcess

    from panto_ros.launcher import view_command, view_env
    env = view_env(rt_priority, cpus)
    if secure:
        from panto_ros import security
        env.update(secure_args(secure, 'view')[0])
        env['ROS_SECURITY_ENCLAVE_OVERRIDE'] = security.node_enclave('view')
    return ExecuteProcess(cmd=view_command(port), name='panto_view', output='screen',
                          additional_env=env)


def truthy(text: str) -> bool:
    """A launch argument's boolean value (``true``/``1``/``yes``/``on``, any case)."""
    return str(text).strip().lower() in ('true', '1', 'yes', 'on')
