"""Tests of the pantograph-level diagnosis (issue 6) and its data generator.

The generator's truth (effect, size, mismatch) is used only in the assertions; the diagnosis
sees the CSV files.  Sizes are drawn per seed from the realistic ranges of parameters.md §5.
Runs are shortened (raising 6 s, operating 3 s at 200 km/h, lowering 4 s) to keep the suite
fast on a shared machine.
"""
from __future__ import annotations

import json
import math
import os

import numpy as np
import pytest
import yaml

from panto_ros.analysis import diagnose_pantograph as dp
from panto_ros.analysis.diagnose_pantograph import (diagnose_pantograph, load_pantograph_model,
                                                    read_runs, validate_runs,
                                                    write_pantograph_model)
from panto_ros.analysis.synth_pantograph import NOISE, effect_values, synth_pantograph
from panto_ros.errors import DataError, ParameterError, ScenarioError
from panto_ros.model.params import load_params

SHORT = 'short'
SEEDS = tuple(range(int(os.environ.get('PANTO_DIAGNOSE_SEEDS', '3'))))
"""Seeds per effect: 3 keep the suite near a minute on a shared 2-core machine; set
PANTO_DIAGNOSE_SEEDS=7 for the full validation (7 x 3 effects + 4 no-effect cases)."""
NULL_SEEDS = tuple(range(max(2, len(SEEDS) // 2)))


def _size(effect: str, seed: int) -> dict[str, float]:
    """A realistic hidden size for (effect, seed): parameters.md §5 ranges."""
    rng = np.random.default_rng(1000 + seed)
    if effect == 'actuator_lag':
        return {'tau': float(rng.uniform(0.5, 2.0)), 'dead_time': float(rng.uniform(0.2, 0.6))}
    if effect == 'aero_uplift':
        return {'aero_c2': float(rng.uniform(0.0005, 0.0015))}
    return {'hinge_friction': float(rng.uniform(10.0, 20.0))}


@pytest.fixture(scope='module')
def params():
    return load_params()


@pytest.mark.parametrize('seed', SEEDS)
@pytest.mark.parametrize('effect', ['actuator_lag', 'aero_uplift', 'hinge_friction'])
def test_hidden_effect_is_named_sized_and_gains(effect, seed, tmp_path, params):
    size = _size(effect, seed)
    truth = effect_values(effect, size)
    synth_pantograph(effect, size, seed, tmp_path / 'data', runs=SHORT)
    res = diagnose_pantograph(read_runs(tmp_path / 'data'), tmp_path / 'out', seed=seed,
                              figures=False)
    assert res['cause'] == effect, res['ranking']
    for key, value in truth.items():
        assert res['params'][key] == pytest.approx(value, rel=0.25), (key, res['params'])
    assert res['gain'] >= 0.5
    assert res['nrmse_after'] < res['nrmse_before']
    # the written model reproduces the reported parameters and loads as a first-class model
    loaded = load_pantograph_model(tmp_path / 'out' / 'model.yaml', params)
    for key, value in res['params'].items():
        group, name = key.split('.')
        assert getattr(getattr(loaded, group), name) == pytest.approx(value, rel=1e-9)
    assert loaded.actuator.F_u == pytest.approx(res['baseline_refit']['params']['actuator.F_u'])
    with open(tmp_path / 'out' / 'diagnosis.json', encoding='utf-8') as fh:
        on_disk = json.load(fh)
    assert on_disk['cause'] == effect and on_disk['level'] == 'pantograph'
    assert {d['name'] for d in on_disk['ranking']} == set(dp.CANDIDATES)


def test_report_and_figures_are_written(tmp_path):
    """One operating run, one candidate: the cheapest diagnosis that writes every output."""
    synth_pantograph('aero_uplift', 0.001, 3, tmp_path / 'data', runs=[('operating', 200.0, 2.5)])
    res = diagnose_pantograph(read_runs(tmp_path / 'data'), tmp_path / 'out',
                              candidates=['aero_uplift'])
    for f in ('overlay.png', 'residuals.png', 'residual_psd.png', 'error_table.png',
              'report.md', 'diagnosis.json', 'model.yaml'):
        assert (tmp_path / 'out' / f).stat().st_size > 500, f
        assert f in res['files']
    report = (tmp_path / 'out' / 'report.md').read_text(encoding='utf-8')
    assert 'aero_uplift' in report and 'Error table' in report
    assert res['error_table'][0]['channel'] == 'contact_force'


@pytest.mark.parametrize('seed', NULL_SEEDS)
def test_noise_and_uplift_mismatch_give_none_and_the_refit(seed, tmp_path):
    rng = np.random.default_rng(2000 + seed)
    F_true = 70.0 + (-1.0) ** seed * float(rng.uniform(2.0, 5.0))   # both signs
    synth_pantograph('none', None, seed, tmp_path / 'data', runs=SHORT, mismatch={'F_u': F_true})
    res = diagnose_pantograph(read_runs(tmp_path / 'data'), tmp_path / 'out', seed=seed,
                              figures=False)
    assert res['cause'] == 'none', res['ranking']
    refit = res['baseline_refit']
    assert refit['params']['actuator.F_u'] == pytest.approx(F_true, abs=0.5)
    assert 'actuator.F_u' in refit['changed'] and refit['mismatch']
    assert res['gain'] == 0.0 and res['params'] == {}
    assert all(not d['significant'] for d in res['ranking'])
    doc = yaml.safe_load((tmp_path / 'out' / 'model.yaml').read_text(encoding='utf-8'))
    assert doc['cause'] == 'none'
    assert doc['overrides']['actuator.F_u']['value'] == pytest.approx(F_true, abs=0.5)


def test_replay_shares_the_table_without_changing_the_result(params):
    """The replay's fast path (shared kinematics table) equals a plain build + run.

    To rounding only: replace() passes the angles through degrees, so a fresh table differs
    from the shared one in the last bits.  The replay compares in the 20 Hz evaluation band.
    """
    from panto_ros.sim.runner import run
    from panto_ros.sim.scenarios import build
    t = np.arange(1500) * 1e-3
    runs = validate_runs([
        {'scenario': 'raising', 'speed_kmh': 0.0, 't': t, 'contact_force': np.ones_like(t) * 5,
         'collector_height': np.full_like(t, 0.3)},
        {'scenario': 'operating', 'speed_kmh': 160.0, 't': t,
         'contact_force': np.ones_like(t) * 70, 'collector_height': np.full_like(t, 1.7)}])
    rp = dp.Replay(runs, params)
    values = {'actuator.F_u': 76.0, 'actuator.tau': 0.3, 'actuator.dead_time': 0.1,
              'actuator.aero_c2': 0.001, 'actuator.hinge_friction': 12.0,
              'damper.C0': 9000.0}
    sims = rp.simulate(values)
    p = params.replace(**{rp.dotted(k): v for k, v in values.items()})
    for k, r in enumerate(runs):
        ref = run(build(r.scenario, p, speed_kmh=r.speed_kmh, duration=r.duration + 2e-3), h=1e-3)
        for chan, var, tol in (('contact_force', 'F_c', 1e-9), ('collector_height', 'y_h', 1e-12)):
            expect = dp.band_limit(t, np.interp(t, ref['t'], ref[var]))
            np.testing.assert_allclose(sims[k][chan], expect, rtol=tol, atol=tol)
    # with numba the replay runs through the compiled kernel (sim/compiled.py); the truth
    # above is the scalar stepper either way
    from panto_ros.sim import compiled as jit
    assert rp.n_compiled == (rp.n_sim if jit.enabled() else 0)
    # parameters that cannot affect a run are not re-simulated (cache): aero at 0 km/h
    n = rp.n_sim
    rp.simulate({**values, 'actuator.aero_c2': 0.002})
    assert rp.n_sim == n + 1


def test_a_second_replay_reuses_the_table_only_for_the_same_kinematics(params):
    """The catenary step's replay of the runs at speed shares the full replay's table; the
    result is the one of its own table (truth: a replay that builds its own)."""
    t = np.arange(1200) * 1e-3
    runs = validate_runs([{'scenario': 'operating', 'speed_kmh': 200.0, 't': t,
                           'contact_force': np.full_like(t, 70.0),
                           'collector_height': np.full_like(t, 1.7)}])
    own = dp.Replay(runs, params)
    shared = dp.Replay(runs, params, table=own._table)
    assert shared._table is own._table
    values = {'actuator.F_u': 74.0, 'catenary.L_c': 50.0, 'catenary.L_d': 10.0}
    a, b = own.simulate(values)[0], dp.Replay(runs, params).simulate(values)[0]
    for chan in a:
        np.testing.assert_array_equal(shared.simulate(values)[0][chan], a[chan])
        np.testing.assert_allclose(b[chan], a[chan], rtol=1e-9, atol=1e-9)
    other = params.replace(**{'masses.m3': params.masses.m3 + 1.0})
    assert dp.Replay(runs, other, table=own._table)._table is not own._table


def test_synth_noise_and_quantisation_match_the_declared_sensor(tmp_path, params):
    from panto_ros.sim.runner import run
    from panto_ros.sim.scenarios import build
    paths = synth_pantograph('none', None, 5, tmp_path, runs=[('operating', 160.0, 2.0)], h=1e-3)
    data = np.genfromtxt(paths[0], delimiter=',', names=True)
    clean = run(build('operating', params, speed_kmh=160.0, duration=2.002), h=1e-3)
    for name, var in (('contact_force', 'F_c'), ('collector_height', 'y_h')):
        sigma, lsb, _, _ = NOISE[name]
        e = data[name] - np.interp(data['t'], clean['t'], clean[var])
        assert np.std(e) == pytest.approx(sigma, rel=0.25)
        assert abs(np.mean(e)) < 0.2 * sigma
        q = data[name] / lsb
        np.testing.assert_allclose(q, np.round(q), atol=1e-6)
    np.testing.assert_allclose(data['speed_kmh'], 160.0)
    index = yaml.safe_load((tmp_path / 'runs.yaml').read_text(encoding='utf-8'))
    assert index['runs'][0]['scenario'] == 'operating'
    assert 'effect' not in index and os.path.exists(tmp_path / 'truth.yaml')


def test_model_file_round_trip_and_refusals(tmp_path, params):
    path = tmp_path / 'model.yaml'
    write_pantograph_model(path, {'actuator.tau': 0.8, 'actuator.dead_time': 0.3,
                                  'actuator.F_u': 71.5, 'damper.cases.2.C0': 9100.0},
                           cause='actuator_lag', damper_case=2, label='test data')
    p = load_pantograph_model(path, params)
    assert (p.actuator.tau, p.actuator.dead_time, p.actuator.F_u) == (0.8, 0.3, 71.5)
    assert p.damper.cases[2].C0 == 9100.0
    assert p.sources['actuator.tau'].startswith('calibrated to: test data')
    assert p == params.replace(**{'actuator.tau': 0.8, 'actuator.dead_time': 0.3,
                                  'actuator.F_u': 71.5, 'damper.cases.2.C0': 9100.0})
    with pytest.raises(ParameterError, match='damper case 2'):
        load_pantograph_model(path, load_params(case=3))
    bad = tmp_path / 'bad.yaml'
    bad.write_text('kind: panto_ros/damper_model\n')
    with pytest.raises(ParameterError, match='pantograph_model'):
        load_pantograph_model(bad, params)
    bad.write_text('kind: panto_ros/pantograph_model\noverrides: {actuator.nope: 1.0}\n')
    with pytest.raises(ParameterError, match='actuator.nope'):
        load_pantograph_model(bad, params)
    bad.write_text('kind: panto_ros/pantograph_model\noverrides:\n'
                   '  actuator.tau: {value: 800, unit: ms, source: x}\n')
    with pytest.raises(ParameterError, match='unit'):
        load_pantograph_model(bad, params)
    bad.write_text('kind: panto_ros/pantograph_model\noverrides: {actuator.tau: -1.0}\n')
    with pytest.raises(ParameterError, match='actuator.tau'):
        load_pantograph_model(bad, params)


def _good_run(**kw):
    t = np.arange(2000) * 1e-3
    run = {'scenario': 'operating', 'speed_kmh': 200.0, 't': t,
           'contact_force': 70.0 + np.sin(t), 'collector_height': 1.719 + 0.001 * np.sin(t)}
    run.update(kw)
    return run


@pytest.mark.parametrize('change, match', [
    ({'t': None}, "missing 't'"),
    ({'scenario': 'cruising'}, 'scenario'),
    ({'contact_force': None, 'collector_height': None}, 'missing column'),
    ({'contact_force': np.r_[70.0 * np.ones(1000), np.nan, 70.0 * np.ones(999)]}, 'NaN'),
    ({'t': np.r_[np.arange(1000), np.arange(999, 1999)] * 1e-3}, 'not strictly increasing'),
    ({'t': np.arange(500) * 1e-3, 'contact_force': np.ones(500) * 70,
      'collector_height': np.ones(500) * 1.7}, 'too short'),
    ({'contact_force': 0.07 + np.zeros(2000)}, 'kN'),
    ({'collector_height': 1719.0 + np.zeros(2000)}, 'mm'),
    ({'speed_kmh': 900.0}, 'km/h'),
    ({'contact_force': np.ones(1999) * 70}, '1999 samples'),
    ({'t': 100.0 + np.arange(2000) * 1e-3}, 'command'),
])
def test_bad_data_is_refused_with_a_clear_error(change, match):
    with pytest.raises(DataError, match=match):
        validate_runs([_good_run(), _good_run(**change)])


def test_bad_data_names_the_run_and_csv_problems(tmp_path):
    with pytest.raises(DataError, match='run 1'):
        validate_runs([_good_run(), _good_run(contact_force=np.full(2000, np.nan))])
    with pytest.raises(DataError, match='non-empty list'):
        validate_runs([])
    csv = tmp_path / 'r.csv'
    csv.write_text('time,contact_force\n0,70\n0.001,70\n')
    with pytest.raises(DataError, match="missing column 't'"):
        read_runs(csv, scenario='operating')
    with pytest.raises(DataError, match='needs its scenario'):
        read_runs(csv)
    csv.write_text('t,speed_kmh,contact_force\n0,200,70\n0.001,200,\n' + ''.join(
        f'{k * 1e-3:.3f},200,70\n' for k in range(2, 1400)))
    with pytest.raises(DataError, match='NaN'):
        diagnose_pantograph(read_runs(csv, scenario='operating'), tmp_path / 'o')


def test_synth_refuses_bad_arguments(tmp_path):
    with pytest.raises(ScenarioError, match='unknown effect'):
        synth_pantograph('gremlins', 1.0, 0, tmp_path)
    with pytest.raises(ParameterError, match='>= 0'):
        synth_pantograph('hinge_friction', -5.0, 0, tmp_path)
    with pytest.raises(ParameterError, match='baseline parameters'):
        synth_pantograph('none', None, 0, tmp_path, mismatch={'actuator.tau': 1.0})
    with pytest.raises(ParameterError, match='not a parameter of'):
        synth_pantograph('actuator_lag', {'tau': 1.0, 'friction': 2.0}, 0, tmp_path)
    assert effect_values('actuator_lag', 1.0) == {'actuator.tau': 1.0,
                                                  'actuator.dead_time': pytest.approx(0.3)}
    assert math.isclose(effect_values('aero_uplift', 0.001)['actuator.aero_c2'], 0.001)


def test_evaluation_band_keeps_the_dynamics_and_drops_sensor_noise():
    """band_limit: a 2.6 Hz mode passes unchanged (zero phase), 100 Hz noise is removed."""
    t = np.arange(4000) * 1e-3
    slow = 10.0 * np.sin(2 * np.pi * 2.6 * t)
    fast = 3.0 * np.sin(2 * np.pi * 100.0 * t)
    out = dp.band_limit(t, slow + fast)
    inner = slice(500, -500)
    np.testing.assert_allclose(out[inner], slow[inner], atol=0.05)
