"""The node suite on a REAL ROS 2 Jazzy: colcon, ``ros2 run``, ``ros2 launch``, ``ros2 bag``.

Skipped (with the reason) where no ROS 2 is sourced; ``.ci/run`` runs it on the source-built
Jazzy of ../shared/ros2. Truths: the embedded runner (``panto run``'s code path, in this process)
for the lockstep results; a plain rclpy subscriber in this process (not the backend under test)
for what the graph publishes; ``ros2 bag info`` / ``ros2 bag play`` and rosbag2_py (rosbag2's own
readers) for the bags; test_view.py's Foxglove client (written from the protocol spec) for the
viewer; the processes' exit codes and output for the shutdown. Every child runs in its own process
group, which a finalizer kills (``no_leaked_processes``), also when a test fails.
"""
from __future__ import annotations

import os
import re
import signal
import subprocess
import time

import numpy as np
import pytest

from _ros2_helpers import no_leaked_processes  # noqa: F401  (autouse: kills each test's groups)
from _ros2_helpers import (Collector, Proc, assert_clean, needs_ros2, python_node, ros2_run, ros_env,
                           share_dir, sim_node_topics)

pytestmark = needs_ros2

CONSOLE_SCRIPTS = ('sim_node', 'catenary_node', 'damper_node', 'damper_bridge_node',
                   'recorder_node', 'bench_emulator')
#: Every topic the sim graph publishes (a bag of it must hold each).
SIM_GRAPH_TOPICS = ('/clock', '/panto/catenary/stiffness', '/panto/contact/force',
                    '/panto/damper/force', '/panto/damper/kinematics', '/panto/framework/state',
                    '/panto/head/state', '/panto/sim/status')
RMW_LINE = r'backend rclpy, RMW rmw_cyclonedds_cpp'


def _reference(scenario: str, case: int, speed_kmh: float | None, duration: float,
               model: str | None = None):
    """Contact force of the embedded runner (``panto run --coupling sampled``, sim_node's
    zero-order hold) by ns stamp; ``model`` the damper model's name (default the case's)."""
    from panto_ros.model.params import load_params
    from panto_ros.sim.runner import run
    from panto_ros.sim.scenarios import build
    ref = run(build(scenario, load_params(case=case), speed_kmh=speed_kmh, duration=duration),
              model, coupling='sampled', case=case)
    return dict(zip(np.rint(ref['t'] * 1e9).astype(np.int64).tolist(), ref['F_c'].tolist()))


def _assert_equals_reference(got: list, ref: dict[int, float]) -> None:
    forces = {stamp: msg.wrench.force.z for stamp, msg in got}
    assert sorted(forces) == sorted(ref), \
        f'{len(forces)} contact-force stamps received, {len(ref)} steps expected'
    err = max(abs(forces[s] - ref[s]) for s in ref)
    assert err <= 1e-9 * max(abs(v) for v in ref.values()), f'max |F_c - panto run| = {err} N'


def _stop_all(procs: list[Proc]) -> None:
    for p in procs:
        p.kill()


def test_colcon_built_package_lists_every_console_script() -> None:
    out = subprocess.run(['ros2', 'pkg', 'executables', 'panto_ros'], env=ros_env(),
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert {line.split()[1] for line in out.stdout.splitlines()} >= set(CONSOLE_SCRIPTS)


def test_ros2_run_lockstep_graph_equals_panto_run_and_p_beats_the_params_file(tmp_path) -> None:
    """``ros2 run`` of each node with the packaged params file and -p overrides after it; the
    overrides take effect (they did not before config/sim.yaml went /**), the result equals the
    embedded runner, and SIGINT / SIGTERM end the peers with exit 0, no traceback, no ERROR."""
    params = str(share_dir() / 'config' / 'sim.yaml')
    common = ['--params-file', params, '-p', 'case:=1']
    collector = Collector(sim_node_topics())
    procs = []
    try:
        procs = [Proc(ros2_run('catenary_node', *common, '-p', 'speed_kmh:=160.0'), ros_env(),
                      tmp_path, 'catenary'),
                 Proc(ros2_run('damper_node', *common), ros_env(), tmp_path, 'damper'),
                 Proc(ros2_run('sim_node', *common, '-p', 'speed_kmh:=160.0', '-p', 'duration:=0.3',
                               '-p', 'wait_for_subscribers:=1'), ros_env(), tmp_path, 'sim')]
        sim = procs[2]
        assert sim.wait(120) == 0, sim.output()
        assert re.search(r'sim_node running: operating, case 1, lockstep, 1000 Hz, 0\.3 s', sim.output())
        assert procs[0].wait_for_output(r'v = 160\.0 km/h', 10), procs[0].output()
        procs[0].signal(signal.SIGINT)        # a terminal's Ctrl-C: ros2 run and the node
        procs[1].signal_node(signal.SIGTERM)  # kill <node pid> (ros2 run returns its code)
        for p in procs:
            assert p.wait(30) == 0, p.output()
            assert re.search(RMW_LINE, p.output()), p.output()
            assert_clean(p.output(), p.name)
    finally:
        _stop_all(procs)
        collector.close()
    _assert_equals_reference(collector.got['/panto/contact/force'],
                             _reference('operating', 1, 160.0, 0.3))


def test_mixed_backend_graph_dds_damper_with_rclpy_sim_equals_panto_run(tmp_path) -> None:
    """damper_node on the Cyclone DDS backend, catenary_node and sim_node on rclpy; the DDS node
    is visible to ``ros2 node info`` with its endpoints (ros_discovery_info)."""
    collector = Collector(sim_node_topics())
    procs = []
    try:
        procs = [Proc(ros2_run('catenary_node'), ros_env(), tmp_path, 'catenary'),
                 Proc(python_node('damper_node'), ros_env('dds'), tmp_path, 'damper_dds'),
                 Proc(ros2_run('sim_node', '-p', 'duration:=0.2', '-p', 'wait_for_subscribers:=1'),
                      ros_env(), tmp_path, 'sim')]
        assert procs[2].wait(120) == 0, procs[2].output()
        assert 'backend dds' in procs[1].output()
        # the DDS-backend node is in the ROS graph (its ros_discovery_info), with its endpoints
        info = subprocess.run(['ros2', 'node', 'info', '/damper_node', '--no-daemon',
                               '--spin-time', '3'], env=ros_env(), capture_output=True, text=True,
                              timeout=60)
        assert info.returncode == 0, info.stdout + info.stderr
        pubs = info.stdout.split('Publishers:')[1].split('Service Servers:')[0]
        subs = info.stdout.split('Subscribers:')[1].split('Publishers:')[0]
        assert '/panto/damper/force: geometry_msgs/msg/WrenchStamped' in pubs, info.stdout
        assert '/panto/damper/kinematics: sensor_msgs/msg/JointState' in subs, info.stdout
        for p in procs[:2]:
            p.signal(signal.SIGINT)
        for p in procs:
            assert p.wait(30) == 0, p.output()
            assert_clean(p.output(), p.name)
    finally:
        _stop_all(procs)
        collector.close()
    _assert_equals_reference(collector.got['/panto/contact/force'],
                             _reference('operating', 2, None, 0.2))


def test_sim_launch_arguments_take_effect_and_record_true_bags_every_topic(tmp_path) -> None:
    """``ros2 launch panto_ros sim.launch.py`` with arguments: the run has the asked scenario,
    case, speed, damper model and duration (the launch ends by itself after it), and
    ``record:=true`` writes a bag that ``ros2 bag info`` lists with every topic and
    ``ros2 bag play`` replays."""
    bag = tmp_path / 'bag'
    launch = Proc(['ros2', 'launch', 'panto_ros', 'sim.launch.py', 'scenario:=operating', 'case:=3',
                   'speed_kmh:=160.0', 'model:=linear', 'duration:=0.4', 'record:=true',
                   f'bag_path:={bag}'], ros_env(), tmp_path, 'launch')
    try:
        assert launch.wait(180) == 0, launch.output()
    finally:
        launch.kill()
    out = launch.output()
    assert re.search(r'sim_node running: operating, case 3, lockstep, 1000 Hz, 0\.4 s', out), out
    assert re.search(r'v = 160\.0 km/h', out) and "'model': 'linear'" in out, out
    assert re.search(RMW_LINE, out), out
    assert_clean(out, 'ros2 launch sim.launch.py')
    info = subprocess.run(['ros2', 'bag', 'info', str(bag)], env=ros_env(), capture_output=True,
                          text=True, timeout=60)
    assert info.returncode == 0, info.stderr
    counts = {m.group(1): int(m.group(2)) for m in
              re.finditer(r'Topic: (\S+) \| Type: \S+ \| Count: (\d+)', info.stdout)}
    assert set(SIM_GRAPH_TOPICS) <= set(counts), info.stdout
    assert all(counts[t] > 0 for t in SIM_GRAPH_TOPICS), info.stdout

    collector = Collector(sim_node_topics())
    try:
        play = subprocess.run(['ros2', 'bag', 'play', str(bag), '--topics', '/panto/contact/force',
                               '--delay', '1.0'],
                              env=ros_env(), capture_output=True, text=True, timeout=120)
        assert play.returncode == 0, play.stdout + play.stderr
    finally:
        collector.close()
    played = collector.got['/panto/contact/force']
    assert len(played) == counts['/panto/contact/force'], (len(played), info.stdout)
    ref = _reference('operating', 3, 160.0, 0.4, 'linear')
    assert all(abs(msg.wrench.force.z - ref[stamp]) < 1e-9 * abs(ref[stamp]) for stamp, msg in played
               if stamp in ref) and len([s for s, _ in played if s in ref]) == len(played)
    # (model:=linear reaches damper_node: the linear damper differs from the default simplified one)


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM], ids=['SIGINT', 'SIGTERM'])
def test_sim_launch_realtime_stops_cleanly_on_a_signal(tmp_path, signum) -> None:
    """The issue's failure: stopping a realtime rclpy graph printed RCLError tracebacks and exit
    codes -2. SIGINT goes to the whole process group (a terminal's Ctrl-C: every node gets it
    and then launch's own), SIGTERM to ``ros2 launch`` only."""
    # a generous watchdog: this test is about the shutdown, not about timing on a loaded host
    launch = Proc(['ros2', 'launch', 'panto_ros', 'sim.launch.py', 'mode:=realtime', 'duration:=0.0',
                   'realtime_timeout:=2.0'], ros_env(), tmp_path, 'launch')
    try:
        assert launch.wait_for_output(r'sim_node running: .*realtime', 90), launch.output()
        time.sleep(1.5)                 # inside the 1 kHz loop
        if signum == signal.SIGINT:
            launch.signal(signal.SIGINT)
        else:
            launch.popen.send_signal(signal.SIGTERM)
        assert launch.wait(60) == 0, launch.output()
    finally:
        launch.kill()
    out = launch.output()
    assert_clean(out, 'ros2 launch sim.launch.py mode:=realtime')
    for node in ('catenary_node', 'damper_node', 'sim_node'):
        assert re.search(rf'\[INFO\] \[{node}-\d+\]: process has finished cleanly', out), out


def test_hil_launch_runs_realtime_with_the_relaxed_watchdogs_of_panto_launch(tmp_path) -> None:
    """``hil.launch.py`` with the emulated bench: sim_node in realtime mode (the packaged file
    used to win and ran lockstep), the launch arguments reach the bridge over config/bench.yaml's
    node-scoped block (read back with ``ros2 param get``; which values ``relax_watchdogs`` gives
    is test_launch_files.py's), and SIGINT ends it
    cleanly. Generous explicit watchdogs: this test is about the launch arguments and the
    shutdown, not about 1 kHz timing on a loaded host (there an emulated bench sharing one CPU
    with sim_node saw 52 ms cycle gaps and safe-stopped, and the bridge was gone)."""
    import yaml

    from panto_ros.launcher import BENCH_WATCHDOG_KEYS

    def params(node: str) -> dict:
        """All parameters of a running node (one ``ros2 param dump``: each ros2 CLI start costs
        a second of CPU beside the 1 kHz loops)."""
        res = subprocess.run(['ros2', 'param', 'dump', '--no-daemon', node], env=ros_env(),
                             capture_output=True, text=True, timeout=60)
        assert res.returncode == 0, res.stdout + res.stderr
        return yaml.safe_load(res.stdout)[node]['ros__parameters']

    def flat(tree: dict, prefix: str = '') -> dict:
        out = {}
        for key, value in tree.items():
            if isinstance(value, dict):
                out.update(flat(value, f'{prefix}{key}.'))
            else:
                out[f'{prefix}{key}'] = value
        return out

    launch = Proc(['ros2', 'launch', 'panto_ros', 'hil.launch.py', 'duration:=0.0', 'case:=1',
                   'watchdog_s:=1.0', 'realtime_timeout:=2.0'], ros_env(), tmp_path, 'launch')
    try:
        assert launch.wait_for_output(r'sim_node running: operating, case 1, realtime', 120), \
            launch.output()
        sim = flat(params('/sim_node'))
        assert sim['mode'] == 'realtime' and sim['realtime_timeout_s'] == 2.0    # over the relaxation
        bridge = flat(params('/damper_bridge_node'))
        # watchdog_s:=1.0 over config/bench.yaml's node-scoped values (10 ms, 0.5 s, ...)
        assert {k: bridge[k] for k in BENCH_WATCHDOG_KEYS} == dict.fromkeys(BENCH_WATCHDOG_KEYS, 1.0)
        launch.signal(signal.SIGINT)
        assert launch.wait(60) == 0, launch.output()
    finally:
        launch.kill()
    out = launch.output()
    assert_clean(out, 'ros2 launch hil.launch.py')
    for node in ('catenary_node', 'damper_bridge_node', 'sim_node'):
        assert re.search(rf'\[INFO\] \[{node}-\d+\]: process has finished cleanly', out), out


def _bag_stamps(bag) -> dict[str, list[int]]:
    """``{topic: [header stamp ns, ...]}`` of a bag, read with rosbag2_py (rosbag2's own reader,
    not the project's) and rclpy's deserializer."""
    import importlib

    import rosbag2_py
    from rclpy.serialization import deserialize_message
    reader = rosbag2_py.SequentialReader()
    reader.open(rosbag2_py.StorageOptions(uri=str(bag), storage_id='mcap'),
                rosbag2_py.ConverterOptions('', ''))
    types = {t.name: t.type for t in reader.get_all_topics_and_types()}
    classes = {}
    for name, ros_type in types.items():
        pkg, _, short = ros_type.split('/')
        classes[name] = getattr(importlib.import_module(f'{pkg}.msg'), short)
    out: dict[str, list[int]] = {name: [] for name in types}
    while reader.has_next():
        topic, raw, _t = reader.read_next()
        msg = deserialize_message(raw, classes[topic])
        stamp = msg.clock if topic == '/clock' else getattr(msg, 'header', None)
        stamp = stamp if topic == '/clock' else (stamp.stamp if stamp is not None else None)
        if stamp is not None:
            out[topic].append(stamp.sec * 1_000_000_000 + stamp.nanosec)
    return out


def _bag_info_counts(bag) -> dict[str, int]:
    info = subprocess.run(['ros2', 'bag', 'info', str(bag)], env=ros_env(), capture_output=True,
                          text=True, timeout=60)
    assert info.returncode == 0, info.stdout + info.stderr
    return {m.group(1): int(m.group(2)) for m in
            re.finditer(r'Topic: (\S+) \| Type: \S+ \| Count: (\d+)', info.stdout)}


#: The 1 kHz topics of the sim graph: one message per step each.
STEP_TOPICS = tuple(t for t in SIM_GRAPH_TOPICS if t != '/panto/sim/status')


def test_ros2_bag_record_beside_a_lockstep_graph_on_a_loaded_host_keeps_every_step(tmp_path) -> None:
    """``ros2 bag record`` as the graph's recorder (one regex, the packaged KEEP_ALL QoS file) and
    two CPU-burning processes on this test's CPUs while a 2 s lockstep graph runs: sim_node waited
    for the recorder (wait_for_subscribers:=1), and the bag holds every step of every 1 kHz topic
    -- each stamp of the embedded runner's time grid, counted by ``ros2 bag info`` and read back
    with rosbag2_py.

    Not asserted: a *stalled* ``ros2 bag record``. It publishes no status, so sim_node has no
    back-pressure from it, and its writers are KEEP_LAST 10: with the recorder SIGSTOPped for
    0.5 s inside the run, CI lost 2 of 2000 steps (stamps 550-552 ms, once in five runs: what the
    stopped reader's socket could not hold was overwritten in the writer's history). The
    project's own recorder has that back-pressure (test_faults_recorder.py)."""
    from panto_ros.ros_launch import BAG_QOS_FILE, BAG_TOPIC_REGEX
    import sys
    bag = tmp_path / 'bag'
    duration = 2.0
    rec = Proc(['ros2', 'bag', 'record', '-s', 'mcap', '-o', str(bag), '--regex', BAG_TOPIC_REGEX,
                '--qos-profile-overrides-path', str(share_dir() / BAG_QOS_FILE)],
               ros_env(), tmp_path, 'record')
    burners = [Proc([sys.executable, '-c', 'while True: pass'], ros_env(), tmp_path, f'burn{i}')
               for i in range(2)]
    assert rec.wait_for_output(r'Listening for topics', 60), rec.output()
    procs = [Proc(ros2_run('catenary_node'), ros_env(), tmp_path, 'catenary'),
             Proc(ros2_run('damper_node'), ros_env(), tmp_path, 'damper'),
             Proc(ros2_run('sim_node', '-p', f'duration:={duration}', '-p', 'wait_for_subscribers:=1'),
                  ros_env(), tmp_path, 'sim')]
    assert procs[2].wait_for_output(r'sim_node running', 120), procs[2].output()
    assert procs[2].wait(240) == 0, procs[2].output()
    for p in burners:
        p.kill()
    for p in procs[:2] + [rec]:
        p.signal(signal.SIGINT)
    for p in procs + [rec]:
        assert p.wait(60) == 0, p.output()
        assert_clean(p.output(), p.name)
    ref = sorted(_reference('operating', 2, None, duration))
    counts = _bag_info_counts(bag)
    stamps = _bag_stamps(bag)
    for topic in STEP_TOPICS:
        assert counts.get(topic) == len(ref), (topic, counts)
        assert sorted(stamps[topic]) == ref, f'{topic}: {len(stamps[topic])} of {len(ref)} steps'
    assert counts.get('/panto/sim/status', 0) > 0, counts


def test_view_true_on_the_sim_launch_serves_the_live_topics(tmp_path) -> None:
    """``sim.launch.py view:=true``: the launch starts ``panto view`` (on the rclpy backend here);
    a Foxglove-protocol client (test_view.py's, written from the spec) gets the channels and
    contact-force frames that decode to the embedded runner's values at their stamps; the page
    is served; the viewer ends cleanly with the launch."""
    import urllib.request

    from test_view import FoxgloveClient, store_from_schema
    duration = 2.0
    launch = Proc(['ros2', 'launch', 'panto_ros', 'sim.launch.py', 'view:=true', 'view_port:=0',
                   f'duration:={duration}'], ros_env(), tmp_path, 'launch')
    client = None
    try:
        found = launch.wait_for_output(r'panto view: page http://127\.0\.0\.1:(\d+)/', 120)
        assert found, launch.output()
        port = int(found.group(1))
        client = FoxgloveClient(f'ws://127.0.0.1:{port}')
        client.start()
        with urllib.request.urlopen(f'http://127.0.0.1:{port}/', timeout=10) as page:
            assert page.status == 200 and b'<html' in page.read().lower()
        assert launch.wait(240) == 0, launch.output()
    finally:
        if client is not None:
            client.close()
        launch.kill()
    out = launch.output()
    assert_clean(out, 'ros2 launch sim.launch.py view:=true')
    assert re.search(r'\[INFO\] \[panto_view-\d+\]: process has finished cleanly', out), out
    by_topic = {c['topic']: c for c in client.channels.values()}
    cf = by_topic['/panto/contact/force']
    assert cf['schemaName'] == 'geometry_msgs/msg/WrenchStamped' and cf['encoding'] == 'cdr'
    store = store_from_schema(cf['schemaName'], cf['schema'])
    frames = [store.deserialize_cdr(payload, cf['schemaName']) for topic, _, payload in client.frames
              if topic == '/panto/contact/force']
    assert len(frames) >= 5, f'{len(frames)} contact-force frames'
    ref = _reference('operating', 2, None, duration)
    for msg in frames:
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        assert abs(msg.wrench.force.z - ref[stamp]) <= 1e-9 * abs(ref[stamp]), stamp
