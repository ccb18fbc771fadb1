"""damper_bridge_node over DDS (loopback, the test's domain) with its in-process bench emulator.

* issue 14 item 2: a rogue second publisher of the kinematics is dropped, counted, latched as
  ``rogue_kinematics_writer``; the bench's commanded position never follows it; the node exits 3
  naming the fault (issue 13 item 5: a latched fault ends the bridge promptly);
* issue 13 item 4: the normal end of a run (sim_node DONE) is an INFO, a loss mid-run an ERROR.

Truth: the rogue's target (30 mm) differs from the legitimate one (0 mm) by far more than the
bench's resolution, so any rogue sample that reached the bench would show in the commanded and
measured strokes the bridge reports; log levels are the node's own output.
"""
from __future__ import annotations

import contextlib
import subprocess
import sys
import threading
import time
from types import SimpleNamespace
from typing import Callable, Iterator

import pytest

import _dds_helpers as helpers

helpers.require_loopback()
pytest.importorskip('cyclonedds')
pytest.importorskip('can')

from panto_ros.bench.pairing import WriterPairing  # noqa: E402
from panto_ros.middleware import create_node, topics  # noqa: E402
from panto_ros.nodes.common import diagnostic, joint_state  # noqa: E402

pytestmark = [pytest.mark.dds, pytest.mark.can_bus]

BRIDGE_ARGS = ['-m', 'panto_ros.nodes.damper_bridge_node', '--ros-args',
               '-p', 'emulator.enabled:=true', '-p', 'emulator.can.channel:=panto_test',
               '-p', 'can.channel:=panto_test', '-p', 'soft_start.duration_s:=0.2',
               # emulated bench on a loaded 2-core host (as panto launch hil does)
               '-p', 'watchdog.feedback_timeout_s:=0.05', '-p', 'watchdog.cycle_overrun_s:=0.05',
               '-p', 'emulator.watchdog.command_timeout_s:=0.1', '-p', 'target_timeout_s:=0.1',
               '-p', 'emulator.damper.backend:=builtin', '-p', 'emulator.damper.model:=linear']


def start_bridge(tmp_path, *params: str) -> tuple[subprocess.Popen, object]:
    log = open(tmp_path / 'bridge.log', 'w+', encoding='utf-8')
    args = list(BRIDGE_ARGS)
    for p in params:
        args += ['-p', p]
    proc = subprocess.Popen([sys.executable, *args], env=helpers.child_env(), stdout=log,
                            stderr=subprocess.STDOUT, cwd=str(helpers.REPO))
    return proc, log


def stop_bridge(proc: subprocess.Popen, log) -> list[str]:
    helpers.stop(proc)
    log.seek(0)
    text = log.read()
    log.close()
    return text.splitlines()


# ---- pairing rule (no middleware) -------------------------------------------------------------

def test_pairing_rule() -> None:
    p = WriterPairing()
    assert p.accept('aa', ['aa']) and p.paired == 'aa'
    assert not p.accept('bb', ['aa', 'bb']) and p.rejected == 1 and 'bb' in p.fault
    assert p.accept('aa', ['aa', 'bb'])           # the paired writer keeps working
    p = WriterPairing()
    p.accept('aa', ['aa'])
    p.check_graph(['aa', 'cc'])                   # a second writer that sent nothing yet
    assert p.rogue == ['cc'] and 'second kinematics writer cc' in p.fault
    # a backend that cannot name a sample's writer: only while the paired one is alone
    p = WriterPairing()
    assert p.accept('', ['aa']) and p.paired == 'aa'
    assert not p.accept('', ['aa', 'bb']) and p.fault
    p = WriterPairing()
    assert not p.accept('', ['aa', 'bb']) and p.paired is None   # ambiguous: never paired
    p = WriterPairing('AA')
    assert not p.accept('bb', ['bb']) and p.accept('aa', ['aa', 'bb'])
    # after a normal end the next run's writer pairs again; not while the old one is there
    p = WriterPairing()
    p.accept('aa', ['aa'])
    assert not p.release(['aa']) and p.release([]) and p.accept('cc', ['cc'])
    p = WriterPairing()
    p.accept('aa', ['aa'])
    p.check_graph(['aa', 'bb'])
    assert not p.release([])                      # a latched rogue is never forgotten


# ---- over DDS -----------------------------------------------------------------------------------

class Publisher:
    """A participant of its own publishing the damper kinematics x at ~200 Hz in a thread."""

    def __init__(self, name: str, x: float, args: tuple[str, ...] = (),
                 backend: str | None = None) -> None:
        self.node = create_node(name, args=list(args), backend=backend,
                                install_signal_handlers=False)
        self.pub = self.node.create_publisher(topics.DAMPER_KINEMATICS.type,
                                              topics.DAMPER_KINEMATICS.name,
                                              qos=topics.DAMPER_KINEMATICS.qos)
        self.cls = self.node.msg_type(topics.DAMPER_KINEMATICS.type)
        self.x = x
        self.sent = 0
        self._run = threading.Event()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, daemon=True)
        self._thread.start()

    def _loop(self) -> None:
        while not self._stop.is_set():
            if self._run.wait(0.05):
                self.pub.publish(joint_state(self.cls, time.time_ns(), ['s', 'x'],
                                             [1.0, self.x], [0.0, 0.0]))
                self.sent += 1
                time.sleep(0.005)

    def start(self) -> None:
        self._run.set()

    def pause(self) -> None:
        self._run.clear()

    def close(self) -> None:
        self._stop.set()
        self._run.clear()
        self._thread.join(2.0)
        self.node.shutdown()


class Monitor:
    """Subscribes /panto/bench/status and /panto/bench/fault; keeps every status as a dict."""

    def __init__(self, args: tuple[str, ...] = (), backend: str | None = None) -> None:
        self.node = create_node('bench_monitor', args=list(args), backend=backend,
                                install_signal_handlers=False)
        self.status: list[dict[str, str]] = []
        self.faults: list[str] = []
        self.node.create_subscription(topics.BENCH_STATUS.type, topics.BENCH_STATUS.name,
                                      self._on_status, qos=topics.BENCH_STATUS.qos)
        self.node.create_subscription(topics.BENCH_FAULT.type, topics.BENCH_FAULT.name,
                                      lambda m: self.faults.append(m.data),
                                      qos=topics.BENCH_FAULT.qos)

    def _on_status(self, msg) -> None:
        for st in msg.status:
            self.status.append({kv.key: kv.value for kv in st.values})

    def wait(self, predicate, timeout_s: float) -> bool:
        return self.node.wait_for(predicate, timeout_s)

    def last(self, key: str, default: str = '') -> str:
        return self.status[-1].get(key, default) if self.status else default


@contextlib.contextmanager
def bridge_with_sim(tmp_path, *params: str) -> Iterator[SimpleNamespace]:
    """A damper_bridge_node process (``params``) fed by a legitimate sim_node kinematics writer
    (``legit``, stopped) with its status publisher (``say(state)``) and a status ``mon``itor;
    on exit everything is closed and ``log`` holds the bridge's log lines."""
    bridge, logf = start_bridge(tmp_path, *params)
    legit = Publisher('sim_node', 0.0)
    run = SimpleNamespace(bridge=bridge, legit=legit, mon=Monitor(), say=sim_status_of(legit),
                          log=[])
    try:
        yield run
    finally:
        legit.close()
        run.log = stop_bridge(bridge, logf)
        run.mon.node.shutdown()


def test_rogue_kinematics_writer_is_dropped_counted_and_latched(tmp_path) -> None:
    with bridge_with_sim(tmp_path, 'fault_exit_s:=1.0') as run:
        mon, rogue = run.mon, None
        try:
            run.legit.start()
            assert mon.wait(lambda: mon.last('state') == 'active', 30.0), mon.status[-3:]
            paired = mon.last('pairing.writer')
            assert len(paired) == 32
            n_before = len(mon.status)
            rogue = Publisher('rogue', 0.030)     # joins the running HIL pair
            rogue.start()
            assert mon.wait(lambda: any('rogue_kinematics_writer' in f for f in mon.faults), 10.0)
            assert mon.wait(lambda: int(mon.last('pairing.rejected', '0')) > 0, 5.0), mon.status[-1]
            assert run.bridge.wait(10.0) == 3
        finally:
            if rogue is not None:
                rogue.close()
    after = mon.status[n_before:]
    assert after, 'no status after the rogue started'
    last = after[-1]
    assert last['pairing.writer'] == paired           # still paired with the legitimate one
    assert last['pairing.rogue'] and last['pairing.rogue'] != paired
    assert 'second kinematics writer' in last['fault.rogue_kinematics_writer'] or \
        'sample from kinematics writer' in last['fault.rogue_kinematics_writer']
    assert last['state'] == 'safe_stop'
    # the bench never went towards the rogue's 30 mm
    cmds = [abs(float(s['cmd_stroke_m'])) for s in mon.status if s.get('cmd_stroke_m') != 'nan']
    meas = [abs(float(s['stroke_m'])) for s in mon.status if s.get('stroke_m') != 'nan']
    assert cmds and max(cmds) < 1e-4, max(cmds)
    assert meas and max(meas) < 5e-4, max(meas)
    fatal = [ln for ln in run.log if 'FATAL' in ln]
    assert fatal and 'rogue_kinematics_writer' in fatal[-1] and 'exiting' in fatal[-1], run.log


def sim_status_of(pub: Publisher) -> Callable[[str], None]:
    """``say(state)``: publish sim_node's status with that ``state`` from ``pub``'s participant."""
    sim_status = pub.node.create_publisher(topics.SIM_STATUS.type, topics.SIM_STATUS.name,
                                           qos=topics.SIM_STATUS.qos)

    def say(state: str) -> None:
        sim_status.publish(diagnostic(pub.node, time.time_ns(), 'panto/sim', 0, state,
                                      {'state': state}))
    return say


def test_end_of_run_is_info_and_a_loss_mid_run_is_an_error(tmp_path) -> None:
    with bridge_with_sim(tmp_path, 'fault_exit_s:=-1.0') as run:
        mon, say, legit = run.mon, run.say, run.legit
        say('RUNNING')
        legit.start()
        assert mon.wait(lambda: mon.last('state') == 'active', 30.0), mon.status[-3:]
        legit.pause()                             # a loss while the simulation runs
        assert mon.wait(lambda: mon.last('state') == 'inactive', 5.0)
        legit.start()                             # fresh kinematics: soft start again
        assert mon.wait(lambda: mon.last('state') == 'active', 10.0), mon.status[-3:]
        say('DONE')
        time.sleep(0.2)
        legit.pause()                             # the normal end
        assert mon.wait(lambda: mon.last('state') == 'inactive', 5.0)
        time.sleep(0.3)
    log = run.log
    loss = [ln for ln in log if 'no damper kinematics' in ln]
    end = [ln for ln in log if 'simulation finished' in ln]
    assert len(loss) == 1 and 'ERROR' in loss[0] and 'while the simulation runs' in loss[0], log
    assert len(end) == 1 and 'INFO' in end[0], log
    assert not [ln for ln in log[log.index(end[0]):] if 'ERROR' in ln or 'FATAL' in ln], log
    assert run.bridge.returncode == 0, (run.bridge.returncode, log[-5:])


def test_end_of_run_is_info_when_the_writer_leaves_inside_a_long_target_timeout(tmp_path) -> None:
    """A slow host's watchdogs (target_timeout_s 1 s): sim_node says DONE and exits, its writer
    leaves before the target goes stale. The bridge must still know the run ended normally
    (it once forgot: unpairing the departed writer cleared the DONE it had seen)."""
    with bridge_with_sim(tmp_path, 'fault_exit_s:=-1.0', 'target_timeout_s:=1.0') as run:
        mon = run.mon
        run.say('RUNNING')
        run.legit.start()
        assert mon.wait(lambda: mon.last('state') == 'active', 30.0), mon.status[-3:]
        run.say('DONE')
        time.sleep(0.2)
        run.legit.close()                         # sim_node exits: its writers leave
        assert mon.wait(lambda: mon.last('state') == 'inactive', 10.0), mon.status[-3:]
        time.sleep(0.3)
    log = run.log
    end = [ln for ln in log if 'simulation finished' in ln]
    assert len(end) == 1 and 'INFO' in end[0], log
    assert not [ln for ln in log if 'writer left' in ln or 'ERROR' in ln or 'FATAL' in ln], log
    assert run.bridge.returncode == 0, (run.bridge.returncode, log[-5:])


def test_dds_backend_names_the_writer_of_each_sample() -> None:
    """MessageInfo.publisher_id is the GUID Subscription.publisher_ids() lists, one per writer."""
    reader = create_node('reader', args=[], install_signal_handlers=False)
    got: list[str] = []
    sub = reader.create_subscription(topics.DAMPER_KINEMATICS.type, topics.DAMPER_KINEMATICS.name,
                                     lambda _m, info: got.append(info.publisher_id),
                                     qos=topics.DAMPER_KINEMATICS.qos, with_info=True)
    a, b = Publisher('writer_a', 0.0), Publisher('writer_b', 0.0)
    try:
        assert reader.wait_for(lambda: sub.matched_count() == 2, 10.0)
        a.start()
        b.start()
        assert reader.wait_for(lambda: len(set(got)) == 2, 10.0), set(got)
        ids = sub.publisher_ids()
        assert sorted(set(got)) == sorted(ids) and all(len(i) == 32 for i in ids)
    finally:
        a.close()
        b.close()
        reader.shutdown()


def test_lockstep_bench_without_the_emulator_is_refused_naming_the_parameter() -> None:
    """A real bench keeps wall time: ``lockstep`` needs the in-process emulator (exit 2)."""
    res = subprocess.run([sys.executable, '-m', 'panto_ros.nodes.damper_bridge_node', '--ros-args',
                          '-p', 'lockstep:=true', '-p', 'can.interface:=virtual',
                          '-p', 'can.channel:=panto_test_lockstep'], env=helpers.child_env(),
                         capture_output=True, text=True, timeout=120, cwd=str(helpers.REPO))
    assert res.returncode == 2, res.stdout + res.stderr
    assert 'lockstep' in res.stderr and 'emulator' in res.stderr, res.stderr
