"""The node graph over Cyclone DDS on loopback: lockstep equals the embedded runner, faults."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

pytest.importorskip('cyclonedds')
rosbags = pytest.importorskip('rosbags')

from rosbags.rosbag2 import Reader  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

from panto_ros.model.params import load_params  # noqa: E402
from panto_ros.sim.runner import run  # noqa: E402
from panto_ros.sim.scenarios import build  # noqa: E402

pytestmark = pytest.mark.dds
ENV = dict(os.environ, PANTO_BACKEND='dds', PYTHONUNBUFFERED='1')


def _stamp(msg):
    return msg.header.stamp.sec * 10 ** 9 + msg.header.stamp.nanosec


def _read_bag(path):
    ts = get_typestore(Stores.ROS2_JAZZY)
    out = {}
    with Reader(path) as reader:
        for conn, t_log, raw in reader.messages():
            out.setdefault(conn.topic, []).append((t_log, ts.deserialize_cdr(raw, conn.msgtype)))
    return out


@pytest.fixture(scope='module')
def lockstep_bag(tmp_path_factory):
    out = tmp_path_factory.mktemp('launch') / 'run'
    res = subprocess.run([sys.executable, '-m', 'panto_ros.cli', 'launch', 'sim', '--duration', '5',
                          '--out', str(out), '--case', '2'], env=ENV, capture_output=True, text=True,
                         timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    return out / 'bag'


def test_lockstep_contact_force_equals_embedded_runner(lockstep_bag):
    msgs = _read_bag(lockstep_bag)
    F = {_stamp(m): m.wrench.force.z for _, m in msgs['/panto/contact/force']}
    ref = run(build('operating', load_params(case=2), duration=5.0))
    stamps = np.rint(ref['t'] * 1e9).astype(np.int64)
    assert len(F) == len(stamps)
    got = np.array([F[int(s)] for s in stamps])
    assert np.max(np.abs(got - ref['F_c']) / np.abs(ref['F_c'])) < 1e-9


def test_every_message_decodes_with_the_jazzy_typestore(lockstep_bag):
    msgs = _read_bag(lockstep_bag)
    for topic in ('/clock', '/panto/damper/kinematics', '/panto/damper/force', '/panto/catenary/stiffness',
                  '/panto/framework/state', '/panto/head/state', '/panto/contact/force', '/panto/sim/status'):
        assert msgs.get(topic), topic
    assert len(msgs['/panto/framework/state']) == 5000


def test_bag_opens_with_the_independent_mcap_reader(lockstep_bag):
    mcap_reader = pytest.importorskip('mcap.reader')
    decoder = pytest.importorskip('mcap_ros2.decoder')
    files = [f for f in os.listdir(lockstep_bag) if f.endswith('.mcap')]
    assert files
    n = 0
    with open(lockstep_bag / files[0], 'rb') as fh:
        reader = mcap_reader.make_reader(fh, decoder_factories=[decoder.DecoderFactory()])
        for _schema, channel, _message, decoded in reader.iter_decoded_messages(topics=['/panto/contact/force']):
            assert decoded.wrench.force.z > 0
            n += 1
    assert n == 5000


def _start(module, *params, log=None):
    argv = [sys.executable, '-m', module, '--ros-args']
    for p in params:
        argv += ['-p', p]
    out = open(log, 'w') if log else subprocess.DEVNULL
    return subprocess.Popen(argv, env=ENV, stdout=out, stderr=subprocess.STDOUT, text=True)


def _wait_for_text(path, text, timeout):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if path.exists() and text in path.read_text():
            return True
        time.sleep(0.05)
    return False


def _kill_damper_mid_run(tmp_path, *sim_params, run_s, after_s):
    """Recorder, catenary, damper and sim_node as processes; kill -9 the damper after ``run_s``.

    Returns the wall time of the kill [ns] and the bag's messages; asserts that sim_node stays up
    in its safe state and that the recorder closed its bag cleanly.
    """
    bag = tmp_path / 'bag'
    ready = tmp_path / 'ready'
    rec = _start('panto_ros.nodes.recorder_node', f'bag_path:={bag}', f'ready_file:={ready}')
    procs = [rec]
    try:
        t0 = time.monotonic()
        while not ready.exists():
            assert time.monotonic() - t0 < 60 and rec.poll() is None, 'recorder did not start'
            time.sleep(0.05)
        procs.append(_start('panto_ros.nodes.catenary_node'))
        damper = _start('panto_ros.nodes.damper_node')
        procs.append(damper)
        sim_log = tmp_path / 'sim.log'
        sim = _start('panto_ros.nodes.sim_node', 'duration:=600.0', 'wait_for_subscribers:=1',
                     *sim_params, log=sim_log)
        procs.append(sim)
        assert _wait_for_text(sim_log, 'sim_node running', 60), sim_log.read_text()
        time.sleep(run_s)
        assert sim.poll() is None, sim_log.read_text()
        t_kill = time.time_ns()
        damper.kill()
        damper.wait()
        time.sleep(after_s)
        assert sim.poll() is None, 'sim_node stays up in its safe state'
    finally:
        for p in reversed(procs):
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for p in procs:
            try:
                p.wait(20)
            except subprocess.TimeoutExpired:
                p.kill()
    assert rec.returncode == 0
    return t_kill, _read_bag(bag)


def _first_error(msgs):
    errors = [(t, m.status[0]) for t, m in msgs['/panto/sim/status'] if m.status[0].level == 2]
    assert errors, 'no ERROR status recorded'
    return errors[0]


def _assert_every_step_recorded(msgs, at_least):
    stamps = sorted(_stamp(m) for _, m in msgs['/panto/contact/force'])
    assert stamps[0] == 0 and len(stamps) > at_least
    assert np.all(np.diff(stamps) == 1_000_000), 'a step is missing from the bag'


def test_killing_damper_node_triggers_the_safe_state_and_keeps_the_bag(tmp_path):
    """Stated detection time: lockstep_timeout_s (here 0.5 s) + one spin of slack."""
    t_kill, msgs = _kill_damper_mid_run(tmp_path, 'lockstep_timeout_s:=0.5', run_s=3.0, after_s=2.0)
    t_err, status = _first_error(msgs)
    assert 'SAFE' in status.message or 'no damper force' in status.message
    assert (t_err - t_kill) * 1e-9 < 0.5 + 0.5
    _assert_every_step_recorded(msgs, 100)


def test_killing_damper_node_in_realtime_mode_triggers_the_safe_state_within_the_watchdog(tmp_path):
    """Stated detection time: realtime_timeout_s (here 0.1 s) + 0.2 s of slack for this host.

    The watchdog runs in the loop thread, which also publishes the status: the ERROR status, the
    hold command (frozen stroke, zero velocity) and every step up to the fault must be in the bag.
    """
    t_kill, msgs = _kill_damper_mid_run(tmp_path, 'mode:=realtime', 'realtime_timeout_s:=0.1',
                                        run_s=2.0, after_s=1.5)
    t_err, status = _first_error(msgs)
    assert 'stale' in status.message
    assert (t_err - t_kill) * 1e-9 < 0.1 + 0.2
    _assert_every_step_recorded(msgs, 1000)
    holds = [m for t, m in msgs['/panto/damper/kinematics'] if t > t_err]
    assert holds and all(v == 0.0 for m in holds for v in m.velocity)


def test_node_with_a_bad_parameter_file_exits_naming_the_parameter(tmp_path):
    f = tmp_path / 'bad.yaml'
    f.write_text('sim_node:\n  ros__parameters:\n    mode: fastest\n')
    res = subprocess.run([sys.executable, '-m', 'panto_ros.nodes.sim_node', '--ros-args', '--params-file', str(f)],
                         env=ENV, capture_output=True, text=True, timeout=60)
    assert res.returncode == 2
    assert 'mode' in res.stderr and 'fastest' in res.stderr
    f.write_text('sim_node:\n  ros__parameters:\n    ratehz: 1000.0\n')
    res = subprocess.run([sys.executable, '-m', 'panto_ros.nodes.sim_node', '--ros-args', '--params-file', str(f)],
                         env=ENV, capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and 'ratehz' in res.stderr
    # a value out of range fails at start, before the node waits for its peers
    res = subprocess.run([sys.executable, '-m', 'panto_ros.nodes.sim_node', '--ros-args', '-p', 'spin_s:=0.002'],
                         env=ENV, capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and 'spin_s' in res.stderr and '0.002' in res.stderr


def test_realtime_mode_runs_and_reports_timing(tmp_path):
    log = tmp_path / 'timing.json'
    procs = [_start('panto_ros.nodes.catenary_node'), _start('panto_ros.nodes.damper_node')]
    try:
        sim = subprocess.run([sys.executable, '-m', 'panto_ros.nodes.sim_node', '--ros-args', '-p', 'mode:=realtime',
                              '-p', 'duration:=2.0', '-p', f'timing_log:={log}', '-p', 'realtime_timeout_s:=1.0'],
                             env=ENV, capture_output=True, text=True, timeout=120)
    finally:
        for p in procs:
            p.send_signal(signal.SIGINT)
            p.wait(20)
    assert sim.returncode == 0, sim.stdout + sim.stderr
    import json
    data = json.loads(log.read_text())
    assert data['summary']['ticks'] >= 1900
    # sanity only: the figures that matter are measured by benchmarks/loop_timing.py
    assert 0.9e-3 < data['summary']['period_mean'] < 2e-3
    assert len(data['rtt']) > 1000


def test_realtime_run_publishes_status_at_10_hz_and_timing_at_1_hz_into_the_bag(tmp_path):
    """Both diagnostics come from the loop thread in realtime mode: they must still arrive."""
    out = tmp_path / 'rt'
    res = subprocess.run([sys.executable, '-m', 'panto_ros.cli', 'launch', 'sim', '--duration', '3',
                          '--mode', 'realtime', '--realtime-timeout', '0.5', '--out', str(out)],
                         env=ENV, capture_output=True,
                         text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    msgs = _read_bag(out / 'bag')
    status = [m.status[0] for _, m in msgs['/panto/sim/status']]
    running = [s for s in status if {kv.key: kv.value for kv in s.values}['state'] == 'RUNNING']
    assert 20 <= len(running) <= 40                      # 10 Hz over a 3 s run
    timing = [{kv.key: kv.value for kv in m.status[0].values} for _, m in msgs['/panto/sim/timing']]
    assert 2 <= len(timing) <= 5                          # 1 Hz, plus the final summary
    last = timing[-1]
    # sanity only (a normal-priority graph on a loaded host runs late): the figures that matter
    # are measured by benchmarks/loop_timing.py
    assert 0.9e-3 < float(last['period_mean']) < 2e-3 and int(last['ticks']) >= 2900
    assert 0.0 < float(last['rtt_p50']) < 0.05

