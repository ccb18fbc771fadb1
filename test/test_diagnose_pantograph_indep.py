"""Pantograph diagnosis on data from the independent lumped simulator (test/_indep_pantograph.py).

Truth: the generator shares no code with panto_ros (checked with ast below); its own physics is
checked against analytic results (static contact force, the two linear modes).  Fixed seeds.
The two diagnosis tests use two 3 s operating runs and one candidate (92 s and 135 s measured
under a load of 13 on the 2-core host): marked slow, they still run in CI.
"""
from __future__ import annotations

import ast
import math
import os
import sys

import numpy as np
import pytest

sys.path.insert(0, os.path.dirname(__file__))
import _indep_pantograph as ip  # noqa: E402

LINE_RUNS = (('operating', 200.0, 3.0), ('operating', 120.0, 3.0))


def test_generator_imports_nothing_from_panto_ros():
    tree = ast.parse(open(ip.__file__, encoding='utf-8').read())
    mods = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            mods |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            mods.add(node.module or '')
    assert not any(m.split('.')[0] == 'panto_ros' for m in mods), mods


def test_static_contact_force_is_the_uplift_and_modes_match_the_analytic_ones():
    # stationary, in contact: the static force is F_u (no damper force at rest)
    r = ip.simulate(ip.truth_for(F_u=83.0), 'operating', 0.0, 1.0)
    assert r['contact_force'][-1] == pytest.approx(83.0, abs=1e-6)
    assert r['collector_height'][0] == pytest.approx(ip.Y_COLL_OP + 13.0 / ip.LINES['model'].k(0),
                                                     abs=1e-9)
    # the two-mass eigenvalues on k(0) (analytic) against the frequencies stated in the
    # docstring (2.637 / 8.13 Hz on k0 = 3684.5 N/m)
    M = np.diag([ip.M_F_OP, ip.M_H])
    K = np.array([[ip.K_H, -ip.K_H], [-ip.K_H, ip.K_H + 3684.5]])
    f = np.sort(np.sqrt(np.linalg.eigvals(np.linalg.solve(M, K)).real)) / (2 * math.pi)
    np.testing.assert_allclose(f, [2.645, 8.15], rtol=0.005)


def test_line_forms_have_the_stated_means():
    x = np.linspace(0.0, 650.0, 200001)
    for name, line in ip.LINES.items():
        k = np.array([line.k(v) for v in x[::20]])
        if line.form == 'parabola':
            assert k.mean() == pytest.approx(line.k_mean, rel=0.01), name
        assert k.min() > 0.0, name


def _diagnose(tmp_path, tr, seed, candidates=('aero_uplift',)):
    from panto_ros.analysis.recording import read_pantograph_runs
    from panto_ros.diagnosis.pantograph import diagnose_pantograph
    ip.write_set(tr, str(tmp_path / 'data'), seed, runs=LINE_RUNS)
    return diagnose_pantograph(read_pantograph_runs(str(tmp_path / 'data' / 'runs.yaml')),
                               tmp_path / 'out', seed=seed, figures=False,
                               candidates=list(candidates))


@pytest.mark.slow
def test_a_stiffer_more_uniform_line_is_reported_as_catenary_differs(tmp_path):
    res = _diagnose(tmp_path, ip.truth_for(line='stiff_uniform'), seed=5)
    b = res['baseline_refit']
    assert b['catenary_differs'] and b['catenary']['differs']
    assert 'catenary differs' in b['verdict'] and 'confirmed' not in b['verdict']
    assert res['cause'] in ('none', 'unexplained') and not res['params']
    assert b['catenary']['params']['catenary.k0'] > 1.5 * 3684.5
    assert 'causes' in res and res['noise']['nrmse2_floor'] > 0


@pytest.mark.slow
def test_the_model_line_is_confirmed_and_aero_uplift_is_found(tmp_path):
    clean = _diagnose(tmp_path / 'c', ip.truth_for(), seed=6)
    assert not clean['baseline_refit']['catenary_differs']
    assert clean['causes'] == [] and clean['cause'] == 'none'
    assert 'confirmed' in clean['baseline_refit']['verdict']
    aero = _diagnose(tmp_path / 'a', ip.truth_for('aero_uplift', 1.5), seed=7)
    assert aero['causes'][:1] == ['aero_uplift'] and aero['cause'] == 'aero_uplift'
    assert aero['params']['actuator.aero_c2'] == pytest.approx(1.5 * 0.00095, rel=0.25)
    s = aero['sizes'][0]
    assert s['ci95'][0] < s['value'] < s['ci95'][1]
    assert not aero['baseline_refit']['catenary_differs']


@pytest.mark.slow
def test_a_line_with_other_spans_is_reported_as_catenary_differs_with_its_spacing(tmp_path):
    # 50 m spans of 5 bays (Eq. 23's model: 65 m of 6): the structure step measures the spacing
    # and refits k0, a1-a3 there; never "confirmed", no effect (none is fitted here)
    from panto_ros.analysis.recording import read_pantograph_runs
    from panto_ros.diagnosis.pantograph import diagnose_pantograph
    runs = (('operating', 200.0, 5.0), ('operating', 120.0, 5.0))
    ip.write_set(ip.truth_for(line='soft_varied'), str(tmp_path / 'data'), 8, runs=runs)
    res = diagnose_pantograph(read_pantograph_runs(str(tmp_path / 'data' / 'runs.yaml')),
                              tmp_path / 'out', seed=8, figures=False, candidates=[])
    b = res['baseline_refit']
    assert b['catenary_differs'] and 'confirmed' not in b['verdict']
    assert 'span 65 -> 50' in b['verdict'], b['verdict']
    p = b['catenary']['params']
    assert p['catenary.L_c'] == pytest.approx(50.0, rel=0.01)
    assert p['catenary.L_c'] / p['catenary.L_d'] == pytest.approx(5.0)
    # (the stiffness level itself is weakly identified -- the static force is F_u on any
    # line -- so the check is the held-out error of the refitted line)
    assert b['catenary']['nrmse_held_out_refit_line'] < \
        0.5 * b['catenary']['nrmse_held_out_model_line']
    with open(tmp_path / 'out' / 'model.yaml', encoding='utf-8') as fh:
        text = fh.read()
    assert 'catenary.L_c' in text and 'catenary.L_d' in text


def test_a_refitted_line_round_trips_through_the_model_file(tmp_path):
    from panto_ros.analysis.diagnose_pantograph import load_pantograph_model, write_pantograph_model
    from panto_ros.model.params import load_params
    p = load_params()
    vals = {'catenary.k0': 8239.0, 'catenary.a1': 0.18, 'catenary.a2': 0.18, 'catenary.a3': 0.02,
            'catenary.L_c': 50.05, 'catenary.L_d': 10.01, 'actuator.F_u': 71.0}
    write_pantograph_model(tmp_path / 'm.yaml', vals, cause='none', damper_case=p.damper.case,
                           label='test')
    q = load_pantograph_model(tmp_path / 'm.yaml', p)
    got = {'catenary.k0': q.catenary.k0, 'catenary.a1': q.catenary.a1, 'catenary.a2': q.catenary.a2,
           'catenary.a3': q.catenary.a3, 'catenary.L_c': q.catenary.L_c,
           'catenary.L_d': q.catenary.L_d, 'actuator.F_u': q.actuator.F_u}
    assert got == pytest.approx(vals)


def _line_data(line, seed, runs=(('operating', 200.0, 5.0), ('operating', 120.0, 5.0))):
    from panto_ros.analysis import diagnose_pantograph as dp
    rng = np.random.default_rng(seed)
    out = []
    for sc, v, dur in runs:
        r = ip.simulate(ip.truth_for(line=line), sc, v, dur)
        out.append({'scenario': sc, 'speed_kmh': v, 't': r['t'], 'label': f'{sc} {v:g}',
                    'contact_force': r['contact_force'] + rng.normal(0.0, 1.0, r['t'].size),
                    'collector_height': r['collector_height']})
    mruns = dp.validate_runs(out)
    return dp._make_data(mruns, seed)


def test_line_spacing_finds_the_generators_span_and_dropper_bays():
    # truth: the generator's own line definitions (50 m spans of 5 bays; the model line's 65 m
    # of 6), written independently of Eq. 23's code
    from panto_ros.diagnosis.pantograph import line_spacing
    soft = line_spacing(_line_data('soft_varied', 3), 65.0, 65.0 / 6.0)
    assert soft['differs'] and soft['n_bays'] == 5
    assert soft['L_c'] == pytest.approx(ip.LINES['soft_varied'].span, rel=0.01)
    assert soft['L_d'] == pytest.approx(ip.LINES['soft_varied'].bay, rel=0.01)
    model = line_spacing(_line_data('model', 4), 65.0, 65.0 / 6.0)
    assert not model['differs'] and model['n_bays'] == 6
    assert model['L_c'] == pytest.approx(65.0, rel=0.01)
    # no run at speed: nothing to say
    from panto_ros.analysis import diagnose_pantograph as dp
    r = ip.simulate(ip.truth_for(), 'operating', 0.0, 2.0)
    still = dp._make_data(dp.validate_runs([{'scenario': 'operating', 'speed_kmh': 0.0,
                                             't': r['t'], 'label': 'still',
                                             'contact_force': r['contact_force'] + np.sin(r['t']),
                                             'collector_height': r['collector_height']}]), 0)
    none = line_spacing(still, 65.0, 65.0 / 6.0)
    assert none['L_c'] is None and not none['differs']


def _diagnose_set(tmp_path, tr, seed, noise=1.0, split_seed=None):
    """The benchmark's full run set (raising, 200 and 120 km/h, lowering), every candidate."""
    from panto_ros.analysis.recording import read_pantograph_runs
    from panto_ros.diagnosis.pantograph import diagnose_pantograph
    ip.write_set(tr, str(tmp_path / 'data'), seed, noise=noise)
    return diagnose_pantograph(read_pantograph_runs(str(tmp_path / 'data' / 'runs.yaml')),
                               tmp_path / 'out', figures=False,
                               seed=seed if split_seed is None else split_seed)


@pytest.mark.slow
def test_two_effects_at_once_are_both_named(tmp_path):
    # truth: the generator's own aero uplift (c2 v^2 on the head) and hinge friction; the
    # friction is masked in round 1 by the missing uplift, so it must be re-tested on top
    res = _diagnose_set(tmp_path, ip.truth_for('aero_uplift+hinge_friction'), seed=31)
    named = [c for c in res['causes'] if c != 'unexplained']
    assert sorted(named) == ['aero_uplift', 'hinge_friction'], res['selection']['rounds']
    assert res['params']['actuator.aero_c2'] == pytest.approx(0.00095, rel=0.25)
    assert not res['baseline_refit']['catenary_differs']
    assert any(r['round'] == 'backward' for r in res['selection']['rounds'])
    with open(tmp_path / 'out' / 'model.yaml', encoding='utf-8') as fh:
        text = fh.read()
    assert 'aero_c2' in text and 'hinge_friction' in text


@pytest.mark.slow
def test_a_lag_masked_by_uplift_is_taken_provisionally_and_confirmed(tmp_path):
    # truth: the generator's own actuator lag (first order with dead time on the command) and
    # aero uplift; in this set (the development benchmark's set 24 of seed 2026) neither passes
    # round 1 alone against the baseline, the lag fails on BIC only
    res = _diagnose_set(tmp_path, ip.truth_for('actuator_lag+aero_uplift'), seed=2050,
                        split_seed=0)
    named = [c for c in res['causes'] if c != 'unexplained']
    assert sorted(named) == ['actuator_lag', 'aero_uplift'], res['selection']['rounds']
    assert res['selection']['provisional'] == 'actuator_lag'
    assert not res['selection']['rounds'][0]['tests']['actuator_lag']['accepted']
    back = [r for r in res['selection']['rounds'] if r['round'] == 'backward'][0]['tests']
    assert back['actuator_lag']['accepted'] and back['aero_uplift']['accepted']
    p = res['params']
    assert p['actuator.aero_c2'] == pytest.approx(0.00095, rel=0.25)
    assert p['actuator.tau'] == pytest.approx(1.0, rel=0.25)
    assert p['actuator.dead_time'] == pytest.approx(0.3, rel=0.25)
    # the dead time's interval is the lowering release's profile, it holds the fit and the truth
    d = [s for s in res['sizes'] if s['param'] == 'actuator.dead_time'][0]
    assert d['ci95'] == d['ci95_profile'] and d['ci95'][0] <= d['value'] <= d['ci95'][1]
    assert d['ci95'][0] <= 0.3 <= d['ci95'][1]


@pytest.mark.parametrize('scale, seed', [(0.6, 41), (1.5, 42)])
def test_lag_split_finds_the_dead_time_of_the_lowering_release(scale, seed, tmp_path):
    # truth: the generator's own first-order lag with dead time on the lowering command
    # (0.6x and 1.5x the typical 1.0 s / 0.3 s); the joint fit alone had traded tau against the
    # dead time (tau 0.74x, dead time 1.86x at 0.6x typical)
    from panto_ros.analysis import diagnose_pantograph as dp
    from panto_ros.analysis.recording import read_pantograph_runs
    from panto_ros.diagnosis.pantograph import lag_split
    from panto_ros.model.params import load_params
    ip.write_set(ip.truth_for('actuator_lag', scale), str(tmp_path), seed,
                 runs=(('lowering', 0.0, 4.0),))
    runs = dp.validate_runs(read_pantograph_runs(str(tmp_path / 'runs.yaml')))
    data = dp._make_data(runs, seed)
    rep = dp.Replay(runs, load_params())
    s = lag_split(rep, data, dp._initial_F_u(data, 70.0),
                  {'actuator.tau': 0.5, 'actuator.dead_time': 0.2})
    dead = 0.3 * scale
    assert s['dead_time'] == pytest.approx(dead, rel=0.1)
    lo, hi = s['dead_time_ci95']
    assert lo <= dead <= hi and lo <= s['dead_time'] <= hi
    assert len(s['profile']) >= 3 and s['n_sim'] > 0
    # no lowering run: nothing to split
    ip.write_set(ip.truth_for('actuator_lag', scale), str(tmp_path / 'op'), seed,
                 runs=(('operating', 0.0, 2.0),))
    runs = dp.validate_runs(read_pantograph_runs(str(tmp_path / 'op' / 'runs.yaml')))
    assert lag_split(dp.Replay(runs, load_params()), dp._make_data(runs, seed), 70.0,
                     {'actuator.tau': 0.5, 'actuator.dead_time': 0.2}) is None
