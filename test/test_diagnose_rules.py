"""Rules of the damper diagnosis on constructed inputs (truth: the constructed numbers).

* forward selection picks a baseline form before an effect and never drops the form on
  re-test (baseline structure before effects);
* the train / held-out split puts a short excursion into b-c-d in both sets;
* only samples whose direction of motion the record resolves are judged (none of a bench at
  rest).
"""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from panto_ros.diagnosis import selection as S


def _sc(name, rss, ms, k):
    return S.Score(name, name, SimpleNamespace(n_eff=1000.0), rss, ms, k, 50.0)


def test_a_form_enters_before_a_larger_effect_and_is_kept():
    """Round 1: the effect E drops the held-out error more (60) than the form F (40); with the
    form priority F enters first.  With F in, E still improves the model and enters; the model
    {E} alone is as good as {F, E} (E imitates the form): the backward step would drop F, but a
    form is kept."""
    scores = {'': _sc('', 100.0, 100.0, 2), 'F': _sc('F', 60.0, 60.0, 3),
              'E': _sc('E', 40.0, 40.0, 3), 'EF': _sc('EF', 10.0, 10.0, 4)}

    def fit_one(cur, name):
        key = ''.join(sorted(cur.model + name))
        return scores.get(key) or _sc(key, 10.0, 10.0, 4)

    def fit_without(cur, name):
        key = cur.model.replace(name, '')
        return _sc(key, 10.0, 10.0, 3) if key == 'E' else scores[key]

    def run(**kw):
        return S.forward(scores[''], ['F', 'E'], fit_one, lambda s: 1000.0, lambda s: 1.0,
                         lambda n, c: False, fit_without=fit_without, **kw)
    plain = run()
    # without the rule E enters first, F second, and the re-test drops F as redundant
    assert [c['name'] for c in plain['chosen']] == ['E']
    assert plain['rounds'][0][0]['accepted'] and plain['rounds'][0][1]['accepted']
    ordered = run(priority=lambda n: 0 if n == 'F' else 1, keep=lambda n: n == 'F')
    assert [c['name'] for c in ordered['chosen']] == ['F', 'E']
    assert ordered['dropped'] == [] and ordered['final'].model == 'EF'
    # without ``keep`` the redundant form goes on re-test
    loose = run(priority=lambda n: 0 if n == 'F' else 1)
    assert [c['name'] for c in loose['chosen']] == ['E']
    assert [c['name'] for c in loose['dropped']] == ['F']


def test_split_offset_puts_a_short_bcd_excursion_in_both_sets():
    """20 s at 1 kHz, 0.667 s blocks: the only excursion above z0 covers blocks 0 and 1.  The
    default offset (2) holds neither out; the balanced split must put b-c-d samples in both
    sets, and a record without b-c-d must still split."""
    from panto_ros.diagnosis.damper import balanced_split
    from panto_ros.analysis.fitting import block_split
    t = np.arange(20000) / 1000.0
    v = 0.05 * np.sign(np.sin(2 * np.pi * 1.0 * t) + 1e-9)
    z0 = 0.024
    x = np.where(t < 4 / 3, z0 + 0.01, 0.0)
    sig = SimpleNamespace(t=t, x=x, v=v)
    law = SimpleNamespace(z0=z0)
    tr, he = balanced_split(sig, law)
    bcd = x >= z0
    assert np.any(bcd & tr) and np.any(bcd & he)
    assert (tr ^ he).all()
    # the default split would keep every b-c-d sample out of the held-out set
    _, he2 = block_split(t)
    assert not np.any(bcd & he2)
    sig0 = SimpleNamespace(t=t, x=np.zeros_like(t), v=v)
    tr0, he0 = balanced_split(sig0, law)
    assert tr0.any() and he0.any()


def test_a_drop_that_is_only_less_noise_through_the_model_is_no_effect():
    """The held-out mean square of a model holds the input noise it passes into its prediction
    (its floor).  A candidate whose drop equals the fall of its own floor -- it only filters the
    noise, e.g. a stiff series spring low-passing a sharp relief knee -- is not accepted; the
    same drop with the floor unchanged is."""
    ref = S.Score('ref', 'ref', SimpleNamespace(n_eff=1000.0), 1.0e5, 64.0, 3, 50.0)
    floor = 56.0                                   # ref's floor [N^2]: explainable 8 N^2
    same_floor = S.Score('c', 'c', None, 0.8e5, 55.5, 4, 9.0, floor_ms=floor)
    quieter = S.Score('c', 'c', None, 0.8e5, 55.5, 4, 9.0, floor_ms=floor - 8.0)
    unknown = S.Score('c', 'c', None, 0.8e5, 55.5, 4, 9.0)
    assert S.test(ref, same_floor, 1000.0, floor)['accepted']
    assert S.test(ref, unknown, 1000.0, floor)['accepted']
    t = S.test(ref, quieter, 1000.0, floor)
    assert not t['accepted'] and t['noise_drop_N2'] == 8.0
    assert 'less noise through the model' in t['reason'] and t['reason'].count('; ') == 0


def test_direction_known_keeps_motion_and_drops_a_bench_at_rest():
    # 6 s at rest, then 6 s of a 1 Hz, 10 mm stroke; rate measured with white noise.  The truth
    # (at rest or moving) is known by construction, apart from the code under test
    from panto_ros.analysis.recording import damper_recording
    from panto_ros.diagnosis import noise
    from panto_ros.diagnosis.signals import prepare_signals
    rng = np.random.default_rng(31)
    t = np.arange(12000) * 1e-3
    moving = t >= 6.0
    x_true = np.where(moving, 0.01 * np.sin(2 * np.pi * (t - 6.0)), 0.0)
    v_true = np.where(moving, 0.02 * np.pi * np.cos(2 * np.pi * (t - 6.0)), 0.0)
    x = x_true + rng.normal(0, 3e-6, t.size)
    v = v_true + rng.normal(0, 1e-4, t.size)
    F = 9500.0 * v_true + rng.normal(0, 3.0, t.size)
    sig, info = prepare_signals(damper_recording(t, x, F, v))
    nzs = noise.input_noise(sig, info, noise.estimate(sig, info))
    keep, band = noise.direction_known(sig, info, nzs, 3.0)
    rest = ~moving
    # the rate band alone lets rest samples through (what the second test is for) ...
    assert np.sum(rest & (np.abs(sig.v) >= band['rate_band_m_s'])) >= 5
    # ... with the wide derivative's agreement none is left
    assert np.sum(keep & rest) == 0
    fast = moving & (np.abs(v_true) > 0.01)
    assert np.mean(keep[fast]) > 0.99


def test_the_exponent_and_covering_forms_hand_over_like_the_project_law():
    # at n_e -> 1 and w_cov -> 0 a form is the project's simplified law (panto_ros.model's
    # simplified_force, another implementation): no jump at the zone entry for a fit to see
    from panto_ros.diagnosis import forms
    from panto_ros.model.params import load_params
    law = forms.Law('simplified', load_params(), 2)
    x = np.linspace(law.z0 - 2e-3, law.z0 + 2e-3, 801)
    v = np.full_like(x, 0.06)
    vals = {'C0': 9500.0, 'F_const': 480.0, 'bcd_level': 1.0, 'v_t': 0.02}
    nominal = law.force('tanh', vals, x, v)
    near_one = law.force('tanh', {**vals, 'n_e': 1.0 + 1e-9}, x, v)
    assert np.max(np.abs(near_one - nominal)) < 1e-4 * np.max(np.abs(nominal))
    # the covering form's hand-over follows its own first orifice: at the full width d1 it
    # spans the same stroke as the project's circular covering, and it is continuous
    cov = law.force('tanh', {**vals, 'w_cov': law.bl.table.d1}, x, v)
    assert np.max(np.abs(np.diff(cov))) < 0.05 * np.max(np.abs(cov))
    assert np.max(np.abs(np.diff(near_one))) < 0.05 * np.max(np.abs(near_one))
