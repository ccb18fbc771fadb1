"""Recorder faults injected for real: kill -9 mid-run, bags that start late, have gaps or lack
topics, a recorder stalled on a loaded host.

Truth: what this process published (step index -> stamp and value), read back with ``mcap``'s
indexed reader and rosbags' ``Reader`` (independent of the recorder's writer and of
:mod:`panto_ros.analysis.bagtools`); the reader checks use bags written here with rosbags.
"""
from __future__ import annotations

import json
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


@pytest.mark.slow
def test_loaded_host_and_stalling_recorder_lose_no_lockstep_step(tmp_path: Path) -> None:
    """Both cores busy, the recorder's reader queues 50 deep and its writing thread blocked
    0.5 s at every flush (a stalling disk; its DDS threads keep acknowledging, so the queues
    fill at the graph's pace: 100-500 steps per stall).  Lockstep waits for the recorder, so the bag holds every step and the
    recorder and sim_node report nothing lost.  (Without the back-pressure this run loses
    steps: checked by hand with RecorderLink.wait_caught_up disabled.)"""
    bag, ready = tmp_path / 'bag', tmp_path / 'ready'
    busy: list[subprocess.Popen] = []
    procs: list[subprocess.Popen] = []
    try:
        rec = _start_node('panto_ros.nodes.recorder_node', f'bag_path:={bag}',
                          f'ready_file:={ready}', 'fault_slow_disk_s:=0.5', 'queue_depth:=50', log=tmp_path / 'rec.log')
        procs.append(rec)
        assert helpers.wait_until(ready.exists, 60.0), _read(tmp_path / 'rec.log')
        procs.append(_start_node('panto_ros.nodes.catenary_node', log=tmp_path / 'cat.log'))
        procs.append(_start_node('panto_ros.nodes.damper_node', log=tmp_path / 'damper.log'))
        busy += [subprocess.Popen([os.sys.executable, '-c', 'while True: pass'])
                 for _ in range(2)]
        sim = _start_node('panto_ros.nodes.sim_node', 'duration:=0.5', 'wait_for_subscribers:=1',
                          log=tmp_path / 'sim.log')
        assert sim.wait(240) == 0, _read(tmp_path / 'sim.log')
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
    assert rec.returncode == 0, _read(tmp_path / 'rec.log')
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
