"""Metrics and spectra against closed-form signals and independent kinematics."""
from __future__ import annotations

import math

import numpy as np
import pytest

from panto_ros.analysis.metrics import (contact_force_stats, en50317_stats, link_momentum_factor,
                                        lowering_metrics, raising_metrics, run_metrics,
                                        settling_time, stabilisation_time, vertical_momentum)
from panto_ros.analysis.spectra import band_power, dominant_peaks, psd, spectrum_summary
from panto_ros.errors import DataError
from panto_ros.model.kinematics import Kinematics
from panto_ros.model.params import load_params

FS = 1000.0


def test_en50317_statistics_of_a_sine_match_the_closed_form():
    t = np.arange(0, 10.0, 1 / FS)                    # 20 whole periods of 2 Hz
    F = 70.0 + 10.0 * np.sin(2 * np.pi * 2.0 * t)
    st = en50317_stats(F)
    sigma = 10.0 / math.sqrt(2.0)
    assert st['mean'] == pytest.approx(70.0, abs=1e-9)
    assert st['std'] == pytest.approx(sigma, rel=1e-6)
    assert st['stat_max'] == pytest.approx(70.0 + 3 * sigma, rel=1e-6)
    assert st['stat_min'] == pytest.approx(70.0 - 3 * sigma, rel=1e-6)
    assert st['actual_max'] == pytest.approx(80.0, abs=1e-6)
    assert st['actual_min'] == pytest.approx(60.0, abs=1e-6)
    assert st['loss_of_contact_share'] == 0.0


def test_loss_of_contact_share_counts_samples_without_force():
    F = np.array([70.0, 0.0, 0.0, 30.0, -1e-12, 80.0, 75.0, 65.0])  # contact lost in 3 of 8
    assert en50317_stats(F)['loss_of_contact_share'] == pytest.approx(37.5)
    assert contact_force_stats(F)['loss_of_contact_share'] == pytest.approx(37.5)


def test_band_edges_belong_where_the_paper_puts_them():
    # 60 and 80 N are normal (60 <= F <= 80); 50 N is "50-60", 90 N is "80-90"
    F = np.array([49.999, 50.0, 59.999, 60.0, 70.0, 80.0, 80.001, 90.0, 90.001, 120.0])
    s = contact_force_stats(F)
    assert s['share_lt50'] == pytest.approx(10.0)
    assert s['share_50_60'] == pytest.approx(20.0)
    assert s['share_60_80'] == pytest.approx(30.0)
    assert s['share_80_90'] == pytest.approx(20.0)
    assert s['share_gt90'] == pytest.approx(20.0)
    assert s['share_extreme'] == pytest.approx(30.0)
    assert sum(s[k] for k in ('share_lt50', 'share_50_60', 'share_60_80', 'share_80_90',
                              'share_gt90')) == pytest.approx(100.0)


@pytest.mark.parametrize('bad, what', [(np.array([]), 'non-empty'),
                                       (np.array([70.0, np.nan]), 'non-finite')])
def test_bad_force_series_are_refused_with_a_reason(bad, what):
    with pytest.raises(DataError, match=what):
        contact_force_stats(bad)


def test_stabilisation_time_of_an_exponential_approach_is_tau_ln13():
    """F = 70 + 130 exp(-(t - 1)/tau) after first contact at 1 s enters 60-80 N at tau ln 13."""
    tau = 0.2
    t = np.arange(0, 5.0, 1 / FS)
    F = np.where(t < 1.0, 0.0, 70.0 + 130.0 * np.exp(-(t - 1.0) / tau))
    assert stabilisation_time(t, F) == pytest.approx(tau * math.log(13.0), abs=2 / FS)
    r = raising_metrics(t, F)
    assert r['first_contact_time'] == pytest.approx(1.0, abs=1 / FS)
    assert r['raising_time'] == pytest.approx(r['first_contact_time'] + r['stabilisation_time'], abs=1e-9)
    assert r['max_contact_force'] == pytest.approx(200.0, abs=1e-6)


def test_stabilisation_time_is_nan_when_the_force_leaves_the_band_at_the_end():
    t = np.arange(0, 2.0, 1 / FS)
    F = np.where(t < 1.9, 70.0, 95.0)
    assert math.isnan(stabilisation_time(t, F))
    assert math.isnan(stabilisation_time(t, np.zeros_like(t)))       # never in contact


def test_settling_time_of_an_exponential_decay():
    """|A exp(-t/tau)| falls below a band b at tau ln(A/b) after the pulse."""
    tau, A, b = 0.3, 20.0, 0.5
    t = np.arange(0, 8.0, 1 / FS)
    sig = 70.0 + np.where(t >= 0.5, A * np.exp(-(t - 0.5) / tau), 0.0)
    assert settling_time(t, sig, 0.5, b) == pytest.approx(tau * math.log(A / b), abs=3 / FS)


def test_lowering_indices_follow_their_definitions():
    t = np.arange(0, 3.0, 1 / FS)
    x = 0.05 * t                         # zone entered at x = 0.04 -> t1 = 0.8 s
    y_e = 1.6 - 0.8 * t                  # E reaches the stop at 0.17 m at t = 1.7875 s
    a = np.where(t < 1.0, 2.0, 0.0) + np.where(t > 2.0, -30.0, 0.0)
    m = lowering_metrics(t, x, y_e, a, zone_start=0.04, y_stop=0.17, v_e=np.full_like(t, -0.8),
                         F_d=np.full_like(t, 5.0))
    assert m['t1'] == pytest.approx(0.8, abs=1 / FS)
    assert m['t_total'] == pytest.approx(1.43 / 0.8, abs=1 / FS)
    assert m['t2'] == pytest.approx(m['t_total'] - m['t1'])
    assert m['max_acceleration_g'] == pytest.approx(2.0 / 9.81)
    assert m['max_impact_acceleration_g'] == pytest.approx(30.0 / 9.81)
    assert m['impact_speed'] == pytest.approx(0.8)
    assert m['max_damper_force'] == 5.0


def test_psd_recovers_two_sines_and_parseval():
    t = np.arange(0, 20.0, 1 / FS)
    x = 3.0 * np.sin(2 * np.pi * 2.6 * t) + 1.0 * np.sin(2 * np.pi * 5.2 * t + 0.3)
    f, P = psd(x, FS)
    pk = dominant_peaks(f, P, n=3)
    assert [round(p.frequency, 2) for p in pk[:2]] == [2.6, 5.2]
    assert pk[0].psd > pk[1].psd
    # Parseval: the PSD integrates to the variance (9/2 + 1/2 = 5)
    assert band_power(f, P, 0.5 * f[-1], 0.5 * f[-1]) == pytest.approx(5.0, rel=0.02)
    assert pk[0].power_share == pytest.approx(0.9, abs=0.03)


def test_peak_frequency_is_refined_between_bins():
    """A 0.855 Hz sine in a 3.5 s record (bins 0.0714 Hz apart with padding) is found to 0.01 Hz."""
    t = np.arange(0, 3.51, 1 / FS)
    f, P = psd(np.sin(2 * np.pi * 0.855 * t), FS)
    assert dominant_peaks(f, P, n=1)[0].frequency == pytest.approx(0.855, abs=0.01)


@pytest.mark.parametrize('x, fs, what', [(np.ones(4), FS, 'at least 8'),
                                         (np.array([0.0] * 9 + [np.inf]), FS, 'non-finite'),
                                         (np.zeros(100), 0.0, 'sampling frequency')])
def test_psd_refuses_bad_input(x, fs, what):
    with pytest.raises(DataError, match=what):
        psd(x, fs)


def test_link_momentum_factor_equals_finite_differences_of_the_centre_heights():
    """sum m_i dy_i/dalpha from joint positions (no G_f involved) equals G_f / g."""
    p = load_params()
    kin = Kinematics(p)
    m = p.masses
    g = p.geometry

    def centre_heights(a: float) -> float:
        pos = kin.positions(a)
        A, C, D, E, O = pos['A'], pos['C'], pos['D'], pos['E'], pos['O']
        y1 = A[1] + m.l_m1 * (D[1] - A[1]) / g.l1
        y3 = O[1] + m.l_m3 * (C[1] - O[1]) / g.l3
        y4 = C[1] + m.l_m4 * (E[1] - C[1]) / g.l4
        return m.m1 * y1 + m.m3 * y3 + m.m4 * y4

    alphas = np.radians([5.0, 12.0, 20.0, 28.6])
    h = 1e-6
    fd = np.array([(centre_heights(a + h) - centre_heights(a - h)) / (2 * h) for a in alphas])
    assert link_momentum_factor(p, alphas) == pytest.approx(fd, rel=1e-5)


def test_vertical_momentum_of_a_run_and_the_run_metrics_spectra():
    from panto_ros.sim.runner import run
    from panto_ros.sim.scenarios import build
    p = load_params(case=2)
    r = run(build('operating', p, duration=3.512))
    mom = vertical_momentum(r)
    expect = link_momentum_factor(p, r['alpha']) * r['alpha_dot'] + p.head.m_h * r['y_h_dot']
    assert np.allclose(mom, expect)
    m = run_metrics(r)
    v = r.setup.speed
    peaks = m['spectra']['F_c']['peaks_hz']
    # the contact force at 200 km/h carries the dropper and span passing frequencies (Eq. 23)
    assert any(abs(f - v / p.catenary.L_d) < 0.03 * v / p.catenary.L_d for f in peaks)
    for name in ('F_c', 'y_h', 'y_e_dot', 'y_e_ddot'):
        assert len(m['spectra'][name]['peaks_hz']) >= 1
    assert m['contact_force']['stat_max'] == pytest.approx(
        m['contact_force']['mean'] + 3 * m['contact_force']['std'])


def test_spectrum_summary_reports_resolution_and_refuses_short_records():
    t = np.arange(0, 2.0, 1 / FS)
    s = spectrum_summary(t, np.sin(2 * np.pi * 4.0 * t))
    assert s['resolution_hz'] == pytest.approx(0.5)
    assert s['peaks_hz'][0] == pytest.approx(4.0, abs=0.05)
    with pytest.raises(DataError):
        spectrum_summary(t[:3], t[:3])
