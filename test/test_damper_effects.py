"""Damper effects: each against an independent reference (analytic solution, hand formula, or
the scalar laws of panto_ros.model.damper), replay == step loop, and the model-file round trip."""
from __future__ import annotations

import math

import numpy as np
import pytest

from panto_ros.errors import ParameterError, ScenarioError
from panto_ros.model.damper import FullDamper, LinearDamper, SimplifiedDamper, make_damper, stage_bounds
from panto_ros.model.damper_effects import (EFFECTS, BaseLaw, build_extended, load_model_file,
                                            model_spec, replay, write_model_file)
from panto_ros.model.params import load_params


@pytest.fixture(scope='module')
def params():
    return load_params()


def _sine(f_hz, X=0.005, T=3.0, dt=1e-3, x0=0.0):
    t = np.arange(0.0, T, dt)
    w = 2 * math.pi * f_hz
    return t, x0 + X * np.sin(w * t), X * w * np.cos(w * t), -X * w * w * np.sin(w * t)


# -- the vectorised base laws against the scalar models of damper.py ---------------------------
@pytest.mark.parametrize('law', ['tanh', 'min', 'constant'])
@pytest.mark.parametrize('case', [1, 2, 3])
def test_vectorised_simplified_law_equals_scalar_model(params, law, case):
    p = params.replace(**{'damper.compression_law': law})
    model = SimplifiedDamper(p.damper, p.damper.cases[case])
    bl, theta = BaseLaw.of_model(model)
    rng = np.random.default_rng(case)
    x = rng.uniform(-0.07, 0.07, 4000)
    v = rng.uniform(-0.3, 0.3, 4000)
    ref = np.array([model.force(a, b) for a, b in zip(x, v)])
    np.testing.assert_allclose(bl.force(theta, x, v), ref, rtol=1e-12, atol=1e-9)
    sc = np.array([bl.scalar(theta, a, b)[0] for a, b in zip(x, v)])
    np.testing.assert_allclose(sc, ref, rtol=1e-12, atol=1e-9)


def test_vectorised_full_and_linear_laws_equal_scalar_models(params):
    rng = np.random.default_rng(7)
    x = rng.uniform(-0.07, 0.07, 3000)
    v = rng.uniform(-0.3, 0.3, 3000)
    for model in (FullDamper(params.damper, params.damper.cases[2]), LinearDamper(9500.0)):
        bl, theta = BaseLaw.of_model(model)
        ref = np.array([model.force(a, b) for a, b in zip(x, v)])
        np.testing.assert_allclose(bl.force(theta, x, v), ref, rtol=1e-12, atol=1e-9)


@pytest.mark.parametrize('kind', ['simplified', 'full'])
def test_slope_is_the_derivative_of_the_force(params, kind):
    bl = BaseLaw(kind, params.damper)
    theta = (9500.0, 480.0, 1.0)
    b = stage_bounds(params.damper)
    x = np.array([0.0, 0.02, 0.5 * (b[0] + b[1]), 0.5 * (b[3] + b[4]), 0.0, 0.05])
    v = np.array([0.03, 0.1, 0.05, 0.02, -0.02, -0.08])
    h = 1e-7
    num = (bl.force(theta, x, v + h) - bl.force(theta, x, v - h)) / (2 * h)
    np.testing.assert_allclose(bl.slope(theta, x, v), num, rtol=1e-5)
    sc = np.array([bl.scalar(theta, a, c)[1] for a, c in zip(x, v)])
    np.testing.assert_allclose(sc, num, rtol=1e-5)


# -- effects against analytic references ------------------------------------------------------
@pytest.mark.parametrize('k_s', [5e5, 2e6])
@pytest.mark.parametrize('f_hz', [1.0, 5.0, 10.0])
def test_series_compliance_matches_the_maxwell_element(k_s, f_hz):
    """Linear damper C in series with a spring k: F/X = i w C k / (k + i w C) in steady state."""
    C = 9500.0
    model = EFFECTS['series_compliance'].wrap(LinearDamper(C), {'k_s': k_s})
    t, x, v, _ = _sine(f_hz, T=3.0)
    F = replay(model, t, x, v)
    w = 2 * math.pi * f_hz
    Z = 1j * w * C * k_s / (k_s + 1j * w * C)
    F_ref = np.imag(Z * 0.005 * np.exp(1j * w * t))
    late = t > 1.5     # the start transient decays with C/k_s < 20 ms
    assert np.max(np.abs(F - F_ref)[late]) < 2e-3 * np.max(np.abs(F_ref))
    # the hysteresis loop: energy per cycle pi X^2 Im(Z), less than the rigid damper's
    assert np.imag(Z) < C * w


def test_series_compliance_shows_hysteresis_and_tends_to_the_base(params):
    base = make_damper('simplified', params)
    t, x, v, _ = _sine(2.0, X=0.01)
    F_b = replay(base, t, x, v)
    stiff = replay(EFFECTS['series_compliance'].wrap(base, {'k_s': 1e9}), t, x, v)
    soft = replay(EFFECTS['series_compliance'].wrap(base, {'k_s': 5e5}), t, x, v)
    late = t > 1.0
    assert np.max(np.abs(stiff - F_b)[late]) < 2e-3 * np.max(np.abs(F_b))
    # the soft spring dissipates less per cycle (force lags the stroke)
    work = lambda F: float(np.sum((F * v)[late]) * 1e-3)  # noqa: E731
    assert work(soft) < 0.97 * work(F_b)


def test_sensor_delay_is_a_pure_time_shift():
    C = 8000.0
    tau = 0.0074  # not a multiple of the sample interval: exercises the interpolation
    model = EFFECTS['sensor_delay'].wrap(LinearDamper(C), {'tau_s': tau})
    t, x, v, _ = _sine(3.0)
    F = replay(model, t, x, v)
    w = 2 * math.pi * 3.0
    ref = C * 0.005 * w * np.cos(w * (t - tau))
    late = t > tau + 1e-3
    # linear interpolation error of a sinusoid: (w dt)^2 / 8 of the amplitude
    assert np.max(np.abs(F - ref)[late]) < 1.1 * (w * 1e-3) ** 2 / 8 * C * 0.005 * w + 1e-9
    assert F[0] == pytest.approx(C * 0.005 * w)   # before t0 + tau the first value is held


def test_fluid_inertia_adds_mass_times_acceleration():
    C, m_f, dt = 9000.0, 25.0, 1e-3
    model = EFFECTS['fluid_inertia'].wrap(LinearDamper(C), {'m_f': m_f})
    t, x, v, a = _sine(8.0, dt=dt)
    F = replay(model, t, x, v)
    ref = C * v + m_f * a
    w = 2 * math.pi * 8.0
    # backward difference: a at t - dt/2, error about m_f X w^3 dt / 2
    bound = m_f * 0.005 * w ** 3 * dt / 2 * 1.1
    assert np.max(np.abs(F - ref)[1:]) < bound
    assert bound < 0.2 * m_f * 0.005 * w * w     # the effect itself is far larger
    assert F[0] == pytest.approx(C * v[0])          # no acceleration known at the first sample


def test_coulomb_friction_and_gas_spring_by_hand(params):
    base = make_damper('simplified', params)
    C0 = params.damper.cases[2].C0
    fr = EFFECTS['coulomb_friction'].wrap(base, {'F_fric': 40.0, 'v_eps': 0.002})
    assert fr.force(0.0, 0.05) == pytest.approx(C0 * 0.05 + 40.0 * math.tanh(25.0))
    assert fr.force(0.0, 0.001) == pytest.approx(C0 * 0.001 + 40.0 * math.tanh(0.5))
    gas = EFFECTS['gas_spring'].wrap(base, {'F_gas0': -120.0, 'k_gas': 2000.0})
    assert gas.force(-0.03, 0.0) == pytest.approx(-120.0 - 60.0)    # rod in: pushes harder
    assert gas.force(0.02, 0.01) == pytest.approx(C0 * 0.01 - 120.0 + 40.0)


def test_temperature_scales_only_the_viscous_laws(params):
    dp = params.damper
    base = make_damper('simplified', params)
    model = EFFECTS['temperature_viscosity'].wrap(base, {'b': 0.02})
    C0, F_const = dp.cases[2].C0, dp.cases[2].F_const
    f = math.exp(-0.02 * (-20.0 - 20.0))
    assert model.force(0.0, 0.03, 20.0) == pytest.approx(C0 * 0.03)
    assert model.force(0.0, 0.03, -20.0) == pytest.approx(f * C0 * 0.03)
    assert model.force(0.0, 0.03, None) == pytest.approx(C0 * 0.03)        # unknown T: T_ref
    x_bcd = 0.5 * sum(stage_bounds(dp)[:2])
    assert model.force(x_bcd, 0.03, -20.0) == pytest.approx(base.force(x_bcd, 0.03))
    # the viscous compression slope F_const / v_t scales, the relief level F_const does not
    v_t = dp.compression_v_t
    assert model.force(0.0, -0.01, -20.0) == pytest.approx(-F_const * math.tanh(f * 0.01 / v_t))
    assert model.force(0.0, -1.0, -20.0) == pytest.approx(-F_const, rel=1e-6)   # relief level kept


# -- replay == step loop, closed loop ---------------------------------------------------------
_EXAMPLES = {
    'coulomb_friction': {'F_fric': 30.0, 'v_eps': 0.003},
    'series_compliance': {'k_s': 8e5},
    'fluid_inertia': {'m_f': 12.0},
    'sensor_delay': {'tau_s': 0.0043},
    'gas_spring': {'F_gas0': -80.0, 'k_gas': 1500.0},
    'temperature_viscosity': {'b': 0.015},
}


def test_every_registered_effect_has_an_example():
    assert set(_EXAMPLES) == set(EFFECTS)


@pytest.mark.parametrize('name', sorted(_EXAMPLES))
def test_replay_equals_the_step_loop(params, name):
    model = EFFECTS[name].wrap(make_damper('simplified', params), _EXAMPLES[name])
    rng = np.random.default_rng(3)
    t = np.cumsum(rng.uniform(0.9e-3, 1.1e-3, 3000))      # jittered sampling
    x = 0.03 * np.sin(2 * math.pi * 1.3 * t) + 0.02 * np.sin(2 * math.pi * 0.3 * t)
    v = np.gradient(x, t)
    T = np.linspace(-10.0, 35.0, t.size)
    F_vec = replay(model, t, x, v, T)
    model.reset()
    F_loop = np.array([model.step(t[i], x[i], v[i], T[i]) for i in range(t.size)])
    np.testing.assert_allclose(F_vec, F_loop, rtol=1e-10, atol=1e-8)
    assert np.all(np.isfinite(F_vec))
    # the effect changes the force (the example sizes are not negligible)
    F_base = replay(make_damper('simplified', params), t, x, v, T)
    assert np.max(np.abs(F_vec - F_base)) > 5.0


@pytest.fixture(scope='module')
def lowering(params):
    from panto_ros.sim.runner import run
    from panto_ros.sim.scenarios import build
    setup = build('lowering', params, duration=1.0)
    return setup, run(setup, 'simplified')


@pytest.mark.parametrize('name', sorted(_EXAMPLES))
def test_extended_model_file_runs_in_the_closed_loop(lowering, tmp_path, name):
    from panto_ros.sim.runner import run
    path = write_model_file(tmp_path / 'model.yaml',
                            model_spec('simplified', 2, {'C0': 9400.0},
                                       [{'name': name, **_EXAMPLES[name]}]))
    setup, ref = lowering
    res = run(setup, str(path))
    assert np.all(np.isfinite(res.series['F_d']))
    assert res.damper.describe()['effect']['name'] == name
    assert not np.allclose(res.series['F_d'], ref.series['F_d'])


# -- model files ------------------------------------------------------------------------------
@pytest.mark.parametrize('suffix', ['.yaml', '.json'])
def test_model_file_round_trips_through_make_damper(params, tmp_path, suffix):
    spec = model_spec('simplified', 2, {'C0': 9100.0, 'F_const': 470.0, 'bcd_level': 1.1},
                      [{'name': 'coulomb_friction', 'F_fric': 25.0, 'v_eps': 0.002}])
    path = write_model_file(tmp_path / f'm{suffix}', spec)
    assert load_model_file(path) == spec
    from_file = make_damper(str(path), params)
    direct = EFFECTS['coulomb_friction'].wrap(
        SimplifiedDamper(params.damper, type(params.damper.cases[2])(9100.0, 470.0, 1.1)),
        {'F_fric': 25.0, 'v_eps': 0.002})
    for x, v in ((0.0, 0.04), (0.05, 0.02), (0.0, -0.03)):
        assert from_file.force(x, v) == pytest.approx(direct.force(x, v), rel=1e-12)
    assert build_extended(spec, params).force(0.0, 0.04) == pytest.approx(from_file.force(0.0, 0.04))


def test_bad_effect_parameters_are_refused_by_name(params):
    base = make_damper('simplified', params)
    with pytest.raises(ParameterError, match='effects.series_compliance.k_s'):
        EFFECTS['series_compliance'].wrap(base, {'k_s': -1.0})
    with pytest.raises(ParameterError, match='effects.coulomb_friction.F_fric.*missing'):
        EFFECTS['coulomb_friction'].wrap(base, {})
    with pytest.raises(ParameterError, match='effects.gas_spring.k_spring'):
        EFFECTS['gas_spring'].wrap(base, {'F_gas0': 1.0, 'k_gas': 1.0, 'k_spring': 2.0})
    with pytest.raises(ParameterError, match='effects.sensor_delay.tau_s'):
        EFFECTS['sensor_delay'].wrap(base, {'tau_s': float('nan')})
    with pytest.raises(ScenarioError, match='unknown damper effect'):
        build_extended({'base': 'simplified', 'effects': [{'name': 'magic'}]}, params)
    delayed = EFFECTS['sensor_delay'].wrap(base, {'tau_s': 0.01})
    with pytest.raises(ScenarioError, match='stateful'):
        EFFECTS['series_compliance'].wrap(delayed, {'k_s': 1e6})
    fr = EFFECTS['coulomb_friction'].wrap(base, {'F_fric': 1.0})
    with pytest.raises(ScenarioError, match='first'):
        EFFECTS['temperature_viscosity'].wrap(fr, {'b': 0.01})


def test_effect_descriptions_are_complete():
    for name, eff in EFFECTS.items():
        assert eff.SIZE in eff.PARAMS, name
        assert eff.equation and eff.kind in ('physical', 'measurement')
        for k, s in {**eff.PARAMS, **eff.fit_specs()}.items():
            assert s.unit and s.source and s.lower < s.upper, (name, k)
            assert s.lower <= s.initial <= s.upper, (name, k)
        for k in eff.NULL:
            assert k in eff.fit_specs(), (name, k)
