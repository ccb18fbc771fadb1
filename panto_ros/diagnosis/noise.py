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


