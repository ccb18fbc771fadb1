"""Hardware in the loop: simulation <-> bridge <-> CAN <-> bench emulator, against the virtual run."""
from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip('can')
pytest.importorskip('cantools')

from panto_ros.analysis.metrics import contact_force_stats  # noqa: E402
from panto_ros.bench.hil import run_hil_lockstep  # noqa: E402
from panto_ros.bench.testing import can_test_settings  # noqa: E402
from panto_ros.model.params import load_params  # noqa: E402
from panto_ros.sim.runner import run  # noqa: E402
from panto_ros.sim.scenarios import build  # noqa: E402

DURATION = 5.0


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
    env = dict(os.environ, PANTO_BACKEND='dds')
    res = subprocess.run([sys.executable, '-m', 'panto_ros.cli', 'launch', 'hil', '--duration', '5',
                          '--mode', 'realtime', '--out', str(tmp_path / 'hil')], env=env,
                         capture_output=True, text=True, timeout=300)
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
