"""The embedded runner and `panto run`."""
from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from panto_ros.cli import main
from panto_ros.model.damper import make_damper
from panto_ros.model.params import load_params
from panto_ros.sim.runner import run
from panto_ros.sim.scenarios import build
from panto_ros.sim.stepper import CoupledStepper


def test_runner_is_a_plain_host_of_the_coupled_stepper():
    """Driving the stepper by hand (as sim_node does) gives the runner's numbers bit for bit."""
    p = load_params(case=2)
    st = build('operating', p, duration=0.5)
    r = run(st)
    damper = make_damper(None, p)
    stepper = CoupledStepper(st.model, st.y0)
    F = []
    for _ in range(len(r['t'])):
        t = stepper.t
        _, _, x, xd = stepper.damper_kinematics()
        F.append(stepper.step(damper.step(t, x, xd), st.catenary.k_c(t))[10])
    assert np.array_equal(np.array(F), r['F_c'])


def test_panto_run_writes_metrics_with_the_required_fields(tmp_path, capsys):
    out = tmp_path / 'o'
    assert main(['run', 'operating', '--case', '2', '--speed', '200', '--duration', '5', '--out', str(out)]) == 0
    m = json.loads((out / 'metrics.json').read_text())
    cf = m['contact_force']
    for key in ('mean', 'std', 'max', 'min', 'share_lt50', 'share_50_60', 'share_60_80', 'share_80_90', 'share_gt90'):
        assert key in cf
    assert sum(cf[k] for k in ('share_lt50', 'share_50_60', 'share_60_80', 'share_80_90', 'share_gt90')) == pytest.approx(100.0)
    assert 60.0 < cf['mean'] < 80.0
    header = (out / 'series.csv').read_text().splitlines()[0].split(',')
    assert header[:2] == ['t', 'alpha'] and 'F_c' in header
    assert 'contact force' in capsys.readouterr().out


def test_panto_run_lowering_and_raising_metrics(tmp_path):
    assert main(['run', 'lowering', '--case', '1', '--out', str(tmp_path / 'l')]) == 0
    low = json.loads((tmp_path / 'l' / 'metrics.json').read_text())['lowering']
    for key in ('t1', 't2', 'max_acceleration_g', 'max_impact_acceleration_g'):
        assert np.isfinite(low[key]) and low[key] > 0
    assert main(['run', 'raising', '--case', '1', '--out', str(tmp_path / 'r')]) == 0
    rai = json.loads((tmp_path / 'r' / 'metrics.json').read_text())['raising']
    assert rai['max_contact_force'] > 70.0 and 0 < rai['first_contact_time'] < rai['raising_time']


@pytest.mark.parametrize('argv, valid', [
    (['run', 'nowhere'], 'valid scenarios: displacement_pulse, force_pulse, lowering, operating, raising'),
    (['run', 'operating', '--case', '5'], 'valid: 1, 2, 3'),
    (['run', 'operating', '--damper', 'magic'], 'valid: linear, simplified, full'),
])
def test_bad_names_get_a_one_line_error_listing_valid_ones(argv, valid, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert valid in err and '\n' not in err


def test_console_script_runs_as_a_module(tmp_path):
    res = subprocess.run([sys.executable, '-m', 'panto_ros.cli', 'run', 'force_pulse', '--duration', '1'],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert 'force_pulse' in res.stdout
