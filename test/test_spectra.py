"""The numpy Welch PSD and peak finder of analysis/spectra.py against scipy.signal (the oracle)."""
from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from panto_ros.analysis.spectra import _local_maxima, psd


@pytest.mark.parametrize('n, nperseg, nfft', [(3511, None, None), (3511, 512, None), (1000, 256, 1001),
                                              (1000, 1000, 1000), (64, 9, 17), (8, None, 9)])
def test_welch_equals_scipy(n, nperseg, nfft):
    rng = np.random.default_rng(n)
    x = 70.0 + rng.normal(size=n) + np.sin(2 * np.pi * 0.86 * np.arange(n) / 1000.0)
    f, P = psd(x, 1000.0, nperseg=nperseg, nfft=nfft)
    m = len(x) if nperseg is None else min(nperseg, len(x))
    f0, P0 = signal.welch(x, fs=1000.0, window='hann', nperseg=m, nfft=4 * m if nfft is None else max(nfft, m),
                          detrend='constant', scaling='density')
    np.testing.assert_allclose(f, f0, rtol=1e-14, atol=0.0)
    np.testing.assert_allclose(P, P0, rtol=1e-9, atol=1e-12 * P0.max())


def test_no_detrend_equals_scipy():
    x = np.linspace(0.0, 3.0, 700) ** 2
    f, P = psd(x, 100.0, nperseg=128, detrend=False)
    f0, P0 = signal.welch(x, fs=100.0, window='hann', nperseg=128, nfft=512, detrend=False)
    np.testing.assert_allclose(P, P0, rtol=1e-9, atol=1e-12 * P0.max())


def test_local_maxima_equal_find_peaks_with_plateaus():
    rng = np.random.default_rng(3)
    for _ in range(200):
        x = np.round(rng.normal(size=int(rng.integers(1, 60))), 1)   # rounding makes plateaus
        np.testing.assert_array_equal(_local_maxima(x), signal.find_peaks(x)[0])
