"""Power spectral densities and their dominant peaks (Figs. 9b-12b, 14b, 16c-18b).

The paper reads "main frequencies" off PSD plots of the contact force, the collector height,
the velocity and acceleration of joint E and the vertical momentum.  Here a PSD is Welch's
estimate (as :func:`scipy.signal.welch`, Hann window, mean removed; computed in numpy) and a
dominant peak is a local maximum of the PSD (as :func:`scipy.signal.find_peaks`), ranked by height, its frequency
refined by a parabola through the three bins around it (the usual quadratic interpolation of a
spectral peak; it is exact for a Gaussian peak shape in log power).

Procedure used everywhere (``panto run``, ``panto reproduce``, sweeps):

1. take the signal over the metrics window (spans 5-7 for the operating study, the whole run
   after the disturbance for pulses and lowering);
2. :func:`psd` with segments as long as the record (``nperseg=None``): for a record of 3 spans
   the span-passing harmonics fall exactly on bins, as in a single-segment periodogram;
3. :func:`dominant_peaks` between ``fmin`` and ``fmax``, peaks below ``rel_height`` of the
   largest discarded.
"""
from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from panto_ros.errors import DataError


class Peak(NamedTuple):
    """One PSD peak: frequency [Hz], PSD value [unit^2/Hz], share of the total power [-]."""

    frequency: float
    psd: float
    power_share: float


def psd(x: np.ndarray, fs: float, *, nperseg: int | None = None, nfft: int | None = None,
        detrend: str = 'constant') -> tuple[np.ndarray, np.ndarray]:
    """Welch PSD of a uniformly sampled signal.

    Parameters
    ----------
    x : ndarray, shape (n,)
        Signal, any unit u.
    fs : float
        Sampling frequency [Hz].
    nperseg : int, optional
        Segment length [samples]; default the whole record (one Hann-windowed segment).
    nfft : int, optional
        FFT length [samples] (zero padding for a finer grid); default ``4 * nperseg``.
    detrend : str
        Passed to :func:`scipy.signal.welch` ('constant' removes the mean).

    Returns
    -------
    f : ndarray
        Frequencies [Hz].
    P : ndarray
        One-sided PSD [u^2/Hz].

    Raises
    ------
    DataError
        For fewer than 8 samples, non-finite samples or a non-positive sampling frequency.
    """
    x = np.asarray(x, dtype=float)
    if x.ndim != 1 or len(x) < 8:
        raise DataError(f'psd needs a 1-D signal of at least 8 samples, got shape {x.shape}')
    if not np.all(np.isfinite(x)):
        raise DataError(f'psd: signal has {np.count_nonzero(~np.isfinite(x))} non-finite samples')
    if not (math.isfinite(fs) and fs > 0.0):
        raise DataError(f'psd: sampling frequency fs = {fs!r} Hz must be finite and > 0')
    n = len(x) if nperseg is None else int(min(nperseg, len(x)))
    nfft = 4 * n if nfft is None else max(int(nfft), n)
    if detrend not in ('constant', False):
        from scipy import signal
        return signal.welch(x, fs=fs, window='hann', nperseg=n, nfft=nfft, detrend=detrend,
                            scaling='density')
    return _welch(x, fs, n, nfft, detrend == 'constant')


def _welch(x: np.ndarray, fs: float, n: int, nfft: int, remove_mean: bool) -> tuple[np.ndarray, np.ndarray]:
    """:func:`scipy.signal.welch` with a periodic Hann window, half-overlapping segments,
    density scaling and the mean over segments, in numpy (importing scipy.signal costs 0.5-1.3 s,
    more than a ``panto run``); ``test_spectra`` checks it against scipy's."""
    win = 0.5 - 0.5 * np.cos(2.0 * np.pi * np.arange(n) / n) if n > 1 else np.ones(1)
    step = n - n // 2
    nseg = (len(x) - n // 2) // step
    seg = np.lib.stride_tricks.as_strided(x, shape=(nseg, n), strides=(step * x.strides[0], x.strides[0]))
    if remove_mean:
        seg = seg - seg.mean(axis=1, keepdims=True)
    X = np.fft.rfft(seg * win, n=nfft, axis=1)
    P = (X.real ** 2 + X.imag ** 2) / (fs * float(np.sum(win * win)))
    if nfft % 2:
        P[:, 1:] *= 2.0
    else:
        P[:, 1:-1] *= 2.0
    return np.fft.rfftfreq(nfft, 1.0 / fs), P.mean(axis=0)


def _local_maxima(x: np.ndarray) -> np.ndarray:
    """Indices of the local maxima of x, plateaus at their middle (left) sample: the peaks of
    :func:`scipy.signal.find_peaks` without conditions."""
    d = np.diff(x)
    nz = np.flatnonzero(d)                       # where the signal changes
    if len(nz) < 2:
        return np.zeros(0, dtype=np.intp)
    rise = d[nz[:-1]] > 0.0
    fall = d[nz[1:]] < 0.0
    k = np.flatnonzero(rise & fall)
    left, right = nz[k] + 1, nz[k + 1]           # the plateau (or single sample) of each peak
    return (left + right) // 2


def dominant_peaks(f: np.ndarray, P: np.ndarray, *, n: int = 3, fmin: float = 0.1,
                   fmax: float | None = None, rel_height: float = 0.01) -> list[Peak]:
    """The n largest local maxima of a PSD, by decreasing height.

    Parameters
    ----------
    f, P : ndarray
        Frequencies [Hz] (uniform grid) and PSD [u^2/Hz] from :func:`psd`.
    n : int
        Number of peaks to return at most.
    fmin, fmax : float
        Frequency range searched [Hz] (the mean and slow drift lie below ``fmin``).
    rel_height : float
        Peaks lower than this fraction of the highest one in range are ignored.

    Returns
    -------
    list of Peak
        Refined frequency, PSD value at the bin and the peak's share of the total power
        (its bins down to the neighbouring minima over the total over ``f >= fmin``).
    """
    f = np.asarray(f, dtype=float)
    P = np.asarray(P, dtype=float)
    if f.shape != P.shape or f.ndim != 1 or len(f) < 3:
        raise DataError(f'dominant_peaks: f and P must be equal 1-D arrays, got {f.shape}, {P.shape}')
    fmax = f[-1] if fmax is None else fmax
    sel = np.flatnonzero((f >= fmin) & (f <= fmax))
    if len(sel) < 3:
        return []
    Ps = P[sel]
    idx = _local_maxima(Ps)
    if len(idx) == 0:
        return []
    top = Ps[idx].max()
    if top <= 0.0:
        return []
    idx = idx[Ps[idx] >= rel_height * top]
    idx = idx[np.argsort(Ps[idx])[::-1]][:n]
    df = f[1] - f[0]
    total = float(np.sum(P[f >= fmin]))
    out = []
    for i in idx:
        k = sel[i]
        fk = f[k]
        if 0 < k < len(P) - 1 and P[k - 1] > 0.0 and P[k + 1] > 0.0 and P[k] > 0.0:
            a, b, c = math.log(P[k - 1]), math.log(P[k]), math.log(P[k + 1])
            den = a - 2.0 * b + c
            if den < 0.0:
                fk = fk + 0.5 * (a - c) / den * df
        lo = k
        while lo > 0 and P[lo - 1] < P[lo]:
            lo -= 1
        hi = k
        while hi < len(P) - 1 and P[hi + 1] < P[hi]:
            hi += 1
        share = float(np.sum(P[lo:hi + 1]) / total) if total > 0.0 else math.nan
        out.append(Peak(float(fk), float(P[k]), share))
    return out


def band_power(f: np.ndarray, P: np.ndarray, f0: float, half_width: float) -> float:
    """Integral of the PSD over f0 +- half_width [u^2] (energy "at a main frequency")."""
    m = (f >= f0 - half_width) & (f <= f0 + half_width)
    if not np.any(m):
        return 0.0
    from scipy.integrate import trapezoid
    return float(trapezoid(P[m], f[m])) if np.count_nonzero(m) > 1 else float(P[m][0] * (f[1] - f[0]))


def spectrum_summary(t: np.ndarray, x: np.ndarray, *, n: int = 3, fmin: float = 0.1,
                     fmax: float = 30.0) -> dict[str, Any]:
    """PSD peaks of a time series as a JSON-friendly dict.

    Parameters
    ----------
    t : ndarray
        Uniform time [s].
    x : ndarray
        Signal.

    Returns
    -------
    dict
        ``peaks_hz`` (list of frequencies [Hz]), ``peaks_psd``, ``peaks_share``, ``fs`` [Hz],
        ``resolution_hz`` (bin spacing of the unpadded record, 1/T).
    """
    t = np.asarray(t, dtype=float)
    if len(t) < 8:
        raise DataError(f'spectrum_summary needs at least 8 samples, got {len(t)}')
    d = np.sort(np.diff(t))                   # the median step (np.median imports numpy.ma)
    m = len(d) // 2
    dt = float(d[m]) if len(d) % 2 else float(0.5 * (d[m - 1] + d[m]))
    if not dt > 0.0:
        raise DataError('spectrum_summary: time must increase')
    f, P = psd(x, 1.0 / dt)
    peaks = dominant_peaks(f, P, n=n, fmin=fmin, fmax=fmax)
    return {'peaks_hz': [p.frequency for p in peaks], 'peaks_psd': [p.psd for p in peaks],
            'peaks_share': [p.power_share for p in peaks], 'fs': 1.0 / dt,
            'resolution_hz': 1.0 / (len(t) * dt)}
