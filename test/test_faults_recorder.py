"""Recorder faults injected for real: kill -9 mid-run, bags that start late, have gaps or lack
topics, a recorder stalled on a loaded host.

Truth: what this process published (step index -> stamp and value), read back with ``mcap``'s
indexed reader and rosbags' ``Reader`` (independent of the recorder's writer and of
:mod:`panto_ros.analysis.bagtools`); the reader checks use bags written here with rosbags.
"""
from __future__ import annotations

import math
import os
import signal
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

import _dds_helpers as helpers

LOOPBACK_URI = helpers.require_loopback()

from mcap.reader import make_reader  # noqa: E402
from rosbags.rosbag2 import Reader  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

from panto_ros import cli  # noqa: E402
from panto_ros.analysis import bagtools  # noqa: E402
from panto_ros.errors import DataError, RecordingError  # noqa: E402
from panto_ros.middleware import create_node, set_stamp, topics  # noqa: E402

STORE = get_typestore(Stores.ROS2_JAZZY)
STEP_TOPICS = (topics.DAMPER_KINEMATICS, topics.DAMPER_FORCE, topics.CONTACT_FORCE,
               topics.HEAD_STATE, topics.CLOCK)


def _stamps_by_topic(bag: Path) -> dict[str, list[tuple[int, object]]]:
    """(stamp ns, message) per topic, read with rosbags' indexed Reader."""
    out: dict[str, list[tuple[int, object]]] = {}
    with Reader(bag) as reader:
        for conn, _log, raw in reader.messages():
            msg = STORE.deserialize_cdr(raw, conn.msgtype)
            stamp = msg.clock if conn.topic == '/clock' else getattr(msg, 'header', None)
            if stamp is None:
                continue
            stamp = stamp if conn.topic == '/clock' else stamp.stamp
            out.setdefault(conn.topic, []).append((stamp.sec * 10**9 + stamp.nanosec, msg))
    return out


# -- kill -9 mid-run ---------------------------------------------------------------------------
def test_kill_9_mid_run_then_recover_keeps_every_step_but_the_last_second(tmp_path: Path) -> None:
    bag, ready = tmp_path / 'bag', tmp_path / 'ready'
    recorder = helpers.start_python(['-m', 'panto_ros.nodes.recorder_node', '--ros-args',
                                     '-p', f'bag_path:={bag}', '-p', f'ready_file:={ready}'])
    node = create_node('test_kill_publisher', args=[], install_signal_handlers=False)
    sent_wall: list[float] = []
    try:
        assert helpers.wait_until(ready.exists, 15.0), helpers.stop(recorder)
        pubs = {s.name: node.create_publisher(s.type, s.name, qos=s.qos) for s in STEP_TOPICS}
        for pub in pubs.values():
            assert node.wait_for_subscribers(pub, 1, timeout_s=10.0, settle_s=0.0)
        node.wait_for(lambda: False, 0.3)
        Kin, Force = node.msg_type(topics.DAMPER_KINEMATICS.type), node.msg_type(topics.DAMPER_FORCE.type)
        Clock = node.msg_type(topics.CLOCK.type)
        t0 = time.monotonic()
        kill_at, stop_at, killed_wall = 1.6, 1.9, math.nan
        k = 0
        while True:
            now = time.monotonic() - t0
            if now >= stop_at:
                break
            if math.isnan(killed_wall) and now >= kill_at:
                recorder.send_signal(signal.SIGKILL)   # the fault: no chance to close the bag
                killed_wall = now
            while k < int(now * 1000.0) + 1:           # publish every step due (1 kHz)
                k += 1
                stamp = k * 1_000_000
                for spec in (topics.DAMPER_KINEMATICS, topics.HEAD_STATE):
                    m = Kin()
                    m.name, m.position, m.velocity = ['x'], [k * 1e-6], [0.0]
                    set_stamp(m.header.stamp, stamp)
                    pubs[spec.name].publish(m)
                for spec in (topics.DAMPER_FORCE, topics.CONTACT_FORCE):
                    f = Force()
                    set_stamp(f.header.stamp, stamp)
                    f.wrench.force.z = float(k)
                    pubs[spec.name].publish(f)
                c = Clock()
                set_stamp(c.clock, stamp)
                pubs[topics.CLOCK.name].publish(c)
                sent_wall.append(time.monotonic() - t0)
            time.sleep(0.0005)
        recorder.wait(10.0)
    finally:
        node.shutdown()
        helpers.stop(recorder)
    assert recorder.returncode == -signal.SIGKILL
    assert not (bag / 'metadata.yaml').exists()
    # the damage as the indexed readers see it, and as panto bag check reports it (exit 1)
    with pytest.raises(Exception):
        with Reader(bag):
            pass
    report = bagtools.check_bag(bag, expected=[s.name for s in STEP_TOPICS])
    assert not report.indexed and not report.complete
    assert cli.main(['bag', 'check', str(bag)]) == 1
    # recover (in place; the damaged file is kept)
    assert cli.main(['bag', 'recover', str(bag)]) == 0
    assert (bag / 'metadata.yaml').is_file()
    assert [p.name for p in bag.glob('*.mcap.damaged')] == ['bag.mcap.damaged']
    files = list(bag.glob('*.mcap'))
    assert len(files) == 1
    with files[0].open('rb') as fh:                    # mcap's indexed reader
        reader = make_reader(fh)
        summary = reader.get_summary()
        assert summary is not None and summary.statistics.message_count > 0
        n_mcap = sum(1 for _ in reader.iter_messages())
    assert n_mcap == summary.statistics.message_count
    got = _stamps_by_topic(bag)                        # rosbags' indexed reader
    for spec in STEP_TOPICS:
        stamps = [s for s, _ in got[spec.name]]
        # data kept: steps 1..n without a hole, values as published
        assert stamps == [i * 1_000_000 for i in range(1, len(stamps) + 1)], spec.name
        if spec in (topics.DAMPER_FORCE, topics.CONTACT_FORCE):
            assert [m.wrench.force.z for _, m in got[spec.name]] == \
                [float(i) for i in range(1, len(stamps) + 1)]
        lost_s = killed_wall - sent_wall[len(stamps) - 1]
        assert lost_s <= 1.0, f'{spec.name}: lost {lost_s:.3f} s before the kill'
    assert bagtools.check_bag(bag).indexed
    assert cli.main(['bag', 'check', str(bag)]) in (0, 1)  # indexed; the cut topics may differ
    with pytest.raises(RecordingError, match='nothing to recover'):
        bagtools.recover_bag(bag)


def test_bag_check_refuses_what_is_not_a_bag(tmp_path: Path) -> None:
    with pytest.raises(DataError, match='no .mcap file'):
        bagtools.check_bag(tmp_path)
    assert cli.main(['bag', 'check', str(tmp_path / 'nope')]) == 2


# -- loaded host, stalling recorder: lockstep back-pressure keeps every step -----------------
def _start_node(module: str, *params: str, log: Path) -> subprocess.Popen:
    argv = ['-m', module, '--ros-args']
    for p in params:
        argv += ['-p', p]
    return subprocess.Popen([os.sys.executable, *argv], env=helpers.child_env(),
                            stdout=log.open('w'), stderr=subprocess.STDOUT, text=True)


def _read(path: Path) -> str:
    try:
        return path.read_text(encoding='utf-8', errors='replace')
    except OSError:
        return ''


def _graph_with_stalling_recorder(tmp_path: Path, *sim_params: str, busy_loops: int = 0) -> int:
    """recorder (reader depth 50, writing blocked 0.5 s at every flush), catenary, damper and
    sim_node as processes, with ``busy_loops`` busy-looping processes during the run; returns the
    recorder's exit code after SIGINT.  Logs in tmp_path/{rec,cat,damper,sim}.log."""
    bag, ready = tmp_path / 'bag', tmp_path / 'ready'
    busy: list[subprocess.Popen] = []
    procs: list[subprocess.Popen] = []
    try:
        rec = _start_node('panto_ros.nodes.recorder_node', f'bag_path:={bag}',
                          f'ready_file:={ready}', 'fault_slow_disk_s:=0.5', 'queue_depth:=50',
                          log=tmp_path / 'rec.log')
        procs.append(rec)
        assert helpers.wait_until(ready.exists, 60.0), _read(tmp_path / 'rec.log')
        procs.append(_start_node('panto_ros.nodes.catenary_node', log=tmp_path / 'cat.log'))
        procs.append(_start_node('panto_ros.nodes.damper_node', log=tmp_path / 'damper.log'))
        busy += [subprocess.Popen([os.sys.executable, '-c', 'while True: pass'])
                 for _ in range(busy_loops)]
        sim = _start_node('panto_ros.nodes.sim_node', 'wait_for_subscribers:=1', *sim_params,
                          log=tmp_path / 'sim.log')
        assert sim.wait(240) == 0, _read(tmp_path / 'sim.log')
        time.sleep(0.5)
    finally:
        for b in busy:
            b.kill()
            b.wait()
        for p in reversed(procs):
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        for p in procs:
            try:
                p.wait(30)
            except subprocess.TimeoutExpired:
                p.kill()
    return rec.returncode


@pytest.mark.slow
def test_loaded_host_and_stalling_recorder_lose_no_lockstep_step(tmp_path: Path) -> None:
    """Both cores busy, the recorder's reader queues 50 deep and its writing thread blocked
    0.5 s at every flush (a stalling disk; its DDS threads keep acknowledging, so the queues
    fill at the graph's pace: 100-500 steps per stall).  Lockstep waits for the recorder, so
    the bag holds every step and the recorder and sim_node report nothing lost.  (Without the
    back-pressure this run kept 361 of 500 steps: checked by hand with
    RecorderLink.wait_caught_up disabled.)"""
    bag = tmp_path / 'bag'
    assert _graph_with_stalling_recorder(tmp_path, 'duration:=0.5', busy_loops=2) == 0, \
        _read(tmp_path / 'rec.log')
    got = _stamps_by_topic(bag)
    n = 500
    for spec in (topics.CONTACT_FORCE, topics.HEAD_STATE, topics.DAMPER_FORCE,
                 topics.CATENARY_STIFFNESS):
        stamps = sorted({s for s, _ in got[spec.name]})
        assert len(stamps) == n and stamps[-1] - stamps[0] == (n - 1) * 1_000_000, spec.name
    report = bagtools.check_bag(bag, expected=[s.name for s in STEP_TOPICS])
    assert report.missing_steps == 0 and not report.missing_topics, report.warnings()
    assert report.custom_data.get('panto_ros.lost_steps') == '0'
    assert 'recorder lost 0 step(s)' in _read(tmp_path / 'sim.log')
    assert 'lost 0 step(s)' in _read(tmp_path / 'rec.log')


@pytest.mark.slow
def test_realtime_losses_are_counted_and_reported(tmp_path: Path) -> None:
    """Realtime does not wait for the recorder: with the same stalling recorder steps are lost,
    and the count the recorder reports (log, metadata.yaml) equals the steps missing from the
    bag as read by rosbags; sim_node's status and last log line carry it too."""
    bag = tmp_path / 'bag'
    assert _graph_with_stalling_recorder(tmp_path, 'duration:=1.5', 'mode:=realtime',
                                         'realtime_timeout_s:=0.5') == 0, \
        _read(tmp_path / 'rec.log')
    got = _stamps_by_topic(bag)
    stamps = sorted({s for s, _ in got[topics.CONTACT_FORCE.name]})
    truth = (stamps[-1] - stamps[0]) // 1_000_000 + 1 - len(stamps)   # holes inside the span
    assert truth > 0, 'the stalling recorder should have lost steps'
    report = bagtools.check_bag(bag)
    assert report.topics[topics.CONTACT_FORCE.name]['missing_steps'] == truth
    assert report.custom_data[f'panto_ros.lost:{topics.CONTACT_FORCE.name}'] == str(truth)
    assert f'{topics.CONTACT_FORCE.name}: {truth}' in _read(tmp_path / 'rec.log')
    statuses = [m for _, m in got[topics.SIM_STATUS.name]]
    reported = [int(kv.value) for m in statuses for kv in m.status[0].values
                if kv.key == 'recorder_lost_steps']
    assert reported and max(reported) > 0
    assert 'recorder lost' in _read(tmp_path / 'sim.log')
    # what panto launch's summary warns of, read back from the bag's metadata
    from panto_ros.launcher import recorded_losses
    lost = recorded_losses(str(bag))
    assert lost['topics'][topics.CONTACT_FORCE.name] == truth
    assert lost['steps'] == sum(lost['topics'].values()) >= truth


# -- bags that start late, have gaps or lack topics: read with their true sim-time stamps ------
def _panto_bag(path: Path, head_steps, force_steps, h: float = 1e-3) -> Path:
    """A bag of /panto/head/state and /panto/contact/force at the given step indices (sim time
    k * h); y_h(t) = 1.7 + 0.01 sin(2 pi t), F_c(t) = 70 + 10 cos(2 pi t)."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    JS, WS = STORE.types['sensor_msgs/msg/JointState'], STORE.types['geometry_msgs/msg/WrenchStamped']
    H, Time = STORE.types['std_msgs/msg/Header'], STORE.types['builtin_interfaces/msg/Time']
    W, V3 = STORE.types['geometry_msgs/msg/Wrench'], STORE.types['geometry_msgs/msg/Vector3']

    def hdr(k):
        ns = int(round(k * h * 1e9))
        return H(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id='')

    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        ch = w.add_connection(topics.HEAD_STATE.name, JS.__msgtype__, typestore=STORE)
        cf = w.add_connection(topics.CONTACT_FORCE.name, WS.__msgtype__, typestore=STORE)
        for k in sorted(set(head_steps) | set(force_steps)):
            t = k * h
            if k in head_steps:
                y = 1.7 + 0.01 * math.sin(2 * math.pi * t)
                m = JS(header=hdr(k), name=['y_h'], position=np.array([y]),
                       velocity=np.array([0.0]), effort=np.array([0.0]))
                w.write(ch, 10**9 + k, STORE.serialize_cdr(m, JS.__msgtype__))
            if k in force_steps:
                F = 70.0 + 10.0 * math.cos(2 * math.pi * t)
                f = WS(header=hdr(k), wrench=W(force=V3(x=0.0, y=0.0, z=F),
                                                torque=V3(x=0.0, y=0.0, z=0.0)))
                w.write(cf, 10**9 + k, STORE.serialize_cdr(f, WS.__msgtype__))
    return path


def test_late_bag_keeps_its_sim_time_and_says_what_is_missing(tmp_path: Path, caplog) -> None:
    from panto_ros.analysis.recording import read_pantograph_runs
    steps = set(range(0, 3000))
    late_force = set(range(40, 3000))                     # a recorder that joined 40 ms late
    bag = _panto_bag(tmp_path / 'late', steps, late_force)
    with caplog.at_level('WARNING'):
        run = read_pantograph_runs(bag, scenario='operating', speed_kmh=200.0)[0]
    # true sim time: the first sample is t = 0.040 s, not 0; values aligned to their stamps
    assert run['t'][0] == pytest.approx(0.040, abs=1e-12) and run['t'].size == 2960
    np.testing.assert_allclose(run['contact_force'], 70.0 + 10.0 * np.cos(2 * np.pi * run['t']),
                               atol=1e-9)
    np.testing.assert_allclose(run['collector_height'],
                               1.7 + 0.01 * np.sin(2 * np.pi * run['t']), atol=1e-12)
    assert any('contact force starts at t = 0.04 s' in n for n in run['notes']), run['notes']
    assert any('common 0.04-2.999 s' in n for n in run['notes']), run['notes']
    assert 'contact force starts at t = 0.04 s' in caplog.text      # what panto diagnose prints
    report = bagtools.check_bag(bag)
    assert report.late_topics == {topics.CONTACT_FORCE.name: pytest.approx(0.040, abs=1e-9)}
    # a bag that starts late as a whole is not shifted to t = 0 either
    whole = _panto_bag(tmp_path / 'whole', set(range(250, 3000)), set(range(250, 3000)))
    run = read_pantograph_runs(whole, scenario='operating', speed_kmh=200.0)[0]
    assert run['t'][0] == pytest.approx(0.250, abs=1e-12)
    assert any('starts at t = 0.25 s' in n for n in run['notes'])


def _run_bag(path: Path, res, first_ns: int = 0) -> Path:
    """A bag of an embedded run's /panto/head/state and /panto/contact/force (sim-time stamps,
    as sim_node publishes them), without the samples stamped before ``first_ns``."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    JS, WS = STORE.types['sensor_msgs/msg/JointState'], STORE.types['geometry_msgs/msg/WrenchStamped']
    H, Time = STORE.types['std_msgs/msg/Header'], STORE.types['builtin_interfaces/msg/Time']
    W, V3 = STORE.types['geometry_msgs/msg/Wrench'], STORE.types['geometry_msgs/msg/Vector3']
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        ch = w.add_connection(topics.HEAD_STATE.name, JS.__msgtype__, typestore=STORE)
        cf = w.add_connection(topics.CONTACT_FORCE.name, WS.__msgtype__, typestore=STORE)
        for t, F, y in zip(res['t'], res['F_c'], res['y_h']):
            ns = int(round(t * 1e9))
            if ns < first_ns:
                continue
            hdr = H(stamp=Time(sec=ns // 10**9, nanosec=ns % 10**9), frame_id='')
            w.write(ch, 10**9 + ns, STORE.serialize_cdr(JS(
                header=hdr, name=['y_h'], position=np.array([y]), velocity=np.array([0.0]),
                effort=np.array([0.0])), JS.__msgtype__))
            w.write(cf, 10**9 + ns, STORE.serialize_cdr(WS(
                header=hdr, wrench=W(force=V3(x=0.0, y=0.0, z=F), torque=V3(x=0.0, y=0.0, z=0.0))),
                WS.__msgtype__))
    return path


def test_panto_diagnose_on_a_bag_whose_first_40_ms_are_cut_matches_the_uncut_run(
        tmp_path: Path, caplog) -> None:
    """The issue's failure: a ``ros2 bag record`` that joined 40 ms late gave NRMSE 0.74 against
    the simulation (0.00 for the uncut bag of the same run), without a word. Truth: the uncut bag
    of the same embedded run -- the cut one is read on the same sim-time stamps with the same
    values, the nominal model replays it as exactly, and ``panto diagnose`` names the late start
    on its console, in diagnosis.json and in report.md. The shift the old reader made (first
    sample = t 0) is shown to be what the NRMSE catches."""
    import json

    from panto_ros.analysis import diagnose_pantograph as dp
    from panto_ros.analysis.recording import read_pantograph_runs
    from panto_ros.model.params import load_params
    from panto_ros.sim.runner import run
    from panto_ros.sim.scenarios import build
    res = run(build('operating', load_params(), duration=1.2))
    full, cut = (read_pantograph_runs(_run_bag(tmp_path / name, res, first), scenario='operating',
                                      speed_kmh=200.0)[0]
                 for name, first in (('full', 0), ('cut', 40_000_000)))
    assert cut['t'][0] == pytest.approx(0.040, abs=1e-12) and full['t'][0] == 0.0
    np.testing.assert_array_equal(cut['t'], full['t'][40:])
    for ch in ('contact_force', 'collector_height'):
        np.testing.assert_array_equal(cut[ch], full[ch][40:])
    assert any('starts at t = 0.04 s' in n for n in cut['notes']) and not full['notes']
    params = load_params()

    def nominal_nrmse(r) -> float:
        runs = dp.validate_runs([r])
        return dp._fit_model(dp.Replay(runs, params), dp._make_data(runs, 0), 'nominal', [], {},
                             {}).nrmse_held
    assert nominal_nrmse(full) < 1e-9 and nominal_nrmse(cut) < 1e-9
    shifted = dict(cut, t=cut['t'] - cut['t'][0])          # what the reader used to do
    assert nominal_nrmse(shifted) > 0.05
    out = tmp_path / 'diag'
    caplog.clear()
    with caplog.at_level('WARNING'):                # the console's WARNING lines
        code = cli.main(['diagnose', str(tmp_path / 'cut'), '--level', 'pantograph', '--scenario',
                         'operating', '--speed', '200', '--out', str(out), '--no-figures',
                         '--no-progress'])
    assert code == 0
    assert 'contact force starts at t = 0.04 s' in caplog.text
    diag = json.loads((out / 'diagnosis.json').read_text())
    assert diag['nrmse_nominal'] < 1e-9
    assert any('starts at t = 0.04 s' in n for n in diag['runs'][0]['notes'])
    assert 'contact force starts at t = 0.04 s' in (out / 'report.md').read_text()


def test_gaps_and_missing_topics_are_named(tmp_path: Path, caplog) -> None:
    from panto_ros.analysis.diagnose_pantograph import validate_runs
    from panto_ros.analysis.recording import read_pantograph_runs
    holes = set(range(1000, 1030))                         # 30 steps lost inside the run
    steps = set(range(0, 3000)) - holes
    run = read_pantograph_runs(_panto_bag(tmp_path / 'gaps', steps, steps), scenario='raising')[0]
    assert any('collector height has 1 gap(s), 30 sample(s) missing' in n for n in run['notes']), \
        run['notes']
    report = bagtools.check_bag(tmp_path / 'gaps')
    assert report.topics[topics.HEAD_STATE.name]['missing_steps'] == 30
    assert report.topics[topics.HEAD_STATE.name]['largest_gap_s'] == pytest.approx(0.031)
    with pytest.raises(DataError, match=r'sampling gap of 0\.031 s at t = 0\.999'):
        validate_runs([run])                               # panto diagnose refuses, naming it
    with caplog.at_level('WARNING'):
        only_head = read_pantograph_runs(_panto_bag(tmp_path / 'nohead', set(range(3000)), set()),
                                         scenario='raising')[0]
    assert only_head['contact_force'] is None
    assert f'topic {topics.CONTACT_FORCE.name} has no message' in caplog.text
    report = bagtools.check_bag(tmp_path / 'nohead', expected=[topics.CONTACT_FORCE.name])
    assert report.missing_topics == [topics.CONTACT_FORCE.name] and not report.complete


def test_folder_without_runs_yaml_says_what_is_missing(tmp_path: Path) -> None:
    from panto_ros.analysis.recording import read_pantograph_runs
    (tmp_path / 'a.csv').write_text('t,contact_force\n0,70\n')
    with pytest.raises(DataError, match=r'no runs\.yaml in this folder .*found a\.csv.*'
                                         r'kind: panto_ros/pantograph_runs'):
        read_pantograph_runs(tmp_path)
    with pytest.raises(DataError, match='needs its scenario: --scenario'):
        read_pantograph_runs(tmp_path / 'a.csv')
