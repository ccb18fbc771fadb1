"""Online loop-delay measurement and forward-prediction delay compensation.

Delay measurement: normalised cross-correlation
------------------------------------------------
The bridge feeds one pair per control cycle: the stroke it *commanded* in this cycle and the
latest stroke the bench *measured*.  :class:`DelayEstimator` keeps, for every lag
``k = 0..max_lag``, the sums of ``c[n-k] m[n]``, ``c[n-k]``, ``c[n-k]^2``, ``m[n]`` and
``m[n]^2`` in blocks of ``block`` samples; a window is the last ``window // block`` blocks.  At
each block end it forms the Pearson correlation ``rho_k`` of the window, takes the best lag and
refines it by a parabola through its neighbours (sub-sample resolution).

Why this and not echoed alive counters: an echoed counter only times the *communication*
(host -> bench -> host).  What the HIL loop needs is the delay between the motion the simulation
asked for and the motion the damper actually made, which adds the bench controller's transport
delay and the actuator's phase lag; only the measured stroke contains those.  The bridge reports
the counter-echo link latency separately, as a diagnostic.

Cost: ``3 (max_lag + 1)`` multiply-adds per sample plus ``O(max_lag * window/block)`` per block,
pure Python, no numpy; summation is per block, so no running-sum drift.

Range: with ``decimation = D`` the estimator correlates averages of ``D`` consecutive samples
(a boxcar low-pass, step ``D dt``), so a long lag range costs ``1/D`` of the full-rate one.  The
bridge runs two: a full-rate one over 0..``delay.max_delay_s`` (30 ms, sub-millisecond accuracy
for compensation) and a decimated one over 0..``delay.range_s`` (250 ms at 5 ms steps, parabola
refinement to ~1 ms) so that a loop delay far above the watchdogs is still *measured* and can be
refused (issue 13 item 5: 80 ms was reported as ``nan``).

Limits: the estimate needs excitation (stroke standard deviation >= ``min_excitation``) and a
clear peak (``rho >= min_correlation``); a peak at the edge of the lag range is rejected.  With
strongly periodic motion the correlation has side peaks every period; keep ``max_delay`` below
half the shortest period of interest.  The estimate is a delay *at the excitation frequencies*
(the actuator's phase delay varies with frequency).

Forward prediction
------------------
:class:`ForwardPredictor` shifts the target ahead by ``tau`` with a polynomial (Horiuchi-type)
extrapolation that uses the target velocity the simulation provides (exact) and an acceleration
obtained by differencing it through a first-order low-pass:

* order 1: ``s + tau v``
* order 2: ``s + tau v + tau^2 a / 2``

and the commanded velocity ``v + tau a`` (the derivative of the predicted stroke).  ``tau`` is
clipped to ``max_delay`` and slewed at ``tau_rate`` [s/s] so a change of the estimate does not
step the command.  The amplitude error of order ``p`` grows like ``(omega tau)^(p+1)/(p+1)!``:
order 1 stays within ~2 % for ``omega tau < 0.2`` (5 Hz at 6 ms).  Prediction raises the gain at
high frequency (noise, stiff end stops) and can destabilise a stiff coupled loop; some
predictor-integrator pairs are unstable even with the delay known exactly.  Use it for
excitation well below ``1 / (2 pi tau)`` and verify stability per configuration.
"""
from __future__ import annotations

from collections import deque
from dataclasses import dataclass
import math


@dataclass(frozen=True)
class DelayEstimate:
    """Result of one window.

    Attributes
    ----------
    delay_s : float
        Estimated delay [s] (``nan`` if never valid).
    valid : bool
        The last window passed the excitation and correlation checks.
    correlation : float
        Peak correlation coefficient of the last window (``nan`` before the first window).
    std_command_m : float
        Standard deviation of the commanded stroke over the last window [m].
    windows : int
        Number of windows evaluated.
    reason : str
        Why the last window was rejected ('' if valid).
    """

    delay_s: float = math.nan
    valid: bool = False
    correlation: float = math.nan
    std_command_m: float = 0.0
    windows: int = 0
    reason: str = 'no data'


class DelayEstimator:
    """Sliding-window cross-correlation estimate of the command -> measurement delay.

    Parameters
    ----------
    dt : float
        Sample period [s] (the control period).
    window_s : float
        Window length [s].
    block_s : float
        Update interval [s]; the window slides by one block.
    max_delay_s : float
        Largest delay searched [s].
    min_excitation_m : float
        Minimum standard deviation of the commanded stroke over a window [m].
    min_correlation : float
        Minimum peak correlation coefficient (0..1).
    decimation : int
        Correlate means of this many consecutive samples (lag step ``decimation * dt``).
    """

    def __init__(self, dt: float, window_s: float = 1.0, block_s: float = 0.1,
                 max_delay_s: float = 0.03, min_excitation_m: float = 2e-4,
                 min_correlation: float = 0.9, decimation: int = 1) -> None:
        if not dt > 0:
            raise ValueError(f'dt = {dt!r}: must be > 0')
        if int(decimation) < 1:
            raise ValueError(f'decimation = {decimation!r}: must be >= 1')
        self.decimation = int(decimation)
        self._dec_n = 0
        self._dec_c = self._dec_m = 0.0
        dt = dt * self.decimation
        self.dt = dt
        self.block = max(1, round(block_s / dt))
        self.n_blocks = max(1, round(window_s / (self.block * dt)))
        self.max_lag = max(2, round(max_delay_s / dt))
        if self.max_lag + 2 > self.block * self.n_blocks:
            raise ValueError('window too short for max_delay')
        self.min_excitation = min_excitation_m
        self.min_correlation = min_correlation
        self.reset()

    def reset(self) -> None:
        """Drop all samples (the last estimate value is kept, marked invalid)."""
        lags = self.max_lag + 1
        self._hist: deque[float] = deque(maxlen=lags)
        self._blocks: deque[tuple[list[float], list[float], list[float], float, float]] = deque(
            maxlen=self.n_blocks)
        self._cm = [0.0] * lags
        self._c = [0.0] * lags
        self._cc = [0.0] * lags
        self._m = 0.0
        self._mm = 0.0
        self._count = 0
        self._dec_n = 0
        self._dec_c = self._dec_m = 0.0
        prev = getattr(self, 'estimate', DelayEstimate())
        self.estimate = DelayEstimate(prev.delay_s, False, math.nan, 0.0, prev.windows,
                                      'reset')

    def push(self, command: float, measured: float) -> bool:
        """Add one sample pair.

        Parameters
        ----------
        command : float
            Stroke commanded in this cycle [m].
        measured : float
            Latest measured stroke [m].

        Returns
        -------
        bool
            ``True`` if a window was evaluated (``estimate`` updated).
        """
        if self.decimation > 1:
            self._dec_n += 1
            self._dec_c += command
            self._dec_m += measured
            if self._dec_n < self.decimation:
                return False
            command, measured = self._dec_c / self._dec_n, self._dec_m / self._dec_n
            self._dec_n = 0
            self._dec_c = self._dec_m = 0.0
        hist = self._hist
        hist.appendleft(command)
        if len(hist) < hist.maxlen:  # type: ignore[operator]
            return False
        cm, c, cc = self._cm, self._c, self._cc
        for k, ck in enumerate(hist):
            cm[k] += ck * measured
            c[k] += ck
            cc[k] += ck * ck
        self._m += measured
        self._mm += measured * measured
        self._count += 1
        if self._count < self.block:
            return False
        self._blocks.append((cm, c, cc, self._m, self._mm))
        lags = self.max_lag + 1
        self._cm, self._c, self._cc = [0.0] * lags, [0.0] * lags, [0.0] * lags
        self._m = self._mm = 0.0
        self._count = 0
        if len(self._blocks) < self.n_blocks:
            return False
        self._evaluate()
        return True

    def _evaluate(self) -> None:
        lags = self.max_lag + 1
        n = float(self.block * self.n_blocks)
        s_cm = [0.0] * lags
        s_c = [0.0] * lags
        s_cc = [0.0] * lags
        s_m = s_mm = 0.0
        for b_cm, b_c, b_cc, b_m, b_mm in self._blocks:
            for k in range(lags):
                s_cm[k] += b_cm[k]
                s_c[k] += b_c[k]
                s_cc[k] += b_cc[k]
            s_m += b_m
            s_mm += b_mm
        var_m = s_mm / n - (s_m / n) ** 2
        rho = []
        for k in range(lags):
            var_c = s_cc[k] / n - (s_c[k] / n) ** 2
            cov = s_cm[k] / n - (s_c[k] / n) * (s_m / n)
            den = var_c * var_m
            rho.append(cov / math.sqrt(den) if den > 0.0 else 0.0)
        var_c0 = max(s_cc[0] / n - (s_c[0] / n) ** 2, 0.0)
        std_c = math.sqrt(var_c0)
        best = max(range(lags), key=rho.__getitem__)
        peak = rho[best]
        windows = self.estimate.windows + 1
        prev = self.estimate.delay_s
        reason = ''
        if std_c < self.min_excitation:
            reason = f'excitation {std_c:.3g} m < {self.min_excitation:.3g} m'
        elif peak < self.min_correlation:
            reason = f'correlation {peak:.3f} < {self.min_correlation:.3f}'
        elif best == 0 or best == lags - 1:
            reason = f'peak at the edge of the lag range (lag {best})'
        if reason:
            self.estimate = DelayEstimate(prev, False, peak, std_c, windows, reason)
            return
        y0, y1, y2 = rho[best - 1], rho[best], rho[best + 1]
        curv = y0 - 2.0 * y1 + y2
        frac = 0.5 * (y0 - y2) / curv if curv < 0.0 else 0.0
        frac = min(0.5, max(-0.5, frac))
        self.estimate = DelayEstimate((best + frac) * self.dt, True, peak, std_c, windows, '')


class ForwardPredictor:
    """Polynomial forward prediction of the commanded motion over a delay ``tau``.

    Parameters
    ----------
    dt : float
        Control period [s].
    order : int
        1 or 2 (see module docstring).
    max_delay_s : float
        Largest delay compensated [s].
    tau_rate : float
        Slew rate of the applied delay [s/s].
    accel_filter_s : float
        Time constant of the low-pass on the differenced acceleration [s].
    """

    def __init__(self, dt: float, order: int = 1, max_delay_s: float = 0.01,
                 tau_rate: float = 0.01, accel_filter_s: float = 0.005) -> None:
        if order not in (1, 2):
            raise ValueError(f'order = {order!r}: must be 1 or 2')
        self.dt = dt
        self.order = order
        self.max_delay_s = max_delay_s
        self.tau_rate = tau_rate
        self._alpha = dt / (accel_filter_s + dt)
        self.reset()

    def reset(self) -> None:
        """Restart from ``tau = 0`` with no acceleration history."""
        self.tau = 0.0
        self._v_prev: float | None = None
        self._accel = 0.0

    def predict(self, stroke: float, velocity: float, tau_target: float, dt: float | None = None
                ) -> tuple[float, float]:
        """Predict ``(stroke, velocity)`` ``tau`` ahead.

        Parameters
        ----------
        stroke, velocity : float
            Target stroke [m] and velocity [m/s] of this cycle (finite).
        tau_target : float
            Delay to compensate [s] (clipped to ``[0, max_delay_s]``; ``nan`` holds ``tau``).
        dt : float, optional
            Actual period of this cycle [s].

        Returns
        -------
        tuple of float
            Predicted stroke [m] and velocity [m/s].
        """
        step = self.dt if dt is None or not dt > 0 else dt
        if self._v_prev is not None:
            raw = (velocity - self._v_prev) / step
            self._accel += self._alpha * (raw - self._accel)
        self._v_prev = velocity
        if math.isfinite(tau_target):
            target = min(max(tau_target, 0.0), self.max_delay_s)
            d_max = self.tau_rate * step
            self.tau += min(max(target - self.tau, -d_max), d_max)
        tau, acc = self.tau, self._accel
        s_pred = stroke + tau * velocity
        if self.order == 2:
            s_pred += 0.5 * tau * tau * acc
        return s_pred, velocity + tau * acc
