"""Damper-level diagnosis: find an effect hidden in generated bench data, never a false alarm.

The generator (:mod:`panto_ros.analysis.synth`) computes its truth independently of the effect
classes the diagnosis fits (analytic motion, the scalar laws of damper.py, a continuous ODE for
the series spring); its truth is used here only to assert.
"""
from __future__ import annotations

import json
import os

import numpy as np
import pytest

from panto_ros.analysis.diagnose import diagnose_damper
from panto_ros.analysis.recording import damper_recording
from panto_ros.analysis.synth import EFFECTS, synth_damper
from panto_ros.model.damper_effects import EFFECTS as REGISTRY

DURATION = 12.0   # s at 1 kHz: the whole EN 13802-style programme, ~1 s per diagnosis

# realistic sizes (parameters.md §5 and the ParamSpec sources), in each effect's SIZE unit
SIZE_RANGE = {
    'coulomb_friction': (20.0, 80.0),          # F_fric [N]
    'series_compliance': (0.5e6, 2.0e6),       # k_s [N/m]
    'fluid_inertia': (8.0, 30.0),              # m_f [kg]
    'sensor_delay': (0.002, 0.015),            # tau_s [s]
    'gas_spring': (50.0, 200.0),               # |F_gas0| [N]
    'temperature_viscosity': (0.01, 0.03),     # b [1/K]
}
SEEDS = (1, 2, 3, 4)
CASES = [(e, s) for e in EFFECTS for s in SEEDS]


def _draw(effect, seed):
    rng = np.random.default_rng(10_000 + 97 * seed + EFFECTS.index(effect))
    lo, hi = SIZE_RANGE[effect]
    return float(rng.uniform(lo, hi)), float(rng.uniform(0.7, 2.0))


def _diagnose(s, **kw):
    rec = damper_recording(s.t, s.x, s.force, s.xdot, s.temperature)
    return diagnose_damper(rec, None, figures=False, **kw)


def test_the_generator_covers_every_registered_effect():
    assert set(EFFECTS) == set(REGISTRY) and len(CASES) >= 20


@pytest.mark.parametrize('effect, seed', CASES)
def test_hidden_effect_is_named_sized_and_gains(effect, seed):
    size, noise = _draw(effect, seed)
    s = synth_damper(effect, size, seed, duration=DURATION, noise=noise, mismatch=0.1)
    d = _diagnose(s)
    assert d['cause'] == effect, [(r['name'], r.get('gain'), r.get('reason')) for r in d['ranking']]
    size_param = REGISTRY[effect].SIZE
    truth = s.truth['params'][size_param]
    assert abs(d['params'][size_param] - truth) <= 0.25 * abs(truth)
    if effect == 'gas_spring':    # the stiffness too, not only the preload
        assert d['params']['k_gas'] == pytest.approx(s.truth['params']['k_gas'], rel=0.25)
    assert d['gain'] >= 0.5
    assert d['nrmse_after'] < d['nrmse_before']
    # the corrected baseline (fitted jointly with the cause) is the true one
    true_base = s.truth['baseline_true']
    assert d['baseline_refit']['final']['C0'] == pytest.approx(true_base['C0'], rel=0.05)
    # every candidate was scored and the winner heads the ranking
    assert d['ranking'][0]['name'] == effect
    assert {r['name'] for r in d['ranking']} == set(REGISTRY)


@pytest.mark.parametrize('seed, extra', [(31, {}), (32, {'temperature': True}),
                                         (33, {'with_xdot': True, 'noise': 2.5})])
def test_no_hidden_effect_gives_none_and_the_refit(seed, extra):
    kw = {'noise': 1.0, **extra}
    s = synth_damper('none', None, seed, duration=DURATION, mismatch=0.1, **kw)
    d = _diagnose(s)
    assert d['cause'] == 'none', [(r['name'], r.get('reason')) for r in d['ranking'][:2]]
    assert d['params'] == {} and d['gain'] == 0.0 and d['nrmse_after'] == d['nrmse_before']
    b = d['baseline_refit']
    true = s.truth['baseline_true']
    tol = {'C0': 0.01, 'F_const': 0.02, 'bcd_level': 0.03}
    for k, rel in tol.items():
        assert b['fitted'][k] == pytest.approx(true[k], rel=rel), k
    off = [k for k in true if abs(true[k] / b['nominal'][k] - 1.0) > 0.02]
    assert b['mismatch'] and set(off) <= set(b['mismatch_params'])
    assert b['nrmse_refit'] < b['nrmse_nominal']
    if extra.get('temperature'):
        tv = next(r for r in d['ranking'] if r['name'] == 'temperature_viscosity')
        assert tv['status'] == 'fitted' and not tv['significant']


def test_exact_nominal_damper_reports_no_mismatch():
    s = synth_damper('none', None, 41, duration=DURATION, noise=1.0)
    d = _diagnose(s)
    assert d['cause'] == 'none'
    assert not d['baseline_refit']['mismatch'], d['baseline_refit']['final_change_pct']


def test_cli_writes_the_outputs_and_the_model_runs(tmp_path, capsys):
    from panto_ros.cli import main
    from panto_ros.model.damper import make_damper
    from panto_ros.model.params import load_params
    csv = tmp_path / 'bench.csv'
    out = tmp_path / 'diag'
    assert main(['synth', '--level', 'damper', '--effect', 'coulomb_friction', '--size', '50',
                 '--seed', '5', '--duration', '12', '--mismatch', '0.05', '--out', str(csv)]) == 0
    assert csv.exists() and (tmp_path / 'bench.truth.json').exists()
    assert main(['diagnose', str(csv), '--level', 'damper', '--out', str(out)]) == 0
    assert 'cause: coulomb_friction' in capsys.readouterr().out
    d = json.loads((out / 'diagnosis.json').read_text())
    for key in ('level', 'cause', 'params', 'nrmse_before', 'nrmse_after', 'gain',
                'baseline_refit', 'ranking'):
        assert key in d
    assert d['level'] == 'damper' and d['model_file']['ok']
    for png in ('overlay.png', 'residuals.png', 'psd.png', 'force_velocity.png', 'ranking.png'):
        assert (out / png).stat().st_size > 10_000
    report = (out / 'report.md').read_text()
    assert 'coulomb_friction' in report and 'Error per regime' in report
    assert [r['regime'] for r in d['regimes']] == ['extension a-b', 'extension b-c-d',
                                                    'compression a-b', 'compression b-c-d']
    model = make_damper(str(out / 'model.yaml'), load_params())
    assert model.describe()['effect']['F_fric'] == pytest.approx(50.0, rel=0.25)
    assert main(['run', 'force_pulse', '--damper', str(out / 'model.yaml')]) == 0


def test_cli_refuses_bad_data_by_name(tmp_path, capsys):
    from panto_ros.cli import main
    t = np.arange(5000) / 1000.0
    np.savetxt(tmp_path / 'nof.csv', np.column_stack([t, 0.01 * np.sin(t)]), delimiter=',',
               header='t,x', comments='')
    assert main(['diagnose', str(tmp_path / 'nof.csv'), '--out', str(tmp_path / 'o')]) == 2
    assert "missing column 'force'" in capsys.readouterr().err
    bag = tmp_path / 'bag'
    bag.mkdir()
    (bag / 'metadata.yaml').write_text('rosbag2_bagfile_information: {version: 9}\n')
    (bag / 'bag_0.mcap').write_bytes(b'\x89MCAP0\r\n' + os.urandom(256))
    assert main(['diagnose', str(bag), '--out', str(tmp_path / 'o2')]) == 2
    err = capsys.readouterr().err
    assert 'bag_0.mcap' in err and 'truncated or corrupt' in err
