"""The batch stepper (sim/batch.py) against its truth, the scalar CoupledStepper run case by case."""
from __future__ import annotations

import math

import numpy as np
import pytest

from panto_ros.errors import ModelError
from panto_ros.model.damper import SimplifiedDamper, make_damper
from panto_ros.model.params import load_params
from panto_ros.sim.batch import BatchStepper, array_law, run_batch
from panto_ros.sim.runner import run
from panto_ros.sim.scenarios import build
from panto_ros.sim.stepper import CoupledStepper

TOL = 1e-9


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    """Largest difference relative to the field's largest magnitude."""
    scale = max(float(np.max(np.abs(b))), 1e-300)
    return float(np.max(np.abs(a - b))) / scale


def _cases(scenario: str):
    """Mixed cases of one scenario: damper cases, C0, F_const, b-c-d level and speed differ."""
    base = load_params()
    out = []
    for case, c0, fc, lvl, v in ((1, 15570.0, 927.7, 3.2, 250.0), (2, 9000.0, 480.0, 1.0, 200.0),
                                 (3, 4000.0, 31.0, 0.32, 120.0), (2, 6000.0, 200.0, 2.0, 300.0)):
        p = base.replace(**{'damper.case': case, f'damper.cases.{case}.C0': c0,
                            f'damper.cases.{case}.F_const': fc, f'damper.cases.{case}.bcd_level': lvl})
        out.append((p, v))
    return out


DURATION = {'operating': 1.0, 'raising': 1.5, 'lowering': 2.0, 'force_pulse': 0.7,
            'displacement_pulse': 0.7}


@pytest.mark.parametrize('damper', ['simplified', 'full', 'linear'])
@pytest.mark.parametrize('scenario', sorted(DURATION))
def test_every_case_of_a_batch_equals_its_scalar_run(scenario, damper):
    setups = [build(scenario, p, speed_kmh=v if scenario == 'operating' else None,
                    duration=DURATION[scenario]) for p, v in _cases(scenario)]
    b = run_batch(setups, [damper] * len(setups), compiled=False)    # the numpy path
    assert b.path == 'numpy'
    worst = 0.0
    for j, st in enumerate(setups):
        r = run(st, damper, coupling='sampled')         # the coupling the batch integrates
        s = b.series(j)
        assert set(s) == set(r.series)
        for k in r.series:
            worst = max(worst, _rel(s[k], r[k]))
    assert worst <= TOL, worst


def test_lowering_crosses_the_shielding_zone_and_hits_the_stop_equal_to_scalar():
    p = load_params(case=1)
    setups = [build('lowering', p, duration=3.0)]
    b = run_batch(setups)
    r = run(setups[0], coupling='sampled')
    zone_start = p.damper.s_a / 2.0 - p.damper.s1
    x = b.field('x')[:, 0]
    assert x.max() > zone_start + p.damper.ds1 + p.damper.ds2          # several stages covered
    assert b.field('y_e')[:, 0].min() < p.base_stop.y_stop            # the base stop acted
    for k in ('x', 'F_d', 'y_e', 'y_e_ddot'):
        assert _rel(b.field(k)[:, 0], r[k]) <= TOL


def test_loss_of_contact_is_the_scalar_ones():
    """A large wire lift and a high speed with a weak damper lose contact; the batch agrees."""
    p = load_params(case=3)
    lift = build('displacement_pulse', p, duration=1.0)
    lift.model.dy_c = lambda t: 0.05 if 0.5 <= t < 0.55 else 0.0      # 50 mm for 50 ms
    lift.model._rhs = lift.model._make_rhs()
    lift.model._out = lift.model._make_out()
    fast = build('operating', p, speed_kmh=400.0, duration=1.0)
    b = run_batch([lift, fast])
    for j, st in enumerate((lift, fast)):
        r = run(st, coupling='sampled')
        F = b.field('F_c')[:, j]
        assert np.array_equal(F == 0.0, r['F_c'] == 0.0)
        assert _rel(F, r['F_c']) <= TOL
    assert np.count_nonzero(b.field('F_c')[:, 0] == 0.0) > 10


def test_a_batch_of_one_steps_as_the_coupled_stepper():
    """The step API: read kinematics, apply the held inputs, step -- as sim_node drives it."""
    p = load_params(case=2)
    st = build('raising', p, duration=1.0)
    damper = make_damper(None, p)
    one = CoupledStepper(st.model, st.y0)
    bat = BatchStepper([st.model], [st.y0])
    for _ in range(1000):
        t = one.t
        assert bat.t == t
        s1, sd1, x1, xd1 = one.damper_kinematics()
        s2, sd2, x2, xd2 = bat.damper_kinematics()
        assert (s2[0], sd2[0], x2[0], xd2[0]) == (s1, sd1, x1, xd1)
        F = damper.force(x1, xd1)
        k = st.catenary.k_c(t)
        one.step(F, k)
        bat.step(np.array([F]), np.array([k]))
    assert np.max(np.abs(bat.y[:, 0] - np.array(one.y)) / (np.abs(one.y) + 1e-12)) <= TOL


def test_look_up_outside_the_table_is_the_exact_evaluation():
    p = load_params()
    st = build('operating', p, duration=0.01)
    bat = BatchStepper([st.model] * 3, [st.y0] * 3)
    tab = st.model._table
    alpha = np.array([tab.a0 - 0.01, 0.5 * (tab.a0 + tab.a1), tab.a1 + 0.01])
    q = bat.lookup(alpha)
    for j, a in enumerate(alpha):
        want = st.model.lookup(float(a)) + (st.model.dk4(float(a)),)
        np.testing.assert_allclose(q[:, j], want, rtol=1e-13, atol=0.0)


def test_a_non_finite_input_is_refused_naming_the_case_and_keeps_the_state():
    p = load_params()
    st = build('operating', p, duration=0.01)
    bat = BatchStepper([st.model] * 3, [st.y0] * 3)
    y = bat.y.copy()
    with pytest.raises(ModelError, match=r'case\(s\) \[1\]'):
        bat.step(np.array([0.0, math.nan, 0.0]), np.full(3, 1e4))
    assert np.array_equal(bat.y, y) and bat.n == 0


def test_array_damper_laws_equal_the_scalar_laws_across_every_stage():
    """array_law (damper.py's array functions, one value per case) against each model's scalar
    force, through every stage bound and the orifice-covering bands, for each covering and law."""
    base = load_params()
    for over in ({}, {'damper.covering': 'step'}, {'damper.compression_law': 'min'},
                 {'damper.compression_law': 'tanh_c0'}, {'damper.full_ab': 'fit'}):
        p = base.replace(**over) if over else base
        for name in ('simplified', 'full', 'linear'):
            models = [make_damper(name, p, case=c) for c in (1, 2, 3)]
            law = array_law(models)
            assert law is not None
            for xv in np.linspace(-0.07, 0.07, 57):
                for vv in (-0.8, -0.01, -1e-9, 0.0, 1e-9, 0.02, 0.9):
                    got = law(np.full(3, xv), np.full(3, vv))
                    want = [m.force(xv, vv) for m in models]
                    np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-300)


def test_a_model_without_an_array_form_is_called_per_case():
    """A subclass that changes the law has no array form: the batch calls its scalar force per
    case and stays equal to the scalar run."""
    class Changed(SimplifiedDamper):
        def force(self, x, xdot, temperature_c=None):
            return super().force(x, xdot, temperature_c) * (1.0 + 0.1 * math.tanh(x))

    p = load_params(case=2)
    m = Changed(p.damper, p.damper.cases[2])
    assert array_law([m]) is None
    assert array_law([make_damper('simplified', p), make_damper('full', p)]) is None
    st = build('lowering', p, duration=1.0)
    b = run_batch([st], [m])
    assert _rel(b.field('F_d')[:, 0], run(st, m, coupling='sampled')['F_d']) <= TOL


@pytest.mark.parametrize('damper', ['simplified', 'full', 'linear'])
@pytest.mark.parametrize('scenario', ['raising', 'lowering'])
def test_internal_coupling_batch_equals_the_scalar_internal_run(scenario, damper):
    """coupling='internal' (damper and k_c at every stage, sub-steps near the base stop, only in
    the cases near it) against the scalar runner with the same coupling; 'auto' resolves to it."""
    setups = [build(scenario, p, duration=DURATION[scenario]) for p, _ in _cases(scenario)]
    b = run_batch(setups, [damper] * len(setups), coupling='auto', compiled=False)    # numpy path
    assert b.coupling == 'internal' and b.path == 'numpy'
    worst = 0.0
    for j, st in enumerate(setups):
        r = run(st, damper, coupling='internal')
        s = b.series(j)
        for k in r.series:
            worst = max(worst, _rel(s[k], r[k]))
    assert worst <= TOL, worst
    if scenario == 'lowering':          # the base stop acted (so the sub-steps were exercised)
        assert (b.field('y_e') < setups[0].params.base_stop.y_stop).any()


def test_internal_batch_differs_from_sampled_where_the_scalar_runs_do():
    """The two couplings really differ (the comparison above is not vacuous)."""
    p = load_params(case=1)
    st = build('lowering', p, duration=2.0)
    bi, bs = run_batch([st], coupling='internal'), run_batch([st], coupling='sampled')
    ri, rs = run(st, coupling='internal'), run(st, coupling='sampled')
    assert _rel(bi.field('y_e_ddot')[:, 0], bs.field('y_e_ddot')[:, 0]) > 1e-3
    assert _rel(bi.field('y_e_ddot')[:, 0], ri['y_e_ddot']) <= TOL
    assert _rel(bs.field('y_e_ddot')[:, 0], rs['y_e_ddot']) <= TOL


def test_a_batch_refuses_mixed_couplings():
    """'auto' is internal for lowering and sampled for operating: one batch cannot hold both."""
    p = load_params(case=2)
    with pytest.raises(ValueError, match=r'one coupling.*internal \(case\(s\) \[1\]\)'):
        run_batch([build('operating', p, duration=0.1), build('lowering', p, duration=0.1)],
                  coupling='auto')
    with pytest.raises(ValueError, match='substeps'):
        run_batch([build('lowering', p, duration=0.1)], coupling='internal', substeps=0)


def test_reproduce_batches_give_the_runs_of_one_by_one(monkeypatch):
    """panto reproduce's batched worker against its one-by-one worker (series and metrics)."""
    from panto_ros.studies.reproduce import run_item, run_items
    from panto_ros.studies import sweep
    monkeypatch.setattr(sweep, 'BATCH_MIN', 1)
    monkeypatch.setattr(sweep, 'BATCH_MIN_INTERNAL', 1)
    from panto_ros.studies.sweep import make_case
    items = [{'key': f'low/{c}', 'case': make_case('lowering', case=c, duration=1.2)} for c in (1, 2, 3)]
    batched = run_items(items)
    for it, b in zip(items, batched):
        a = run_item(it)
        assert a['key'] == b['key'] and set(a['series']) == set(b['series'])
        for k in a['series']:
            np.testing.assert_allclose(b['series'][k], a['series'][k], rtol=1e-6, atol=0.0)
        for k, v in a['metrics']['lowering'].items():
            assert b['metrics']['lowering'][k] == pytest.approx(v, rel=1e-9, nan_ok=True)
        for k, v in a['metrics']['spectra']['F_c'].items():
            assert b['metrics']['spectra']['F_c'][k] == pytest.approx(v, rel=1e-9)
