"""Orifice covering as geometry (issue 15): circular-segment areas, continuity of F_d, and the
convergence of the lowering indices with the step.

Truth sources: the covered area of a circle by quadrature of its chord (scipy), Eq. 27's areas
by hand, finite differences for continuity (a jump does not shrink with the increment, a
continuous force does), and a 0.1 ms run as the reference of the step-convergence table.
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import quad

from panto_ros.analysis.metrics import run_metrics
from panto_ros.model.damper import (FullDamper, SimplifiedDamper, covered_fraction, inflow_area,
                                    orifice_table, stage_bounds)
from panto_ros.model.damper_effects import BaseLaw
from panto_ros.model.params import load_params
from panto_ros.sim.runner import resolve_coupling, run
from panto_ros.sim.scenarios import build


@pytest.fixture(scope='module')
def params():
    return load_params()


def _segment_by_quadrature(h: float, d: float) -> float:
    """Area of a circle of diameter d covered by an edge that has travelled h into it:
    the integral of the chord 2 sqrt(r^2 - (r - y)^2) over 0..h."""
    r = d / 2                         # integrate in units of r (the areas are ~1e-7 m^2)
    val = quad(lambda s: 2.0 * math.sqrt(max(1.0 - (1.0 - s) ** 2, 0.0)), 0.0, h / r,
               epsabs=1e-13, epsrel=1e-12, limit=200)[0]
    return val * r * r


@pytest.mark.parametrize('d', [0.45e-3, 1.2e-3])
def test_covered_fraction_is_the_circular_segment(d):
    for h in np.linspace(0.0, d, 17):
        assert covered_fraction(h, d) == pytest.approx(_segment_by_quadrature(h, d) / (math.pi * d * d / 4),
                                                       abs=1e-9)
    assert covered_fraction(-1e-3, d) == 0.0 and covered_fraction(2 * d, d) == 1.0
    # arrays broadcast
    u = np.linspace(-d, 2 * d, 31)
    assert np.array_equal(covered_fraction(u, d), np.array([covered_fraction(x, d) for x in u]))


def test_inflow_area_is_eq27_between_the_bands_and_closes_over_d1(params):
    dp = params.damper
    t = orifice_table(dp)
    b = stage_bounds(dp) + [dp.s_a / 2]
    A = [math.pi / 4 * (dp.d0 ** 2 + n * dp.d1 ** 2) for n in range(7)]
    assert inflow_area(b[0] - dp.d1, t) == pytest.approx(A[6], rel=1e-12)
    for i in range(6):
        mid = 0.5 * (b[i] + b[i + 1])
        assert inflow_area(mid, t) == pytest.approx(A[5 - i], rel=1e-12)
        # half covered at the printed bound, fully open / closed d1/2 before / after it
        assert inflow_area(b[i], t) == pytest.approx(0.5 * (A[6 - i] + A[5 - i]), rel=1e-12)
        assert inflow_area(b[i] - dp.d1 / 2, t) == pytest.approx(A[6 - i], rel=1e-12)
        assert inflow_area(b[i] + dp.d1 / 2, t) == pytest.approx(A[5 - i], rel=1e-12)
    step = orifice_table(params.replace(**{'damper.covering': 'step'}).damper)
    for i in range(6):
        assert inflow_area(b[i] - 1e-9, step) == pytest.approx(A[6 - i], rel=1e-12)
        assert inflow_area(b[i], step) == pytest.approx(A[5 - i], rel=1e-12)


def _max_jump(model, xs, v, dx):
    return max(abs(model.force(x + dx, v) - model.force(x, v)) for x in xs)


@pytest.mark.parametrize('cls', [SimplifiedDamper, FullDamper])
@pytest.mark.parametrize('case', [1, 2, 3])
def test_force_is_continuous_across_every_stage_boundary(params, cls, case):
    """Finite differences through every bound: the largest change over an increment dx falls
    in proportion to dx (continuous); with the printed steps it does not (the test can fail)."""
    dp = params.damper
    xs = [b + o for b in stage_bounds(dp) for o in np.linspace(-dp.d1, dp.d1, 81)]
    xs += [b - 0.5e-7 for b in stage_bounds(dp)]   # both increments straddle the bounds
    m = cls(dp, dp.cases[case])
    for v in (0.05, 0.2):
        j1, j2 = _max_jump(m, xs, v, 1e-6), _max_jump(m, xs, v, 1e-7)
        assert j2 < 0.35 * j1                      # Lipschitz: about 10x smaller (sqrt at the edges)
        assert j1 < 0.05 * m.force(dp.s_a / 2, v)  # no step: < 5 % of the end-stage force per um
    step = params.replace(**{'damper.covering': 'step'}).damper
    ms = cls(step, step.cases[case])
    j1, j2 = _max_jump(ms, xs, 0.2, 1e-6), _max_jump(ms, xs, 0.2, 1e-7)
    assert j2 > 0.9 * j1                           # a jump stays a jump


def test_array_and_scalar_paths_agree(params):
    """The pure-Python scalar path (simulation) against the numpy law functions (batches)."""
    rng = np.random.default_rng(15)
    b = stage_bounds(params.damper)
    x = np.concatenate([rng.uniform(-0.07, 0.07, 1500),
                        (np.array(b)[:, None] + rng.uniform(-5e-4, 5e-4, (6, 200))).ravel()])
    v = rng.uniform(-0.3, 0.3, len(x))
    for law in ('tanh', 'min', 'tanh_c0', 'constant'):
        for cov in ('circular', 'step'):
            for ab in ('eq31', 'fit'):
                p = params.replace(**{'damper.compression_law': law, 'damper.covering': cov,
                                      'damper.full_ab': ab}).damper
                for cls in (SimplifiedDamper, FullDamper):
                    m = cls(p, p.cases[2])
                    ref = m.forces(x, v)
                    sc = np.array([m.force(a, c) for a, c in zip(x.tolist(), v.tolist())])
                    np.testing.assert_allclose(sc, ref, rtol=1e-12, atol=1e-9)
                bl, theta = BaseLaw.of_model(SimplifiedDamper(p, p.cases[2]))
                for kind in ('simplified', 'full'):
                    bl = BaseLaw(kind, p)
                    slope = bl.slope(theta, x, v)
                    sc = np.array([bl.scalar(theta, a, c)[1] for a, c in zip(x.tolist(), v.tolist())])
                    np.testing.assert_allclose(sc, slope, rtol=1e-9, atol=1e-6)


def test_extension_speed_inverts_the_extension_law(params):
    dp = params.damper
    for cls in (SimplifiedDamper, FullDamper):
        m = cls(dp, dp.cases[1])
        for x in np.linspace(0.0, dp.s_a / 2, 301):
            for v in (0.003, 0.1, 0.3):
                assert m.extension_speed(x, m.force(x, v)) == pytest.approx(v, rel=1e-9)


def test_damper_force_is_continuous_in_time_when_lowering(params):
    """With the circular covering the largest change of F_d per step halves with the step (a
    continuous signal); with the printed steps it stays (the jump at the zone entry)."""
    def max_dF(cov, h):
        p = load_params(case=1).replace(**{'damper.covering': cov})
        r = run(build('lowering', p, duration=1.0), h=h)
        return float(np.max(np.abs(np.diff(r['F_d']))))
    assert max_dF('circular', 5e-4) < 0.6 * max_dF('circular', 1e-3)
    assert max_dF('step', 5e-4) > 0.8 * max_dF('step', 1e-3)


def test_auto_coupling_is_internal_when_raising_and_lowering(params):
    m = SimplifiedDamper(params.damper, params.damper.active)
    for name, expect in (('lowering', 'internal'), ('raising', 'internal'), ('operating', 'sampled'),
                         ('force_pulse', 'sampled')):
        assert resolve_coupling('auto', build(name, params, duration=0.01), m) == expect
    assert resolve_coupling('sampled', build('lowering', params, duration=0.01), m) == 'sampled'


LOWERING_DURATION = {1: 2.3, 2: 1.5, 3: 1.1}
"""[s]: past the first touch of the stop and the impact peak for each case."""
CONVERGED = ('t1', 't2', 'max_acceleration_g', 'max_impact_acceleration_g')


@pytest.mark.parametrize('case', [1, 2, 3])
def test_lowering_indices_converge_with_the_step(case):
    """The step-convergence table: at 1, 0.5 and 0.25 ms every index lies within 2 % of a
    0.1 ms run (default coupling of the embedded runner for lowering)."""
    p = load_params(case=case)
    st = build('lowering', p, duration=LOWERING_DURATION[case])
    ref = run_metrics(run(st, h=1e-4), spectra=False)['lowering']
    table = {}
    for h in (1e-3, 5e-4, 2.5e-4):
        m = run_metrics(run(st, h=h), spectra=False)['lowering']
        table[h] = {k: m[k] / ref[k] - 1.0 for k in CONVERGED}
    bad = {h: {k: f'{100 * e:+.2f} %' for k, e in row.items() if abs(e) > 0.02} for h, row in table.items()}
    assert not any(bad.values()), bad
