"""Damper diagnosis on data the project's model did not write (test/_indep_damper.py).

The generator shares nothing with panto_ros.model or panto_ros.analysis.synth (own laws,
effects, series-spring integrator, excitation); its truth is used only to assert.  Seeds are
fixed per test (repeatable), different across tests.
"""
from __future__ import annotations

import json

import numpy as np
import pytest

import _indep_damper as gen
from panto_ros.analysis.recording import damper_recording
from panto_ros.diagnosis.damper import diagnose_damper

DURATION = 12.0   # s at 1 kHz: two strokes into b-c-d plus the blocks, ~1-3 s per diagnosis (idle host)


def _diagnose(r, out=None):
    return diagnose_damper(damper_recording(r.t, r.x, r.force, r.xdot), out, figures=out is not None)


def test_generator_is_independent_of_the_model_under_test():
    import ast
    tree = ast.parse(open(gen.__file__, encoding='utf-8').read())
    mods = [a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names]
    mods += [n.module or '' for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)]
    assert mods and not [m for m in mods if m.startswith('panto_ros')], mods


@pytest.mark.parametrize('family, v_t, C_scale, F_scale, excitation, with_xdot, seed', [
    ('min', 0.004, 0.8, 1.2, 'multisine', False, 502),
])
def test_law_mismatch_is_a_baseline_difference_not_an_effect(family, v_t, C_scale, F_scale,
                                                              excitation, with_xdot, seed):
    r = gen.generate({}, seed=seed, duration=DURATION, family=family, v_t=v_t, C_scale=C_scale,
                     F_scale=F_scale, excitation=excitation, with_xdot=with_xdot, noise=2.0)
    d = _diagnose(r)
    assert d['cause'] == 'none', (d['causes'], d['unexplained'])
    b = d['baseline_refit']
    assert b['law_differs'] and b['verdict'].startswith('baseline law differs')
    assert b['final']['C0'] == pytest.approx(r.truth['C0'], rel=0.05)
    assert b['final']['F_const'] == pytest.approx(r.truth['F_const'], rel=0.05)
    # the noise estimate is the generator's (3 N x 2, quantised at 0.5 N)
    assert d['noise']['force_N'] == pytest.approx(6.0, rel=0.1)


@pytest.mark.parametrize('effect, size, seed, with_xdot', [
    ('coulomb_friction', 25.0, 511, False),
    ('fluid_inertia', 10.0, 513, True),
])
def test_single_effect_is_named_and_sized(effect, size, seed, with_xdot):
    r = gen.generate({effect: size}, seed=seed, duration=DURATION, family='tanh', v_t=0.02,
                     C_scale=1.1, excitation='multisine', with_xdot=with_xdot, noise=1.5)
    d = _diagnose(r)
    assert d['cause'] == effect and d['causes'] == [effect], (d['causes'], d['unexplained'])
    s = d['sizes'][effect]
    assert s['value'] == pytest.approx(size, rel=0.25)
    assert s['ci95'][0] <= s['value'] <= s['ci95'][1]


def test_two_effects_are_both_named_and_the_model_file_carries_them(tmp_path):
    r = gen.generate({'gas_spring': -120.0, 'sensor_delay': 0.008}, seed=521, duration=DURATION,
                     excitation='random', with_xdot=True)
    d = _diagnose(r, tmp_path)
    assert set(d['causes']) == {'gas_spring', 'sensor_delay'}, (d['causes'], d['unexplained'])
    assert d['sizes']['sensor_delay']['value'] == pytest.approx(0.008, rel=0.25)
    assert d['sizes']['gas_spring']['value'] == pytest.approx(-120.0, rel=0.25)
    spec = json.loads((tmp_path / 'diagnosis.json').read_text())['model']
    assert [e['name'] for e in spec['effects']] == ['gas_spring', 'sensor_delay']
    report = (tmp_path / 'report.md').read_text()
    for png in d['figures']:
        assert f'`{png.split("/")[-1]}`' in report


def test_out_of_list_effect_is_unexplained_with_where():
    r = gen.generate({'dead_band': 0.5e-3}, seed=531, duration=DURATION, excitation='sines',
                     with_xdot=True)
    d = _diagnose(r)
    assert d['cause'] == 'unexplained', d['causes']
    assert d['unexplained']['unexplained'] and d['unexplained']['where']['regime']


def test_clean_record_in_the_nominal_law_gives_none_and_no_structure():
    r = gen.generate({}, seed=541, duration=DURATION, excitation='random', with_xdot=False)
    d = _diagnose(r)
    assert d['cause'] == 'none' and d['causes'] == []
    assert not d['unexplained']['unexplained']
    assert abs(d['verdict']['excess_over_floor']) < 0.3


def test_sharp_relief_valve_with_noisy_rate_still_names_the_effect():
    """A constant relief law (force steps at zero rate) with the rate differentiated from a noisy
    stroke: the samples in the rate-noise band are not judged (errors in variables), so the
    clean part of the record decides and the inertia is named, not `unexplained`."""
    r = gen.generate({'fluid_inertia': 15.0}, seed=551, duration=DURATION, family='constant',
                     v_t=0.001, excitation='random', with_xdot=False, noise=2.0)
    d = _diagnose(r)
    assert d['cause'] == 'fluid_inertia', (d['causes'], d['unexplained'])
    assert d['sizes']['fluid_inertia']['value'] == pytest.approx(15.0, rel=0.25)
    assert not d['unexplained']['unexplained']


def test_large_series_compliance_is_not_preceded_by_a_spurious_delay():
    r = gen.generate({'series_compliance': 6.0e5}, seed=561, duration=DURATION,
                     excitation='multisine', with_xdot=True, noise=1.5)
    d = _diagnose(r)
    assert d['cause'] == 'series_compliance', (d['causes'], d['ambiguous'])
    if 'sensor_delay' in d['causes']:   # only with the pair reported ambiguous
        assert any(set(a['pair']) == {'sensor_delay', 'series_compliance'} for a in d['ambiguous'])


def test_backward_step_drops_a_pick_that_a_later_one_made_redundant():
    """Selection logic on constructed scores (truth: the numbers themselves): A enters first,
    B second; the model {B} is as good as {A, B}, so A is dropped on re-test."""
    from types import SimpleNamespace
    from panto_ros.diagnosis import selection as S

    def sc(name, rss, ms, k):
        return S.Score(name, name, SimpleNamespace(n_eff=1000.0), rss, ms, k, 50.0)
    scores = {'': sc('', 100.0, 100.0, 2), 'A': sc('A', 40.0, 40.0, 3), 'B': sc('B', 50.0, 50.0, 3),
              'AB': sc('AB', 10.0, 10.0, 4)}

    def fit_one(cur, name):
        key = ''.join(sorted(cur.model + name))
        return scores.get(key) or sc(key, 10.0, 10.0, 4)

    def fit_without(cur, name):
        key = cur.model.replace(name, '')
        return sc(key, 10.0, 10.0, 3) if key == 'B' else scores[key]
    out = S.forward(scores[''], ['A', 'B'], fit_one, lambda s: 1000.0, lambda s: 1.0,
                    lambda n, c: False, fit_without=fit_without)
    assert [r['name'] for r in out['rounds'][0] if r['accepted']] == ['A', 'B']
    assert [c['name'] for c in out['chosen']] == ['B']
    assert [c['name'] for c in out['dropped']] == ['A']
    assert out['final'].rss_train == 10.0 and out['final'].k == 3


@pytest.mark.parametrize('c2, C_scale, F_scale, n_e, noise, with_xdot, seed', [
    # a friction had taken the mean of the v^2 term in both directions and was named first
    (2.2e4, 1.1370597547793309, 1.0444395347321125, 1.012288755842761, 2.696002497084415,
     True, 381934151),
])
def test_velocity_squared_term_is_unexplained_not_a_named_effect(c2, C_scale, F_scale, n_e,
                                                                noise, with_xdot, seed):
    """A velocity-squared term (turbulent flow outside the valve laws) is in no candidate list:
    the law forms take part of it, and what they leave must be reported `unexplained`; no
    in-list effect may be named (the probe re-test drops an effect that only stood in).
    (Record 78 of the development seed 2026 of benchmarks/diagnose_accuracy.py with a larger
    c2: there the verdict's excess was within 1 % of its 30 % bar.)"""
    r = gen.generate({'velocity_squared': c2}, seed=seed, duration=DURATION, family='constant',
                     C_scale=C_scale, F_scale=F_scale, n_e=n_e, excitation='sines',
                     with_xdot=with_xdot, noise=noise)
    d = _diagnose(r)
    assert d['cause'] == 'unexplained', (d['causes'], d['unexplained'])
    assert not [c for c in d['causes'] if c in gen.IN_LIST], d['causes']
    # the friction that had stood in is listed as dropped by the probe, and said so in report.md
    dropped = d['dropped_on_retest']
    assert any('probe re-test' in g['reason'] for g in dropped), dropped
    from panto_ros.diagnosis.report import damper_report
    assert '**Dropped:** `coulomb_friction`' in damper_report(d)


# A velocity-squared term on a tanh relief law with an extension exponent < 1: the law forms
# (knee, C0, exponent) absorb most of it and the residual statistics see only a few % of the
# floor; before the probe verdict of panto_ros.diagnosis.damper.probe_verdict these records
# were reported `none` ("baseline law differs", no effect).
V2_LAW = dict(family='tanh', v_t=0.03, n_e=0.95, excitation='multisine', with_xdot=True,
              noise=2.5, C_scale=1.1, F_scale=0.95)


@pytest.mark.parametrize('seed', [601, 604])
def test_velocity_squared_absorbed_by_the_law_forms_is_still_unexplained(seed):
    c2 = 9000.0    # N s^2/m^2, 0.75x the generator's typical size
    r = gen.generate({'velocity_squared': c2}, seed=seed, duration=DURATION, **V2_LAW)
    d = _diagnose(r)
    assert d['cause'] == 'unexplained', (d['causes'], d['verdict'].get('probe'))
    assert not [c for c in d['causes'] if c in gen.IN_LIST], d['causes']
    p = d['verdict']['probe']
    assert p['accepted'], p
    # the probe is the truth's own law: sized within a factor 2 (part is shared with the forms)
    assert 0.5 * c2 <= p['c_v2_N_s2_per_m2'] <= 2.0 * c2, p
    w = d['unexplained']['where']['velocity_squared']
    assert w['c_v2_N_s2_per_m2'] == p['c_v2_N_s2_per_m2'] and w['speed_m_s'][1] > 0.05
    from panto_ros.diagnosis.report import damper_report
    assert 'xdot|xdot|' in damper_report(d)


@pytest.mark.parametrize('family, v_t, n_e, excitation, with_xdot, seed', [
    ('tanh', 0.02, 1.12, 'multisine', True, 601),
    ('min', 0.005, 0.88, 'random', False, 602),
])
def test_extension_exponent_alone_is_a_law_difference_not_velocity_squared(family, v_t, n_e,
                                                                           excitation,
                                                                           with_xdot, seed):
    """Control: an effect-free damper whose extension law is a power law (n_e != 1) is curved
    like a velocity-squared term in extension, but in extension only; it stays `none` with the
    law difference reported, and the probe is not accepted."""
    r = gen.generate({}, seed=seed, duration=DURATION, family=family, v_t=v_t, n_e=n_e,
                     excitation=excitation, with_xdot=with_xdot, noise=2.0, C_scale=0.9,
                     F_scale=1.1)
    d = _diagnose(r)
    assert d['cause'] == 'none' and d['causes'] == [], (d['causes'], d['verdict'].get('probe'))
    assert not d['verdict']['probe']['accepted'], d['verdict']['probe']
    b = d['baseline_refit']
    assert b['law_differs'] and 'extension exponent' in b['verdict']
    assert b['form']['extension_exponent'] == pytest.approx(n_e, abs=0.03)


def test_extension_exponent_into_b_c_d_is_found_not_a_gas_spring():
    """An effect-free record of the velocity-squared setting with an extension exponent of
    1.12 and strokes into b-c-d (seed 603).  At exactly n_e = 1 the exponent form is the
    project's law (a blend into b-c-d over d1), elsewhere it hands over at z0: a fit started at
    1 saw that jump, stayed at its start, and a gas spring took the misfit.  Started from a
    grid away from 1 (candidates.N_E_GRID) the exponent is found."""
    r = gen.generate({}, seed=603, duration=DURATION, **{**V2_LAW, 'n_e': 1.12})
    d = _diagnose(r)
    assert d['causes'] == [], (d['causes'], d['baseline_refit']['form'])
    assert d['baseline_refit']['form']['extension_exponent'] == pytest.approx(1.12, abs=0.03)


def test_a_friction_standing_in_for_velocity_squared_is_dropped_on_the_re_test():
    """A velocity-squared term (out of the list) at 0.75x typical on the tanh / n_e 0.95
    setting (seed 605): a 7.8 N Coulomb friction took its mean in both directions and was
    named first.  The probe re-test now uses the verdict's reference (exponent free): with the
    probe in the model the friction fails and is dropped; only `unexplained` is left."""
    c2 = 0.75 * gen.TYPICAL['velocity_squared']
    r = gen.generate({'velocity_squared': c2}, seed=605, duration=DURATION, **V2_LAW)
    d = _diagnose(r)
    assert d['causes'] == ['unexplained'], (d['causes'], d['sizes'])
    assert 'coulomb_friction' in [g['name'] for g in d['dropped_on_retest']]
    assert d['verdict']['probe']['accepted']


def test_velocity_squared_in_one_direction_only_is_no_velocity_squared_probe():
    """A quadratic rise in compression only (a relief law that keeps rising past its knee) is a
    one-directional law-form misfit: fitted with one coefficient per direction it is far from
    one coefficient in both, so the probe is not accepted (whatever the residual verdict says)."""
    c2 = 9000.0
    r = gen.generate({'velocity_squared': c2}, seed=601, duration=DURATION, **V2_LAW)
    F = r.force - np.where(r.xdot >= 0.0, c2 * r.xdot * np.abs(r.xdot), 0.0)
    d = diagnose_damper(damper_recording(r.t, r.x, F, r.xdot), None, figures=False)
    p = d['verdict']['probe']
    assert not p['accepted'], p
    assert p['split']['asymmetry_z'] >= 3.0, p
    assert 'velocity_squared' not in d['unexplained']['where']


def test_a_hand_over_at_the_zone_entry_is_set_aside_not_unexplained():
    # the generator hands the a-b law over to the orifice law as a step at b0; the project's
    # law covers the first orifice gradually.  80 entry samples carried the whole excess of
    # this effect-free record (dev seed 2027 #30): reported apart, not judged
    r = gen.generate({}, seed=252769830, duration=DURATION, excitation='random', family='tanh',
                     v_t=0.0239, C_scale=1.07, F_scale=1.153, noise=1.22, with_xdot=True)
    d = _diagnose(r)
    assert d['causes'] == [], (d['causes'], d['verdict']['where'])
    entry = d['verdict']['set_aside']['zone_entry']
    assert entry['samples'] > 10 and entry['excess'] > 5.0, entry


def test_a_bench_at_rest_gives_no_relief_force_outliers_to_judge():
    # constant relief law, rate from the stroke: at rest the derived rate crosses its 3-sigma
    # band a few times, and each sample would be a 2 F_const outlier (dev seed 2026 #23)
    r = gen.generate({}, seed=46268276, duration=DURATION, excitation='multisine',
                     family='constant', v_t=0.0011, C_scale=0.81, F_scale=0.983, n_e=0.912,
                     noise=1.67, with_xdot=False)
    d = _diagnose(r)
    assert d['causes'] == [], (d['causes'], d['verdict']['where'])
    assert d['verdict']['excess_over_floor'] < 0.3


@pytest.mark.parametrize('effects', [{}, {'fluid_inertia': 8.14}])
def test_a_regime_the_training_blocks_never_saw_is_reported_apart(effects):
    # the one stroke into b-c-d falls in held-out blocks: bcd_level stays nominal, 8 % off the
    # truth; its held-out samples judge that value, not the model (dev seed 2026 #118: the
    # effect-free record was `unexplained`, the fluid inertia ranked behind it)
    r = gen.generate(effects, seed=569578957, duration=DURATION, excitation='multisine',
                     family='min', v_t=0.0315, C_scale=0.865, F_scale=1.023, noise=2.27,
                     with_xdot=False)
    d = _diagnose(r)
    assert d['causes'] == list(effects), (d['causes'], d['verdict']['where'])
    aside = d['verdict']['set_aside']['not_fitted:bcd_level']
    assert aside['samples'] > 100 and aside['excess'] > 0.5, aside
    assert d['baseline_refit']['samples']['bcd_level'] < 50
    from panto_ros.diagnosis.report import damper_report
    assert 'not_fitted:bcd_level' in damper_report(d)


def test_seal_friction_behind_a_sharp_relief_law_is_not_a_pulling_gas_spring():
    # behind a relief law that absorbs the compression side, friction is +F_fric in
    # extension -- what a gas spring would be only if it pulled the rod in (blind seed 2029
    # #96: named gas_spring).  A gas pushes the rod out: F_gas0 <= 0
    r = gen.generate({'coulomb_friction': 44.0}, seed=1012883624, duration=DURATION,
                     excitation='multisine', family='tanh', v_t=0.00307, C_scale=1.239,
                     F_scale=1.18, noise=2.1, with_xdot=False)
    d = _diagnose(r)
    assert d['causes'] == ['coulomb_friction'], (d['causes'], d['ambiguous'])
    assert d['sizes']['coulomb_friction']['value'] == pytest.approx(44.0, rel=0.25)
    assert all(c['size'] <= 0.0 for c in d['ranking'] if c['name'] == 'gas_spring')


def test_a_sub_sample_delay_behind_a_sharp_knee_is_no_effect():
    # read between samples, the delayed inputs average the rate noise that a 1.3 mm/s knee
    # turns into force: the noise floor must average it alike (blind seed 2031 #32: a 0.28 ms
    # sensor_delay on an effect-free record)
    r = gen.generate({}, seed=166497748, duration=DURATION, excitation='random', family='min',
                     v_t=0.00127, C_scale=0.771, F_scale=1.117, noise=2.57, with_xdot=True)
    d = _diagnose(r)
    assert d['causes'] == [], (d['causes'], d['sizes'])


@pytest.mark.parametrize('effects, kw', [
    # blind seed 2031 #138: a 15 kg inertia at 24 % of the explainable residual (need 25 %)
    ({'fluid_inertia': 15.1}, dict(seed=853022163, excitation='multisine', v_t=0.00297,
                                   C_scale=0.969, F_scale=1.209, noise=2.81, with_xdot=False)),
    # blind seed 2033 #126: a 34 N friction at 24.9 %, and a "gas" of preload 0 beside it
    ({'coulomb_friction': 33.9}, dict(seed=527038102, excitation='sines', v_t=0.00199,
                                      C_scale=0.985, F_scale=1.231, n_e=1.121, noise=1.04,
                                      with_xdot=True)),
])
def test_a_sharp_knee_leaves_its_slow_samples_out_of_the_selection(effects, kw):
    # a 2-3 mm/s relief knee turns the rate noise into F_const / v_t of force noise per sample
    # on its slope: heavy-tailed, it inflated the explainable residual that the effect's share
    # is measured against
    r = gen.generate(effects, duration=DURATION, family='min', **kw)
    d = _diagnose(r)
    assert d['causes'] == list(effects), (d['causes'], d['verdict']['where'])
    (e, size), = effects.items()
    assert d['sizes'][e]['value'] == pytest.approx(size, rel=0.25)
    assert d['noise']['sharp_knee']['samples'] > 100
    assert d['verdict']['set_aside']['sharp_knee']['samples'] > 0
