"""Step 1: the replay inputs of a damper record and the train / held-out split.

xdot is the measured one if given, else the Savitzky-Golay derivative of x (cubic, window
:data:`SG_WINDOW_S` = 21 ms: flat to < 0.1 % up to 10 Hz).  The same filter smooths the force
and gives Fdot (used by the equation-error predictor of ``series_compliance``).  xddot is the
central difference of xdot (the model file's ``fluid_inertia`` uses the backward one, half a
sample later: the reloaded model then differs by that, see model_file.rms_deviation_N).
"""
from __future__ import annotations

from typing import Any

import numpy as np

from panto_ros.errors import DataError

SG_WINDOW_S = 0.021
"""Savitzky-Golay window [s] of the derivative of x and of the force smoothing (cubic)."""
SG_ORDER = 3
REGIMES = ('extension a-b', 'extension b-c-d', 'compression a-b', 'compression b-c-d')
"""Rows of the error table: sign of xdot x stroke zone (x below / above z0 = s_a/2 - s1)."""
SPEED_BANDS = ((0.0, 0.005), (0.005, 0.03), (0.03, 0.1), (0.1, np.inf))
"""|xdot| bands [m/s] of the residual verdict."""


def odd_window(rate: float, window_s: float) -> int:
    """Odd Savitzky-Golay window [samples] of about ``window_s`` seconds at ``rate`` Hz."""
    n = int(round(window_s * rate))
    n = max(n, SG_ORDER + 2)
    return n if n % 2 else n + 1


def prepare_signals(rec: Any, sg_window_s: float = SG_WINDOW_S) -> tuple[Any, dict[str, Any]]:
    """:class:`~panto_ros.model.damper_effects.Signals` of a record, and how they were made."""
    from scipy.signal import savgol_filter

    from panto_ros.model.damper_effects import Signals
    dt = float(np.median(np.diff(rec.t)))
    win = odd_window(1.0 / dt, sg_window_s)
    if win >= rec.n:
        raise DataError(f'{rec.source}: too short for the {sg_window_s:g} s smoothing window')
    if rec.xdot is not None:
        v = np.asarray(rec.xdot, dtype=float)
        how = 'measured'
    else:
        v = savgol_filter(rec.x, win, SG_ORDER, deriv=1, delta=dt)
        how = f'Savitzky-Golay derivative of x (order {SG_ORDER}, {win} samples = {win * dt * 1e3:.0f} ms)'
    F_s = savgol_filter(rec.force, win, SG_ORDER)
    Fdot = savgol_filter(rec.force, win, SG_ORDER, deriv=1, delta=dt)
    # central difference: the acceleration *at* t_k (the backward difference of fluid_inertia
    # lags by half a sample, which a fit would read as a sub-ms sensor delay)
    sig = Signals(t=np.asarray(rec.t, dtype=float), x=np.asarray(rec.x, dtype=float), v=v,
                  a=np.gradient(v, np.asarray(rec.t, dtype=float)), F=np.asarray(rec.force, dtype=float),
                  F_s=F_s, Fdot=Fdot, T=None if rec.temperature is None else np.asarray(rec.temperature))
    info = {'xdot': how, 'sg_window_samples': win, 'sg_order': SG_ORDER, 'sample_interval_s': dt,
            'xddot': 'central difference of xdot', 'xdot_measured': rec.xdot is not None}
    return sig, info


def regime_masks(x: np.ndarray, v: np.ndarray, z0: float) -> dict[str, np.ndarray]:
    """Boolean masks of :data:`REGIMES` (xdot >= 0 is extension, as in Eq. 41)."""
    ext = v >= 0.0
    ab = x < z0
    return {'extension a-b': ext & ab, 'extension b-c-d': ext & ~ab,
            'compression a-b': ~ext & ab, 'compression b-c-d': ~ext & ~ab}


def fit_indices(train: np.ndarray, rate: float, fit_rate: float = 250.0) -> np.ndarray:
    """Indices of the training samples the fits use: decimated to about ``fit_rate`` Hz
    (the excitation stays below 20 Hz; a 1 kHz record costs four times as much for little)."""
    q = max(1, int(round(rate / fit_rate)))
    idx = np.flatnonzero(train)
    return idx[::q]
