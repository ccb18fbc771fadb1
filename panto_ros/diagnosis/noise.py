"""Step 2: measurement noise from the data, and the residual noise floor it implies.

The force, stroke and (if measured) stroke-rate noise are estimated from the 4th differences of
each signal: for white noise of standard deviation s, ``var(D^4 n) = 70 s^2``, while the
motion of a damper bench (below 20 Hz at 1 kHz) contributes ``(2 sin(pi f/fs))^4 ~ 1e-5`` of its
amplitude -- far below the noise.  The median absolute deviation makes the estimate robust to
the few samples where the force jumps (a relief valve opening at a few mm/s).

The *noise floor* of a model's residual is what a perfect model would leave: the force noise
plus the model's response to the input noise (noisy x and xdot through the force law; where
xdot is the Savitzky-Golay derivative of x, through that filter; the force noise through the
smoothed force a series-compliance predictor reads).  It is computed by driving
the model with a synthetic copy of the estimated input noise (Monte Carlo, fixed seed).

Which samples the record can judge at all is :func:`direction_known`: a relief law's force
steps by F_const where the rate changes sign, so a sample whose direction of motion the record
does not resolve is an outlier of 2 F_const whatever the model.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

MAD_TO_SIGMA = 1.4826
"""sigma / MAD of a Gaussian."""
D4_GAIN = math.sqrt(70.0)
"""Standard deviation of the 4th difference of unit white noise."""


def white_noise_sigma(y: np.ndarray) -> float:
    """Standard deviation [unit of y] of the white noise in a smooth signal (robust)."""
    d = np.diff(np.asarray(y, dtype=float), 4)
    if d.size < 10:
        return 0.0
    return float(MAD_TO_SIGMA * np.median(np.abs(d - np.median(d))) / D4_GAIN)


def estimate(sig: Any, info: dict[str, Any]) -> dict[str, Any]:
    """Noise of the force [N], stroke [m] and, if measured, stroke rate [m/s]."""
    out = {'force_N': white_noise_sigma(sig.F), 'x_m': white_noise_sigma(sig.x),
           'method': 'robust (MAD) 4th difference, var(D^4 n) = 70 sigma^2'}
    out['xdot_m_s'] = white_noise_sigma(sig.v) if info.get('xdot_measured') else None
    return out


def input_noise(sig: Any, info: dict[str, Any], noise: dict[str, Any],
                seed: int = 12345) -> dict[str, np.ndarray]:
    """A synthetic copy of the input noise: of x [m], xdot [m/s], and of the smoothed force
    [N] and its derivative [N/s] (which the series-compliance predictor reads)."""
    from scipy.signal import savgol_filter
    rng = np.random.default_rng(seed)
    n = sig.t.size
    nx = rng.normal(0.0, noise['x_m'], n)
    if info.get('xdot_measured'):
        nv = rng.normal(0.0, noise['xdot_m_s'] or 0.0, n)
    else:
        nv = savgol_filter(nx, info['sg_window_samples'], info['sg_order'], deriv=1,
                           delta=info['sample_interval_s'])
    w, o, dt = info['sg_window_samples'], info['sg_order'], info['sample_interval_s']
    nF = rng.normal(0.0, noise['force_N'], n)
    return {'x': nx, 'v': nv, 'F_s': savgol_filter(nF, w, o), 'Fdot': savgol_filter(nF, w, o, deriv=1, delta=dt)}


DIRECTION_WINDOW_S = 0.061
"""Window [s] of the second, wide Savitzky-Golay derivative of x that must also exceed its own
noise band (cubic): its noise is ~ (61/21)^1.5 = 5x lower than the 21 ms derivative's (chosen:
about 3x signals.SG_WINDOW_S, still short against the 0.4-15 Hz excitation blocks, 1/4 period
at 4 Hz)."""


def direction_known(sig: Any, info: dict[str, Any], nzs: dict[str, np.ndarray],
                    sigmas: float) -> tuple[np.ndarray, dict[str, Any]]:
    """Samples whose direction of motion the record resolves, and the thresholds used.

    A sample is kept when |xdot| exceeds ``sigmas`` standard deviations of the rate noise AND a
    wide (:data:`DIRECTION_WINDOW_S`) derivative of x exceeds ``sigmas`` of *its* noise,
    away from the record's ends (where the filters extrapolate).  Why the
    second test: a 3-sigma band on xdot alone keeps 0.3 % of the samples of a bench at rest --
    a few in each of its thousands of standstill samples -- and each one is a 2 F_const outlier
    of any relief law (measured: 7 such samples carried 82 % of the residual of an effect-free
    record, dev seed 2026 #23; 1 sample at the record's first, 66 %, seed 2029 #30).  At rest
    the wide derivative is five times quieter, so the two together rarely both cross their
    bands by chance.
    """
    from scipy.signal import savgol_filter

    from panto_ros.diagnosis.signals import SG_ORDER, odd_window
    dt = info['sample_interval_s']
    v_band = sigmas * float(np.std(nzs['v']))
    w = odd_window(1.0 / dt, DIRECTION_WINDOW_S)
    n = sig.x.size
    keep = np.abs(sig.v) >= v_band
    band_w = 0.0
    if w < n:
        vw = savgol_filter(sig.x, w, SG_ORDER, deriv=1, delta=dt)
        band_w = sigmas * float(np.std(savgol_filter(nzs['x'], w, SG_ORDER, deriv=1, delta=dt)))
        # magnitude only: a sign-agreement test would also drop the first ~10 ms after each
        # reversal, where the wide window still averages the other direction -- where a dead
        # band's lost motion sits
        keep &= np.abs(vw) >= band_w
        keep[:w // 2] = False
        keep[n - w // 2:] = False
    return keep, {'rate_band_m_s': v_band, 'wide_rate_band_m_s': band_w,
                  'wide_window_s': w * dt, 'sigmas': sigmas}
