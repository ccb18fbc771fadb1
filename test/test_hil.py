"""Hardware in the loop: simulation <-> bridge <-> CAN <-> bench emulator, against the virtual run."""
from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import _dds_helpers as helpers

pytest.importorskip('can')
pytest.importorskip('cantools')

from panto_ros.analysis.metrics import contact_force_stats  # noqa: E402
from panto_ros.bench.hil import run_hil_lockstep  # noqa: E402
from panto_ros.bench.testing import can_test_settings  # noqa: E402
from panto_ros.model.params import load_params  # noqa: E402
from panto_ros.sim.runner import run  # noqa: E402
from panto_ros.sim.scenarios import build  # noqa: E402

DURATION = 5.0
#: The realtime graphs below run three 1 kHz Python loops on a shared 2-vCPU VM without an RT
#: kernel. Its host stalls them now and then for 50-104 ms (measured in CI runs: a 51.7 ms and a
#: 104 ms bridge cycle gap, a 100 ms damper-force gap in sim_node), which the emulated bench's
#: 50-100 ms watchdogs rightly answer with a safe stop. These tests are about the chain and the
#: fault path, not about this host's latency (benchmarks/hil_latency.py measures that), so they
#: give every time watchdog of the bench and sim_node's damper-force watchdog this slack; the
#: stroke-freeze detection counts frames and is unaffected. That the default watchdogs trip is
#: tested where the fault is made on purpose (test_bench_bus.py, test_node_graph.py).
HOST_SLACK = ['--watchdog-s', '0.5', '--realtime-timeout', '0.5']


@pytest.fixture(scope='module')
def virtual():
    return np.asarray(run(build('operating', load_params(case=2), duration=DURATION))['F_c'])


def _hil(delay_s, compensation):
    can_cfg = can_test_settings('hil')
    return run_hil_lockstep(build('operating', load_params(case=2), duration=DURATION),
                            interface=can_cfg['interface'], channel=can_cfg['channel'],
                            bridge_params={'compensation': {'enabled': compensation}},
                            emulator_params={'actuator': {'transport_delay_s': delay_s},
                                             'damper': {'case': 2}})


@pytest.mark.can_bus
def test_hil_contact_force_statistics_are_close_to_the_virtual_run(virtual):
    """Same damper model on the emulated bench (80 Hz actuator, 5 N sensor noise, 0.5 N steps)."""
    hil = np.asarray(_hil(0.0, False).F_c)
    a, b = contact_force_stats(hil), contact_force_stats(virtual)
    assert abs(a['mean'] - b['mean']) < 0.5
    assert abs(a['std'] - b['std']) / b['std'] < 0.05
    assert abs(a['share_normal'] - b['share_normal']) < 3.0
    assert np.sqrt(np.mean((hil - virtual) ** 2)) < 1.5


@pytest.mark.can_bus
def test_delay_compensation_reduces_the_contact_force_error_with_3ms_transport_delay(virtual):
    plain = _hil(0.003, False)
    comp = _hil(0.003, True)
    rms_plain = float(np.sqrt(np.mean((np.asarray(plain.F_c) - virtual) ** 2)))
    rms_comp = float(np.sqrt(np.mean((np.asarray(comp.F_c) - virtual) ** 2)))
    # the bridge measured the loop delay: 3 ms transport + actuator lag + one cycle
    assert 0.005 < plain.status['delay_s'] < 0.008
    assert comp.status['compensation_delay_s'] > 0.004
    assert rms_comp < 0.7 * rms_plain, (rms_plain, rms_comp)


@pytest.mark.dds
@pytest.mark.can_bus
def test_panto_launch_hil_runs_the_full_chain_over_dds_and_can(tmp_path):
    """Realtime processes: sim_node <-> DDS <-> damper_bridge_node <-> CAN <-> emulator."""
    pytest.importorskip('cyclonedds')
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore
    from panto_ros.bench.trace import decode_trace, read_trace
    res = subprocess.run([sys.executable, '-m', 'panto_ros.cli', 'launch', 'hil', '--duration', '5',
                          '--mode', 'realtime', *HOST_SLACK, '--out', str(tmp_path / 'hil')],
                         env=helpers.child_env(), capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr + (tmp_path / 'hil' / 'sim_node.log').read_text()
    ts = get_typestore(Stores.ROS2_JAZZY)
    F, topics = [], set()
    with Reader(tmp_path / 'hil' / 'bag') as reader:
        for conn, _t, raw in reader.messages():
            topics.add(conn.topic)
            if conn.topic == '/panto/contact/force':
                F.append(ts.deserialize_cdr(raw, conn.msgtype).wrench.force.z)
    assert {'/panto/bench/status', '/panto/bench/delay', '/panto/bench/temperature', '/panto/damper/force'} <= topics
    assert len(F) == 5000
    assert abs(np.mean(F) - 70.0) < 2.0
    # issue 13 item 4: the normal end is an INFO, not an ERROR
    log = (tmp_path / 'hil' / 'damper_bridge_node.log').read_text().splitlines()
    assert [ln for ln in log if 'simulation finished' in ln and 'INFO' in ln], log[-10:]
    assert not [ln for ln in log if 'ERROR' in ln or 'FATAL' in ln], log
    # item 6: the run's CAN trace, every frame decodable; the bench was commanded ACTIVE
    frames = decode_trace(read_trace(str(tmp_path / 'hil' / 'bench_can.log')))
    fb1 = [f for f in frames if f.name == 'BENCH_FB1']
    cmds = [f for f in frames if f.name == 'HOST_CMD']
    # the trace holds the run's CAN traffic both ways (a 5 s run at 1 kHz: ~5000+ frames each
    # way on a quiet host; the bridge's loop rate is benchmarks/hil_latency.py's, not a test's --
    # CI at 20:30 with host steal saw 4505 feedback frames in a run that kept all 5000 steps)
    assert len(fb1) > 2500 and len(cmds) > 2500 and not [f for f in frames if f.fault]
    assert {f.direction for f in cmds} == {'tx'} and {f.direction for f in fb1} == {'rx'}
    assert any(f.signals['CmdMode'] == 1 for f in cmds)


@pytest.mark.slow
@pytest.mark.dds
@pytest.mark.can_bus
def test_panto_launch_hil_fault_injection_latches_a_named_fault(tmp_path):
    """Issue 13 item 7: a frozen stroke sensor injected from the command line."""
    pytest.importorskip('cyclonedds')
    from panto_ros.bench.trace import decode_trace, read_trace
    out = tmp_path / 'hil'
    res = subprocess.run([sys.executable, '-m', 'panto_ros.cli', 'launch', 'hil', '--duration', '8',
                          '--mode', 'realtime', *HOST_SLACK, '--inject-stroke-freeze', '3',
                          '--out', str(out)],
                         env=helpers.child_env(), capture_output=True, text=True, timeout=300)
    bridge_log = (out / 'damper_bridge_node.log').read_text()
    # sim_node loses the damper force and enters its safe state (exit 3); the bridge exits 3
    assert res.returncode == 3, res.stdout + res.stderr + bridge_log[-3000:]
    fatal = [ln for ln in bridge_log.splitlines() if 'FATAL' in ln]
    assert fatal and 'stroke_frozen' in fatal[-1], bridge_log[-3000:]
    assert 'damper_bridge_node exited (3)' in res.stderr or 'damper_bridge_node' in res.stdout + res.stderr
    # the trace keeps the run up to the fault: frozen strokes, then SAFE_STOP commands
    frames = decode_trace(read_trace(str(out / 'bench_can.log')))
    fb1 = [f for f in frames if f.name == 'BENCH_FB1']
    strokes = [f.signals['MeasStroke'] for f in fb1]
    # the freeze came 3 s after ACTIVE: the trace spans more than that (by the frames' own
    # times: how many frames a stalled host's loop sent in that time is not this test's)
    assert fb1[-1].timestamp - fb1[0].timestamp > 3.0 and len(set(strokes[-50:])) == 1
    cmds = [f.signals['CmdMode'] for f in frames if f.name == 'HOST_CMD']
    assert cmds[-1] == 2                               # SAFE_STOP
