"""The paper's Sect. 3 findings, on the calibrated parameter set (quick runs of ``panto reproduce``).

Every test reads the metrics of the same study runs that ``panto reproduce`` uses (operating
over spans 5-7, lowering 3.5 s, everything else as in the paper) and checks one statement of
the paper.  Two statements do not hold in this model with physically plausible parameters;
they are marked ``xfail(strict=True)`` -- the test fails the day they start to hold -- and the
reason is tested beside them.

Calibration note (see the issue-3 report): the lowering orderings of total time, maximum
acceleration and impact acceleration were the targets of the damper-zone and stop calibration,
so those three tests check that the calibration holds; the others were not calibrated on.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from panto_ros.studies import reproduce
from panto_ros.studies.reproduce import CASES, SPEEDS
from panto_ros.model.params import load_params


@pytest.fixture(scope='module')
def studies():
    return reproduce.run_studies(quick=True, workers=2, progress=False)


@pytest.fixture(scope='module')
def params():
    return load_params()


def _per_case(studies, group, section, key):
    return {c: studies[f'{group}/{c}']['metrics'][section][key] for c in CASES}


def _inf(v):
    return math.inf if not math.isfinite(v) else v


# -- Sect. 3.2 raising --------------------------------------------------------------------------
def test_raising_case3_has_the_highest_and_case1_the_lowest_maximum_contact_force(studies):
    f = _per_case(studies, 'raising', 'raising', 'max_contact_force')
    assert f[1] < f[2] < f[3]
    assert f[1] > 70.0                       # every case strikes the wire above the static force


def test_raising_case3_takes_longest_and_case1_shortest_to_stable_contact(studies):
    t = {c: _inf(v) for c, v in _per_case(studies, 'raising', 'raising', 'raising_time').items()}
    assert t[1] < t[2] < t[3]
    assert math.isfinite(t[1]) and t[1] < 5.0     # Case 1 settles within the paper's 5 s
    first = _per_case(studies, 'raising', 'raising', 'first_contact_time')
    assert first[3] < first[2] < first[1]          # ... although Case 3 rises fastest (Fig. 7a)


# -- Sect. 3.3.1 pulse responses ---------------------------------------------------------------
@pytest.mark.parametrize('group, key', [('force_pulse', 'settling_time_force'),
                                        ('displacement_pulse', 'settling_time_height')])
def test_case1_settles_fastest_after_a_pulse(studies, group, key):
    t = {c: _inf(v) for c, v in _per_case(studies, group, 'pulse', key).items()}
    assert t[1] < t[2] and t[1] < t[3]


@pytest.mark.parametrize('group, signal', [('force_pulse', 'F_c'), ('displacement_pulse', 'y_h')])
def test_case1_has_the_weakest_pulse_response_energy_at_2_6_hz(studies, group, signal):
    e = {c: reproduce.band_energy(studies, f'{group}/{c}', signal, 2.6) for c in CASES}
    assert e[1] < e[2] < e[3]


def test_pulse_response_main_frequency_near_2_6_hz(studies):
    for c in CASES:
        peaks, _ = reproduce.peaks_of(studies, f'force_pulse/{c}', 'F_c')
        assert abs(peaks[0] - 2.6) < 0.3        # the framework-head mode on the wire


# -- Sect. 3.3.2 operating at 200 km/h ---------------------------------------------------------
def test_operating_extreme_force_share_case1_lt_case2_lt_case3(studies):
    s = _per_case(studies, 'operating', 'contact_force', 'share_extreme')
    assert s[1] < s[2] < s[3]
    assert s[1] < 2.5 and s[3] > 21.0          # the paper's stated bounds


def test_operating_case3_has_clearly_the_lowest_normal_share(studies):
    s = _per_case(studies, 'operating', 'contact_force', 'share_normal')
    assert s[3] < s[1] - 10.0 and s[3] < s[2] - 10.0
    assert abs(s[3] - 39.3) < 6.0              # the paper's 39.3 %


@pytest.mark.xfail(strict=True, reason='Cases 1 and 2 lie on a plateau of the normal share '
                   '(62-64 %): see test_normal_share_plateau_explains_the_case1_case2_order')
def test_operating_normal_force_share_case1_gt_case2_gt_case3(studies):
    s = _per_case(studies, 'operating', 'contact_force', 'share_normal')
    assert s[1] > s[2] > s[3]


def test_normal_share_plateau_explains_the_case1_case2_order(studies):
    """The normal share saturates for C0 >= 8 kN s/m while sigma keeps falling with C0, and a
    shorter damper crank (less reflected damping, a mounting D-value) gives the paper's order.

    Issue 15 (steady-state window, compression slope F_const / v_t independent of C0): the
    plateau spans 61.1-64.6 % (was < 3 pp with the earlier law and the transient in the window);
    Case 1's C0 gives no better share than Case 2's."""
    sens = sorted((float(k.split('/')[1]), v['metrics']['contact_force'])
                  for k, v in studies.items() if v['group'] == 'sens_C0')
    plateau = [cf['share_normal'] for c0, cf in sens if c0 >= 8000.0]
    assert max(plateau) - min(plateau) < 4.0
    share = {c0: cf['share_normal'] for c0, cf in sens}
    assert share[15570.0] <= share[9500.0]
    sig = [cf['std'] for c0, cf in sens if c0 <= 15570.0]
    assert all(a > b for a, b in zip(sig, sig[1:]))
    crank = _per_case(studies, 'crank', 'contact_force', 'share_normal')
    assert crank[1] > crank[2] > crank[3]


def test_operating_case1_has_the_lowest_force_fluctuation_and_2_6_hz_energy(studies):
    sig = _per_case(studies, 'operating', 'contact_force', 'std')
    assert sig[1] < sig[2] < sig[3]
    e = {c: reproduce.band_energy(studies, f'operating/{c}', 'F_c', 2.6) for c in CASES}
    assert e[1] < e[2] < e[3]


def test_operating_spectra_show_the_span_dropper_and_mode_frequencies(studies, params):
    """0.85, 1.77 (2 x span), 2.6 and 5.2 Hz at 200 km/h: span passing v/L_c, its harmonic,
    the parametric resonance near the 2.6 Hz mode and the dropper passing v/L_d."""
    v = 200.0 / 3.6
    expected = [v / params.catenary.L_c, 2 * v / params.catenary.L_c, 2.6, v / params.catenary.L_d]
    found = set()
    for c in CASES:
        for sig in ('y_h', 'F_c'):
            peaks, res = reproduce.peaks_of(studies, f'operating/{c}', sig)
            for f0 in expected:
                if any(abs(p - f0) <= max(0.1 * f0, res) for p in peaks):
                    found.add(f0)
    assert found == set(expected)


def _spread(rows, key):
    v = [r[key] for r in rows]
    return max(v) - min(v)


def test_operating_shares_depend_on_F_const_where_the_readme_says(studies, params):
    """README ("What F_const controls"): in operation the default law is viscous with slope
    F_const / v_t, so the shares move with F_const and with v_t; with the earlier tanh_c0 law
    (slope C0 below the knee F_const / C0) they do not while the knee lies above the operating
    speeds (|xdot| <= 0.017 m/s); lowering (extension) barely sees either."""
    sens = reproduce.compression_sensitivity(studies)
    tanh = [r for r in sens['F_const'] if r['law'] == 'tanh']
    old = [r for r in sens['F_const'] if r['law'] == 'tanh_c0']
    assert len(tanh) == len(old) == len(reproduce.SENS_FCONST)
    assert _spread(tanh, 'share_normal') > 2.0 and _spread(tanh, 'std') > 0.5
    stds = [r['std'] for r in tanh]                        # sigma falls as F_const grows
    assert all(a > b for a, b in zip(stds, stds[1:]))
    assert _spread(sens['v_t'], 'share_normal') > 2.0
    above = [r for r in old if r['F_const'] / params.damper.cases[2].C0 >= 0.025]
    assert len(above) >= 3
    assert _spread(above, 'share_normal') < 0.5 and _spread(above, 'std') < 0.1
    t = [r['t_total'] for r in tanh]
    assert _spread(tanh, 't_total') < 0.01 * min(t)


# -- speeds --------------------------------------------------------------------------------------
def test_case2_contact_quality_is_best_inside_120_180_kmh_and_worse_beyond(studies):
    share = {v: studies[f'speed/{v:g}']['metrics']['contact_force']['share_normal'] for v in SPEEDS}
    inside = [share[v] for v in SPEEDS if 120.0 <= v <= 180.0]
    assert max(share, key=share.get) in (120.0, 140.0, 160.0, 180.0)
    assert share[200.0] < max(inside) and share[250.0] < max(inside)
    assert share[250.0] < share[200.0]          # deteriorates further beyond the range


# -- Sect. 3.4 lowering --------------------------------------------------------------------------
def test_lowering_total_time_case1_gt_case2_gt_case3(studies):
    t = _per_case(studies, 'lowering', 'lowering', 't_total')
    assert t[1] > t[2] > t[3]


def test_lowering_maximum_acceleration_case1_gt_case2_gt_case3(studies):
    a = _per_case(studies, 'lowering', 'lowering', 'max_acceleration_g')
    assert a[1] > a[2] > a[3]


def test_lowering_maximum_impact_acceleration_case1_lt_case2_lt_case3(studies):
    a = _per_case(studies, 'lowering', 'lowering', 'max_impact_acceleration_g')
    assert a[1] < a[2] < a[3]
    v = _per_case(studies, 'lowering', 'lowering', 'impact_speed')
    assert v[1] < v[2] < v[3]                  # the soft landing is a slow landing


def test_lowering_ends_at_rest_on_the_stop(studies):
    for c in CASES:
        s = studies[f'lowering/{c}']['series']
        assert float(s['y_e'][-1]) == pytest.approx(0.170, abs=0.003)
        assert abs(float(s['y_e_dot'][-1])) < 0.02


@pytest.mark.xfail(strict=True, reason='section a-b is damping-controlled: '
                   'see test_t1_grows_with_c0_because_section_ab_is_damping_controlled')
def test_lowering_t1_nearly_equal_across_cases(studies):
    t1 = _per_case(studies, 'lowering', 'lowering', 't1')
    assert (max(t1.values()) - min(t1.values())) / np.mean(list(t1.values())) < 0.15


def test_t1_grows_with_c0_because_section_ab_is_damping_controlled(studies, params):
    """With the b-c-d level fixed, t1 rises with C0, and the damping time constant
    J_f / (C0 k5^2) is short against t1 for every case (the frame falls near terminal speed)."""
    lc0 = sorted((float(k.split('/')[1]), v['metrics']['lowering']['t1'])
                 for k, v in studies.items() if v['group'] == 'lowering_C0')
    t = [v for _, v in lc0]
    assert all(a < b for a, b in zip(t, t[1:]))
    tc = reproduce.lowering_time_constants(params)
    t1 = _per_case(studies, 'lowering', 'lowering', 't1')
    for c in CASES:
        assert tc[c]['tau'] < 0.6 * t1[c]


def test_impact_momentum_is_largest_for_case3(studies):
    m = {c: studies[f'lowering/{c}']['metrics']['momentum']['max_abs_after_impact'] for c in CASES}
    assert m[3] > m[2] > m[1]


@pytest.mark.parametrize('signal, f0', [('y_e_ddot', 9.2), ('y_e_ddot', 13.8), ('momentum', 4.2)])
def test_case3_has_the_largest_impact_energy(studies, signal, f0):
    e = {c: reproduce.impact_energy(studies, f'lowering/{c}', signal, f0) for c in CASES}
    assert e[3] > e[1] and e[3] > e[2]


# -- Fig. 5: the damper model on the bench -------------------------------------------------------
def test_fig5_loops_have_the_a_b_c_d_e_shape(params):
    """a-b: force rises slowly (C0 v); b-c: rises sharply as orifices are covered; c-d: falls to
    zero with the speed; d-e-a: low and nearly constant (F_const) in compression."""
    from panto_ros.studies.damper_test import characterise
    res = characterise(params, ('simplified',), (2,), velocities=(0.05,))
    loop = next(lo for lo in res['loops'] if lo['series'] == 'amplitude' and lo['amplitude'] == 0.05)
    x, F = loop['x'], loop['F']
    z0 = res['positions']['zone_start']
    ext = np.gradient(x) > 0
    c0, fc = params.damper.cases[2].C0, params.damper.cases[2].F_const
    ab = ext & (x < z0 - 0.5 * params.damper.d1)                    # before the first orifice closes
    assert np.max(F[ab]) <= c0 * 0.1 + 1e-6                         # a-b bounded by C0 v_peak
    assert np.max(F[ext & (x >= z0)]) > 5 * np.max(F[ab])           # b-c much stiffer
    assert F[np.argmax(x)] == pytest.approx(0.0, abs=1.0)          # c-d: zero at standstill
    fast = np.abs(np.gradient(x)) > 0.75 * np.max(np.abs(np.gradient(x)))  # beyond the knee
    comp = F[~ext & fast]
    assert np.all(comp < 0) and np.min(comp) > -fc - 1e-9           # d-e-a: at most F_const
    assert np.ptp(comp) < 0.1 * fc                                  # nearly constant


def test_bench_energy_of_the_linear_damper_is_pi_c_a2_omega(params):
    """A viscous damper dissipates pi C A^2 omega per cycle (closed form)."""
    from panto_ros.studies.damper_test import characterise
    res = characterise(params, ('linear',), (), velocities=(0.05, 0.2), amplitudes=(0.01,),
                       loop_velocities=(0.1,))
    C = params.damper.C_lin
    for r in res['rows']:
        w = 2 * math.pi * r['frequency']
        assert r['energy_per_cycle'] == pytest.approx(math.pi * C * r['amplitude'] ** 2 * w, rel=1e-5)
        assert r['F_ext_peak'] == pytest.approx(C * r['peak_velocity'], rel=1e-6)


# -- the report ----------------------------------------------------------------------------------
def test_report_puts_every_stated_number_beside_ours(studies, params, tmp_path):
    findings = reproduce.assess(studies, params)
    figs = reproduce.write_figures(studies, params, str(tmp_path))
    report = reproduce.write_report(findings, studies, params, str(tmp_path), figs,
                                    {'quick': True, 'n_runs': len(studies)})
    text = open(report, encoding='utf-8').read()
    for number in ('66.5', '39.3', '21 %', '2.5 %', '2.6, 5.2 Hz', '1, 2.6 Hz', '0.85, 1.77, 2.6 Hz',
                   '9.2, 13.8 Hz'):
        assert number in text, number
    assert all(f.status in ('reproduced', 'partly', 'not reproduced') for f in findings)
    assert all(f.note for f in findings if f.status == 'not reproduced')   # each one explained
    names = {p.rsplit('/', 1)[-1][:5] for p in figs}
    assert {f'fig{n:02d}' for n in (5, *range(7, 20))} <= names
