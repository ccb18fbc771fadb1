"""The output-error series spring (panto_ros.diagnosis.series) against the physics.

A linear damper C behind a spring k_s is a Maxwell element, F + (C / k_s) Fdot = C xdot, whose
steady sine response is known in closed form; on a constant relief law the damper stalls at a
reversal and the force follows the spring, dF/dx = k_s, until it reaches the relief level.
The diagnosis test uses the independent generator (test/_indep_damper.py).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from panto_ros.diagnosis import candidates as C
from panto_ros.diagnosis import forms, series
from panto_ros.model.params import load_params


@pytest.fixture(scope='module')
def law():
    return forms.Law('simplified', load_params(), 2)


@pytest.fixture
def output_error(monkeypatch):
    """The output-error spring (candidates.SERIES_OUTPUT_ERROR, the default since the fifth
    round; PANTO_DIAGNOSE_SERIES_OE=0 turns it off): these tests need it on."""
    monkeypatch.setattr(C, 'SERIES_OUTPUT_ERROR', True)


def _sim(law, family, vals, x, dt, sub=series.SUBSTEPS, F0=0.0):
    tabs = series.Tables(law, x)
    return series.force(law, tabs, family, vals, False, False, ('series_compliance',), x, dt,
                        F0, sub=sub)


def test_linear_damper_behind_a_spring_is_the_maxwell_response(law):
    # compression 'min' with F_c / v_t = C0 and |xdot| < v_t: the law is C0 xdot both ways
    C0, k_s, f, X = 9500.0, 1.0e6, 4.0, 0.5e-3          # tau = C0 / k_s = 9.5 ms
    vals = {'C0': C0, 'F_const': C0 * 0.05, 'bcd_level': 1.0, 'v_t': 0.05, 'c_s': 1.0 / k_s}
    dt = 1e-3
    t = np.arange(0.0, 3.0, dt)
    w = 2 * math.pi * f
    x = X * np.sin(w * t)                             # a-b only (z0 = 24 mm), |xdot| 12.6 mm/s
    F = _sim(law, 'min', vals, x, dt)
    H = C0 * 1j * w / (1.0 + 1j * w * C0 / k_s)       # F / x of the Maxwell element
    exact = X * (H * np.exp(1j * w * t)).imag
    ss = t > 1.0                                      # after the start transient (tau ~ 10 ms)
    err = np.sqrt(np.mean((F[ss] - exact[ss]) ** 2)) / np.sqrt(np.mean(exact[ss] ** 2))
    assert err < 0.03, err
    # without the spring the same motion gives C0 xdot: the lag is the spring's, not zero
    no_spring = X * C0 * w * np.cos(w * t)
    assert np.sqrt(np.mean((F[ss] - no_spring[ss]) ** 2)) > 10 * err * np.sqrt(np.mean(exact[ss] ** 2))


def test_constant_relief_law_stalls_and_the_spring_carries_the_force_step(law):
    C0, F_c, k_s = 9500.0, 480.0, 1.0e6
    vals = {'C0': C0, 'F_const': F_c, 'bcd_level': 1.0, 'c_s': 1.0 / k_s}
    dt = 1e-3
    t = np.arange(0.0, 2.0, dt)
    x = 2e-3 * np.sin(2 * math.pi * 1.0 * t)          # 12.6 mm/s peak, a-b only
    F = _sim(law, 'constant', vals, x, dt)
    assert F.min() >= -F_c - 1e-6                     # the relief valve caps the compression force
    comp = (np.gradient(x, dt) < 0.0) & (F > -F_c + 5.0) & (F < -5.0)   # on the step, in compression
    assert comp.sum() > 20
    slope = np.polyfit(x[comp], F[comp], 1)[0]        # the stalled damper: F follows the spring
    assert slope == pytest.approx(k_s, rel=0.03)
    # once the spring has loaded to the relief level the valve flows at -F_const until the
    # stroke reverses (no ringing, no return onto the step)
    v = np.gradient(x, dt)
    on = np.isclose(F, -F_c, atol=1e-3)
    after = np.zeros_like(on)
    for i in range(1, t.size):
        after[i] = v[i] < 0.0 and (on[i] or after[i - 1])
    assert after.sum() > 0.5 * np.sum(v < 0.0)
    assert np.all(np.abs(F[after] + F_c) < 1e-3)


def test_output_error_predictor_reproduces_a_generated_series_spring_on_a_constant_law(
        law, output_error):
    import _indep_damper as gen
    from panto_ros.analysis.recording import damper_recording
    from panto_ros.diagnosis.signals import prepare_signals
    r = gen.generate({'series_compliance': 1.0e6}, seed=11, duration=6.0, family='constant',
                     noise=0.01, with_xdot=True)
    sig, _ = prepare_signals(damper_recording(r.t, r.x, r.force, r.xdot))
    D = C.Data(sig, law)
    tr = r.truth
    m = C.Model('constant', False, ('series_compliance',),
                {'C0': tr['C0'], 'F_const': tr['F_const'], 'bcd_level': tr['bcd'], 'c_s': 1e-6})
    rms = lambda e: float(np.sqrt(np.mean(e ** 2)))  # noqa: E731
    oe = rms(C.predict(m, D) - r.force)
    C.SERIES_OUTPUT_ERROR = False      # restored by the fixture
    ee = rms(C.predict(m, D) - r.force)
    assert oe < 0.05 * float(np.std(r.force)), (oe, ee)
    assert oe < 0.2 * ee, (oe, ee)       # the equation-error predictor cannot represent the stall


@pytest.mark.parametrize('k_s, seed, excitation, with_xdot', [
    (8.0e5, 571, 'multisine', True),
    (1.5e6, 572, 'random', False),
])
def test_series_spring_on_a_constant_relief_law_is_named_and_sized(k_s, seed, excitation,
                                                                    with_xdot, output_error):
    """The damper stalls on the relief law's force step at each reversal while the spring
    unloads; the equation-error predictor could not represent that (reported `unexplained`
    only).  The output-error spring, fitted with the compression family free, names it, sizes
    it within 25 % and finds the constant law."""
    import _indep_damper as gen
    from panto_ros.analysis.recording import damper_recording
    from panto_ros.diagnosis.damper import diagnose_damper
    r = gen.generate({'series_compliance': k_s}, seed=seed, duration=12.0, family='constant',
                     excitation=excitation, with_xdot=with_xdot, noise=1.5)
    d = diagnose_damper(damper_recording(r.t, r.x, r.force, r.xdot), None, figures=False)
    assert d['cause'] == 'series_compliance', (d['causes'], d['unexplained'])
    assert d['sizes']['series_compliance']['value'] == pytest.approx(k_s, rel=0.25)
    assert d['baseline_refit']['law_differs']
    assert d['baseline_refit']['form']['compression_family'] == 'constant'


def test_play_operator_holds_the_rod_for_the_gap_at_each_reversal():
    """A triangle stroke of speed c through a dead band of total width g: after the first
    reversal the rod stands for g / c at each turn, then follows at x -+ g / 2 (written by hand
    from the geometry, not from the operator)."""
    dt, c, A, g = 1e-4, 0.02, 2e-3, 4e-4          # s, m/s, m, m
    t = np.arange(0.0, 1.0, dt)
    period = 4 * A / c
    ph = (t / period) % 1.0
    x = A * np.where(ph < 0.25, 4 * ph, np.where(ph < 0.75, 2 - 4 * ph, 4 * ph - 4))
    y, eng = series.play(x, g)
    # the rod is never more than g / 2 from the joint and moves only where engaged
    assert np.max(np.abs(x - y)) <= g / 2 + 1e-15
    assert np.all(np.diff(y)[~eng[1:]] == 0.0)
    # the first top reversal (t = period / 4): the rod tops out at A - g / 2 and stands still
    # for g / c until the joint has come back across the gap
    top = t >= period / 4
    stand = top & (t < period / 4 + g / c - 2 * dt)
    assert np.allclose(y[stand], A - g / 2, atol=1e-12)
    after = top & (t > period / 4 + g / c + 2 * dt) & (t < 3 * period / 4 - 2 * dt)
    assert np.allclose(y[after], x[after] + g / 2, atol=1e-12)
    lost = np.sum(~eng[(t >= period / 4) & (t < 3 * period / 4)]) * dt
    assert lost == pytest.approx(g / c, abs=3 * dt)
    y0, e0 = series.play(x, 0.0)
    assert np.array_equal(y0, x) and e0.all()


def test_dead_band_behind_a_constant_relief_law_is_unexplained_not_a_series_spring(
        output_error):
    """Backlash (out of the candidate list) is lost motion at each reversal, which the output-
    error spring's stall imitates in part: on this record (a dead band of 0.28 mm behind a
    constant relief law, random motion, xdot measured; seed 2027 #75 of the benchmark) a
    spring of 2 MN/m was named first.  With the dead-band probe in the re-test (fitted *in
    place of* the spring, where it is identifiable) the spring shrinks to 244 MN/m, a
    deflection below the stroke noise that no longer counts as a size, and is dropped."""
    import _indep_damper as gen
    from panto_ros.analysis.recording import damper_recording
    from panto_ros.diagnosis.damper import diagnose_damper
    r = gen.generate({'dead_band': 2.78e-4}, seed=315731109, duration=12.0, family='constant',
                     excitation='random', with_xdot=True, noise=1.92, C_scale=1.011,
                     F_scale=1.091)
    d = diagnose_damper(damper_recording(r.t, r.x, r.force, r.xdot), None, figures=False)
    assert d['causes'] == ['unexplained'], (d['causes'], d['sizes'])
    assert [g['name'] for g in d['dropped_on_retest']] == ['series_compliance']
    assert 'dead_band_probe' in d['dropped_on_retest'][0]['reason']
    # where the structure sits: the probe sizes the truth's gap (0.31 mm for 0.28 mm)
    w = d['unexplained']['where']['dead_band']
    assert w['gap_m'] == pytest.approx(2.78e-4, rel=0.25), w
    from panto_ros.diagnosis.report import damper_report
    assert 'dead band' in damper_report(d)


def test_a_non_monotone_trial_law_gives_a_finite_force_and_returns(law):
    # a probe c_v2 < 0 (a fit's trial point) outgrows the spring term: no bracket of the
    # damper rate exists; the simulation must still return finite forces (it once looped)
    t = np.arange(0.0, 2.0, 1e-3)
    x = 2e-3 * np.sin(2 * math.pi * 3.0 * t)
    vals = {'C0': 9500.0, 'F_const': 480.0, 'bcd_level': 1.0, 'c_s': 1e-6, 'c_v2': -1e6,
            'v_t': 0.01}
    F = series.force(law, series.Tables(law, x), 'tanh', vals, False, False,
                     ('velocity_squared_probe', 'series_compliance'), x, 1e-3, 0.0)
    assert np.all(np.isfinite(F))


def test_the_command_line_switch_turns_the_output_error_spring_on_and_off(tmp_path,
                                                                         monkeypatch) -> None:
    """``panto diagnose --series-output-error`` / ``--no-series-output-error`` set the switch
    before the diagnosis runs, and no flag leaves it as it was (the default: on): a record
    with no data row stops the run after the switch, before any fit."""
    import argparse

    from panto_ros.diagnosis import cli
    from panto_ros.errors import DataError
    p = argparse.ArgumentParser()
    cli.add_arguments(p)
    bad = tmp_path / 'empty.csv'
    bad.write_text('t,x,force\n')
    cases = (([], True, True), ([], False, False), (['--series-output-error'], False, True),
             (['--no-series-output-error'], True, False))
    for i, (argv, before, expected) in enumerate(cases):
        monkeypatch.setattr(C, 'SERIES_OUTPUT_ERROR', before)
        args = p.parse_args([str(bad), '--out', str(tmp_path / f'out{i}')] + argv)
        with pytest.raises(DataError, match='no data rows'):
            cli.main(args)
        assert C.SERIES_OUTPUT_ERROR is expected, argv


def test_the_simulation_cache_gives_the_same_fit_with_fewer_simulations(law, output_error,
                                                                       monkeypatch):
    """The parameters applied after the simulation (sensor delay, fluid inertia) reuse the
    cached simulation (:class:`series.SimCache`): a fit of spring + delay + inertia gives the
    very same numbers as without the cache, with fewer simulations."""
    import _indep_damper as gen
    from panto_ros.analysis.recording import damper_recording
    from panto_ros.diagnosis.signals import prepare_signals
    r = gen.generate({'series_compliance': 1.0e6, 'sensor_delay': 4e-3}, seed=12, duration=4.0,
                     family='constant', noise=1.0, with_xdot=True)
    sig, _ = prepare_signals(damper_recording(r.t, r.x, r.force, r.xdot))
    tr = r.truth
    m = C.Model('constant', False, ('series_compliance', 'fluid_inertia', 'sensor_delay'),
                {'C0': tr['C0'], 'F_const': tr['F_const'], 'bcd_level': tr['bcd'], 'c_s': 1e-6,
                 'm_f': 0.0, 'tau_s': 3e-3})
    nominal = {'C0': tr['C0'], 'F_const': tr['F_const']}
    idx = np.arange(0, sig.t.size, 2)
    calls = [0]
    sim = series.simulate

    def counted(*a):
        calls[0] += 1
        return sim(*a)
    monkeypatch.setattr(series, 'simulate', counted)
    monkeypatch.setattr(C, 'ANALYTIC_JACOBIAN', False)    # the finite-difference columns
    out = {}
    for cached in (True, False):
        D = C.Data(sig, law)
        if not cached:
            D.sim_cache = False
        calls[0] = 0
        mf, f = C.fit(m, D, idx, ('C0', 'F_const'), nominal, max_nfev=8)
        out[cached] = (calls[0], f.x, f.se, C.predict(mf, D))
    assert out[True][0] < out[False][0] * 5 / 7, (out[True][0], out[False][0])
    for a, b in zip(out[True][1:], out[False][1:]):
        assert np.array_equal(a, b)


@pytest.mark.parametrize('family', ['tanh', 'constant'])
def test_the_analytic_jacobian_is_the_finite_difference_one(law, output_error, family):
    """:func:`candidates.jacobian` (forward sensitivities of the simulation, the delay and the
    inertia after it) against central differences of :func:`candidates.predict`."""
    import _indep_damper as gen
    from panto_ros.analysis.recording import damper_recording
    from panto_ros.diagnosis.signals import prepare_signals
    r = gen.generate({'series_compliance': 1.0e6, 'gas_spring': 200.0}, seed=13, duration=4.0,
                     family=family, noise=1.0, with_xdot=True)
    sig, _ = prepare_signals(damper_recording(r.t, r.x, r.force, r.xdot))
    D = C.Data(sig, law)
    tr = r.truth
    vals = {'C0': tr['C0'], 'F_const': tr['F_const'], 'bcd_level': tr['bcd'], 'c_s': 1.2e-6,
            'm_f': 3.0, 'tau_s': 2.5e-3, 'F_fric': 30.0, 'v_eps': 2e-3, 'F_gas0': 150.0,
            'k_gas': 5e3, 'v_t': 0.02}
    m = C.Model(family, False, ('coulomb_friction', 'gas_spring', 'series_compliance',
                                'fluid_inertia', 'sensor_delay'), vals)
    names = C.free_params(m, ('C0', 'F_const', 'bcd_level'))
    assert C.analytic_jacobian(m, D, names)
    idx = np.arange(0, sig.t.size, 3)
    J = C.jacobian(m, D, idx, names)
    for c, n in enumerate(names):
        h = 1e-5 * C.bounds(n, {'C0': tr['C0'], 'F_const': tr['F_const'],
                                'bcd_level': 1.0})[2]
        fd = (C.predict(m.copy(**{n: vals[n] + h}), D, idx)
              - C.predict(m.copy(**{n: vals[n] - h}), D, idx)) / (2 * h)
        scale = float(np.sqrt(np.mean(fd ** 2)))
        assert scale > 0.0, n
        err = float(np.sqrt(np.mean((J[:, c] - fd) ** 2))) / scale
        assert err < 2e-3, (n, err)
