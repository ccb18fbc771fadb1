"""Damper models (Eqs. 24-43): every branch against a hand computation."""
from __future__ import annotations

import math

import numpy as np
import pytest

from panto_ros.errors import ScenarioError
from panto_ros.model.damper import (FullDamper, LinearDamper, SimplifiedDamper, k11_of, make_damper,
                                    orifice_areas, stage_bounds)
from panto_ros.model.params import load_params


@pytest.fixture(scope='module')
def params():
    return load_params()


@pytest.fixture(scope='module')
def dp(params):
    return params.damper


def test_areas_and_k11_by_hand(dp):
    A_x = math.pi / 4 * (dp.D ** 2 - dp.d ** 2)
    A_f = math.pi / 4 * (2 * dp.d2 ** 2 + 2 * dp.d3 ** 2 + dp.d4 ** 2)
    A_3 = math.pi / 4 * (dp.d0 ** 2 + 3 * dp.d1 ** 2)
    got = orifice_areas(dp)
    assert got[0] == pytest.approx(A_x) and got[1] == pytest.approx(A_f) and got[2][3] == pytest.approx(A_3)
    assert k11_of(dp) == pytest.approx(dp.rho * A_x ** 3 / (2 * dp.Cd1 ** 2 * A_f ** 2))


def test_stage_bounds_follow_eq42(dp):
    z0 = dp.s_a / 2 - dp.s1
    b = stage_bounds(dp)
    assert b == pytest.approx([z0, z0 + dp.ds1, z0 + dp.ds2, z0 + dp.ds1 + dp.ds2,
                               z0 + 2 * dp.ds2, z0 + dp.ds1 + 2 * dp.ds2])


@pytest.mark.parametrize('case', [1, 2, 3])
def test_simplified_branch_a_b_is_C0_times_speed(dp, case):
    d = SimplifiedDamper(dp, dp.cases[case])
    assert d.force(0.0, 0.2) == pytest.approx(dp.cases[case].C0 * 0.2)
    assert d.zone(0.0, 0.2) == 'a-b'


@pytest.mark.parametrize('stage, n_open', [(0, 5), (1, 4), (2, 3), (3, 2), (4, 1), (5, 0)])
def test_simplified_shielding_stages_use_eq42_areas(params, dp, stage, n_open):
    case = dp.cases[1]
    d = SimplifiedDamper(dp, case)
    b = stage_bounds(dp) + [dp.s_a / 2]
    x = 0.5 * (b[stage] + b[stage + 1])
    A_x, A_f, A_n = orifice_areas(dp)
    k11 = dp.rho * A_x ** 3 / (2 * dp.Cd1 ** 2 * A_f ** 2)
    hand = case.bcd_level * k11 * (1 + A_f ** 2 / A_n[n_open] ** 2) * 0.05 ** 2
    assert d.open_orifices(x) == n_open
    assert d.force(x, 0.05) == pytest.approx(hand, rel=1e-12)
    assert d.zone(x, 0.05) == 'b-c-d'
    p = params.replace(**{'damper.covering': 'step'}).damper        # the printed law: same value
    assert SimplifiedDamper(p, p.cases[1]).force(x, 0.05) == pytest.approx(hand, rel=1e-12)


def test_compression_laws(params):
    dp = params.damper
    c = dp.cases[1]
    v_t = dp.compression_v_t
    for law, expect in [('tanh', lambda v: -c.F_const * math.tanh(v / v_t)),
                        ('min', lambda v: -c.F_const * min(1.0, v / v_t)),
                        ('tanh_c0', lambda v: -c.F_const * math.tanh(c.C0 * v / c.F_const)),
                        ('constant', lambda v: -c.F_const)]:
        p = params.replace(**{'damper.compression_law': law})
        d = SimplifiedDamper(p.damper, p.damper.cases[1])
        for v in (0.001, 0.02, 0.3):
            assert d.force(0.0, -v) == pytest.approx(expect(v), rel=1e-12), law
            assert float(d.forces(0.0, -v)) == pytest.approx(expect(v), rel=1e-12), law
        assert d.zone(0.0, -0.1) == 'd-e-a'


def test_low_speed_compression_damping_is_F_const_over_v_t(params):
    """With the case-independent transition velocity F_const sets the viscous compression slope
    (what the operating study sees); with tanh_c0 the slope is C0 whatever F_const is."""
    dp = params.damper
    for case in (1, 2, 3):
        c = dp.cases[case]
        d = SimplifiedDamper(dp, c)
        slope = -d.force(0.0, -1e-6) / 1e-6
        assert slope == pytest.approx(c.F_const / dp.compression_v_t, rel=1e-6)
        old = SimplifiedDamper(params.replace(**{'damper.compression_law': 'tanh_c0'}).damper, c)
        assert -old.force(0.0, -1e-6) / 1e-6 == pytest.approx(c.C0, rel=1e-6)


def test_extension_pulls_and_compression_pushes(dp):
    for case in (1, 2, 3):
        for cls in (SimplifiedDamper, FullDamper):
            d = cls(dp, dp.cases[case])
            assert d.force(0.0, 0.1) > 0 and d.force(0.0, -0.1) < 0
            assert d.force(0.06, 0.1) > d.force(0.0, 0.1)    # shielding raises the force


def test_linear_baseline(dp):
    assert LinearDamper(dp.C_lin).force(0.01, -0.2) == pytest.approx(-0.2 * dp.C_lin)


def test_simplified_and_full_are_identical_in_the_shielding_zone(dp):
    """Beyond the first orifice's covering (z0 + d1/2: where the a-b laws hand over) both are
    Eq. 31 with the same A(x)."""
    for case in (1, 2, 3):
        s, f = SimplifiedDamper(dp, dp.cases[case]), FullDamper(dp, dp.cases[case])
        for x in np.linspace(stage_bounds(dp)[0] + 0.5 * dp.d1, dp.s_a / 2, 23):
            for v in (0.01, 0.1, 0.5):
                assert f.force(x, v) == pytest.approx(s.force(x, v), rel=1e-14)


def test_full_model_a_b_is_eq31_with_every_orifice_open(dp):
    """full_ab = eq31: K_ab = bcd_level k11 (1 + A_f^2 / A_6^2), A_6 = pi/4 (d0^2 + 6 d1^2)."""
    A_x = math.pi / 4 * (dp.D ** 2 - dp.d ** 2)
    A_f = math.pi / 4 * (2 * dp.d2 ** 2 + 2 * dp.d3 ** 2 + dp.d4 ** 2)
    A_6 = math.pi / 4 * (dp.d0 ** 2 + 6 * dp.d1 ** 2)
    k11 = dp.rho * A_x ** 3 / (2 * dp.Cd1 ** 2 * A_f ** 2)
    for case in (1, 2, 3):
        c = dp.cases[case]
        f = FullDamper(dp, c)
        assert f.force(0.0, 0.1) == pytest.approx(c.bcd_level * k11 * (1 + A_f ** 2 / A_6 ** 2) * 0.01,
                                                  rel=1e-12)


def test_full_model_fit_linearises_to_C0_in_a_b_within_stated_rms(params):
    """full_ab = fit. Paper: 'the difference between C0 and Eq. 32 in this process is not obvious'.

    Stated tolerance: RMS difference over 0 <= xdot <= v_ref at most 12 % of the peak force
    (exact value sqrt(0.0125) = 11.2 % for a least-squares line through a parabola).
    """
    dp = params.replace(**{'damper.full_ab': 'fit'}).damper
    for case in (1, 2, 3):
        s, f = SimplifiedDamper(dp, dp.cases[case]), FullDamper(dp, dp.cases[case])
        v = np.linspace(0, dp.v_ref, 2001)
        diff = np.array([f.force(0.0, x) - s.force(0.0, x) for x in v])
        peak = f.force(0.0, dp.v_ref)
        assert np.sqrt(np.mean(diff ** 2)) / peak < 0.12
        # and the least-squares slope of the full model is C0
        F = np.array([f.force(0.0, x) for x in v])
        assert (F @ v) / (v @ v) == pytest.approx(dp.cases[case].C0, rel=1e-3)


def test_full_compression_is_eq39_matched_to_F_const_at_v_ref(dp):
    for case in (1, 2, 3):
        f = FullDamper(dp, dp.cases[case])
        assert f.force(0.0, -dp.v_ref) == pytest.approx(-dp.cases[case].F_const, rel=1e-12)
        # 'speed weakly affects the force': doubling the speed multiplies it by 2^(2/3)
        assert f.force(0.0, -2 * dp.v_ref) / f.force(0.0, -dp.v_ref) == pytest.approx(2 ** (2 / 3))


def test_make_damper_by_name_and_errors(params):
    assert isinstance(make_damper('full', params, case=3), FullDamper)
    assert isinstance(make_damper(None, params), SimplifiedDamper)
    with pytest.raises(ScenarioError, match='valid models: linear, simplified, full'):
        make_damper('magic', params)
    with pytest.raises(ScenarioError, match='valid cases: 1, 2, 3'):
        make_damper('simplified', params, case=9)
