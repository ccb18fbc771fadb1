"""Sweeps: case expansion, the resumable table, local pool and Dask cluster give the same rows."""
from __future__ import annotations

import csv
import os

import numpy as np
import pytest

from panto_ros.errors import RecordingError, ScenarioError
from panto_ros.studies import sweep
from panto_ros.studies.sweep import (ResultTable, case_hash, columns_for, evaluate_case, fast_setup,
                                 grid_cases, parse_axis, run_cases, run_sweep, sample_cases)

SHORT = 0.3          # [s] of operation per case: the tests check bookkeeping, not physics
BASE = {'scenario': 'operating', 'case': 2, 'duration': SHORT}


def _cases(c0s, speeds=(200.0,)):
    return grid_cases([('C0', list(c0s)), ('speed', list(speeds))], BASE)


@pytest.mark.parametrize('text, expect', [
    ('C0=4000,9500', ('C0', [4000.0, 9500.0])),
    ('speed=120:200:5', ('speed', [120.0, 140.0, 160.0, 180.0, 200.0])),
    ('damper.cases.2.F_const = 30', ('damper.cases.2.F_const', [30.0])),
])
def test_axes_are_parsed(text, expect):
    assert parse_axis(text) == expect


@pytest.mark.parametrize('text, sample, what', [
    ('C0', False, 'expected NAME=VALUES'),
    ('C0=1:2:2.5', False, 'integer n'),
    ('C0=a,b', False, 'cannot read numbers'),
    ('C0=4000,9500', True, 'needs lo:hi'),
    ('C0=9:4', True, 'hi > lo'),
])
def test_bad_axes_are_refused_naming_the_axis(text, sample, what):
    with pytest.raises(ScenarioError, match=what):
        parse_axis(text, sample=sample)


def test_grid_expands_the_product_and_maps_shorthands_to_parameter_keys():
    cases = _cases([4000.0, 9500.0], [160.0, 200.0])
    assert len(cases) == 4
    assert [c['speed_kmh'] for c in cases] == [160.0, 200.0, 160.0, 200.0]
    assert cases[0]['overrides'] == {'damper.cases.2.C0': 4000.0}
    assert len({case_hash(c) for c in cases}) == 4
    assert case_hash(cases[0]) == case_hash(_cases([4000.0], [160.0])[0])   # stable


def test_latin_hypercube_sample_is_stratified_and_reproducible():
    a = sample_cases([('C0', (4000.0, 16000.0))], 8, BASE, seed=3)
    b = sample_cases([('C0', (4000.0, 16000.0))], 8, BASE, seed=3)
    v = sorted(c['axes']['C0'] for c in a)
    assert [c['axes'] for c in a] == [c['axes'] for c in b]
    # one sample in each of the 8 strata of width 1500 N s/m
    assert [int((x - 4000.0) // 1500.0) for x in v] == list(range(8))


def test_shared_kinematics_table_gives_bit_identical_runs():
    from panto_ros.model.kinematics import Kinematics, KinematicsTable
    from panto_ros.model.params import load_params
    from panto_ros.sim.runner import run
    from panto_ros.sim.scenarios import build
    p = load_params(case=3)
    fresh = KinematicsTable(Kinematics(p))                    # built here, not shared
    a = run(build('lowering', p, duration=1.5, table=fresh))
    fast_setup('lowering', p, duration=0.01)                  # fills the shared cache
    b = run(fast_setup('lowering', p, duration=1.5))          # uses it
    assert all(np.array_equal(a.series[k], b.series[k]) for k in a.series)


def test_sweep_resumes_without_rerunning_finished_cases(tmp_path, monkeypatch):
    path = str(tmp_path / 'sweep.csv')
    cols = columns_for('operating', ['C0', 'speed'])
    first = _cases([4000.0, 9500.0])
    with ResultTable(path, cols) as t:
        s1 = run_sweep(first, t, workers=1, progress=False)
    assert (s1['ran'], s1['skipped']) == (2, 0)
    before = {r['hash']: r for r in csv.DictReader(open(path))}
    ran = []
    real = sweep.evaluate_batch
    monkeypatch.setattr(sweep, 'evaluate_batch',
                        lambda cs: ran.extend(case_hash(c) for c in cs) or real(cs))
    more = _cases([4000.0, 9500.0, 12000.0, 15570.0])
    with ResultTable(path, cols) as t:
        s2 = run_sweep(more, t, workers=1, progress=False)
    assert (s2['ran'], s2['skipped']) == (2, 2)
    assert set(ran) == {case_hash(c) for c in more[2:]}
    rows = list(csv.DictReader(open(path)))
    assert len(rows) == 4 and len({r['hash'] for r in rows}) == 4
    assert all(before[h] == next(r for r in rows if r['hash'] == h) for h in before)  # untouched


def test_an_interrupted_half_row_is_dropped_and_its_case_runs_again(tmp_path):
    path = str(tmp_path / 'sweep.csv')
    cols = columns_for('operating', ['C0', 'speed'])
    cases = _cases([4000.0, 9500.0])
    with ResultTable(path, cols) as t:
        run_sweep(cases[:1], t, workers=1, progress=False)
    with open(path, 'a', encoding='utf-8') as fh:
        fh.write(case_hash(cases[1]) + ',ok,operating,2,200')      # killed mid-row
    with ResultTable(path, cols) as t:
        assert t.done() == {case_hash(cases[0])}
        s = run_sweep(cases, t, workers=1, progress=False)
    assert s['ran'] == 1
    rows = list(csv.DictReader(open(path)))
    assert [r['hash'] for r in rows] == [case_hash(c) for c in cases]
    assert all(r['status'] == 'ok' for r in rows)


def test_a_different_sweep_in_the_same_folder_is_refused(tmp_path):
    path = str(tmp_path / 'sweep.csv')
    ResultTable(path, columns_for('operating', ['C0'])).close()
    with pytest.raises(RecordingError, match='another --out'):
        ResultTable(path, columns_for('lowering', ['C0']))


def test_a_refused_case_is_recorded_as_an_error_and_not_retried_unless_asked(tmp_path):
    path = str(tmp_path / 'sweep.csv')
    cols = columns_for('operating', ['base_stop.k_stop'])
    bad = grid_cases([('base_stop.k_stop', [-5.0])], BASE)
    with ResultTable(path, cols) as t:
        s = run_sweep(bad, t, workers=1, progress=False)
        assert s['errors'] == 1
        assert 'base_stop.k_stop' in t.rows[case_hash(bad[0])]['error']
        assert run_sweep(bad, t, workers=1, progress=False)['ran'] == 0
        assert run_sweep(bad, t, workers=1, progress=False, retry_errors=True)['ran'] == 1


def test_process_pool_gives_the_rows_of_the_serial_run():
    cases = _cases([4000.0, 9500.0, 15570.0], [160.0])
    serial = dict(run_cases(cases, workers=1, progress=False))
    pooled = dict(run_cases(cases, workers=2, progress=False))
    keys = [k for k in serial[0] if k.startswith('cf.')]
    for i in range(len(cases)):
        assert [serial[i][k] for k in keys] == [pooled[i][k] for k in keys]
    # and the physics moved: more C0, less contact-force scatter in this short run
    assert serial[0]['cf.std'] != serial[2]['cf.std']


def test_dask_local_cluster_gives_the_rows_of_the_local_run():
    distributed = pytest.importorskip('distributed')
    cases = _cases([4000.0, 15570.0])
    local = dict(run_cases(cases, workers=1, progress=False))
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host='127.0.0.1', dashboard_address=None) as cluster:
        remote = dict(run_cases(cases, scheduler=cluster.scheduler_address, progress=False))
    keys = [k for k in local[0] if k.startswith('cf.')] + ['hash', 'status']
    for i in range(len(cases)):
        assert [local[i][k] for k in keys] == [remote[i][k] for k in keys]


def test_panto_sweep_cli_writes_table_heatmap_and_resumes(tmp_path, capsys):
    from panto_ros.cli import main
    out = str(tmp_path / 'sw')
    argv = ['sweep', '--param', 'C0=4000,15570', '--param', 'F_const=31,480', '--duration', str(SHORT),
            '--out', out, '--workers', '1', '--no-progress']
    assert main(argv) == 0
    assert '4 run' in capsys.readouterr().out
    for name in ('sweep.csv', 'sweep.json', 'heatmap.png'):
        assert os.path.getsize(os.path.join(out, name)) > 0
    assert main(argv) == 0
    assert 'all 4 cases already done' in capsys.readouterr().out
    assert main(argv + ['--metric', 'cf.nonsense']) == 2
    assert 'valid: cf.mean' in capsys.readouterr().err


# -- panto optimize on top of the sweep evaluation --------------------------------------------
def test_optimise_objective_is_the_sweep_metric_plus_penalties():
    from panto_ros.studies.optimize import PENALTY, Objective
    from panto_ros.studies.sweep import make_case
    x = (9500.0, 480.0, 1.0)
    loose = Objective(max_lowering_time=10.0, max_impact=100.0).evaluate(x)
    row = evaluate_case(make_case('operating', case=2, speed_kmh=200.0, duration=loose_duration(),
                                  overrides={'damper.cases.2.C0': 9500.0, 'damper.cases.2.F_const': 480.0,
                                             'damper.cases.2.bcd_level': 1.0}))
    assert loose['feasible'] and loose['J'] == -row['cf.share_normal']
    tight = Objective(max_lowering_time=10.0, max_impact=0.5).evaluate(x)
    imp = tight['lowering']['max_impact_acceleration_g']
    assert not tight['feasible']
    assert tight['J'] == pytest.approx(-row['cf.share_normal'] + PENALTY * (imp / 0.5 - 1.0))


def loose_duration():
    from panto_ros.model.params import load_params
    return 3 * load_params().catenary.L_c / (200.0 / 3.6) + 0.002


def test_differential_evolution_on_the_pool_takes_the_serial_path():
    from panto_ros.studies.optimize import Objective, optimise
    obj = Objective(lowering_duration=2.5)
    box = {'C0': (8000.0, 16000.0), 'F_const': (300.0, 900.0), 'bcd_level': (1.0, 3.0)}
    a = optimise(obj, box, maxiter=1, popsize=2, seed=1, workers=1, progress=False)
    b = optimise(obj, box, maxiter=1, popsize=2, seed=1, workers=2, progress=False)
    assert a['x'] == b['x'] and a['evaluation']['J'] == b['evaluation']['J']
    assert all(box[k][0] <= v <= box[k][1] for k, v in a['x'].items())
    assert a['stats']['nfev'] >= 12


def test_optimise_refuses_bad_bounds_and_methods():
    from panto_ros.studies.optimize import Objective, optimise
    with pytest.raises(ScenarioError, match='bounds of C0'):
        optimise(Objective(), {'C0': (5.0, 1.0), 'F_const': (1.0, 2.0), 'bcd_level': (1.0, 2.0)})
    with pytest.raises(ScenarioError, match='valid: de, powell'):
        optimise(Objective(), method='magic')


def test_batched_sweep_gives_the_rows_of_the_one_by_one_sweep(tmp_path, monkeypatch):
    """The batch path (cases stepped together) against the scalar path, case by case; a refused
    case in the middle of a batch keeps its error row."""
    monkeypatch.setattr(sweep, 'BATCH_MIN', 1)
    monkeypatch.setattr(sweep, 'BATCH_MIN_INTERNAL', 1)
    stepped = []
    import panto_ros.sim.batch as batch_mod
    orig = batch_mod.run_batch
    monkeypatch.setattr(batch_mod, 'run_batch', lambda *a, **k: stepped.append(len(a[0])) or orig(*a, **k))
    for scenario, metric_set in (('operating', 'operating'), ('lowering', 'lowering')):
        stepped.clear()
        base = {'scenario': scenario, 'case': 2, 'duration': 0.6 if scenario == 'operating' else 1.5}
        cases = grid_cases([('C0', [4000.0, 15570.0]), ('F_const', [31.0, 927.7])], base)
        cases += grid_cases([('base_stop.k_stop', [-5.0])], base)
        if scenario == 'operating':
            cases += grid_cases([('speed', [120.0, 300.0])], base)
        cols = columns_for(metric_set, ['C0', 'F_const', 'base_stop.k_stop', 'speed'])
        rows = {}
        for batch in (True, False):
            path = str(tmp_path / f'{scenario}-{batch}.csv')
            with ResultTable(path, cols) as t:
                run_sweep(cases, t, workers=1, progress=False, batch=batch)
            rows[batch] = {r['hash']: r for r in sweep.read_table(path)}
        assert set(rows[True]) == set(rows[False]) == {case_hash(c) for c in cases}
        assert stepped and max(stepped) >= 4          # the batch path did step cases together
        for h, a in rows[True].items():
            b = rows[False][h]
            assert a['status'] == b['status'] and a['error'] == b['error']
            for k in cols:
                if k.startswith(('cf.', f'{metric_set}.')) and a['status'] == 'ok':
                    assert a[k] == pytest.approx(b[k], rel=1e-9, abs=1e-9, nan_ok=True), (h, k)


def test_batches_respect_keys_workers_and_memory():
    cases = _cases([4000.0, 9500.0, 12000.0, 15570.0], [160.0, 200.0])
    cases += grid_cases([('C0', [5000.0])], {'scenario': 'lowering', 'case': 2, 'duration': SHORT})
    b = sweep.make_batches(cases, workers=2)
    assert sorted(len(x) for x in b) == [1, 4, 4]
    assert all(len({sweep.batch_key(c) for c in x}) == 1 for x in b)
    small = sweep.make_batches(cases, workers=1, memory=3.5 * 300 * 112)
    assert max(len(x) for x in small) == 3
