"""Shared fitting and model-selection helpers of ``panto diagnose`` (damper and pantograph level).

The damper level (:mod:`panto_ros.diagnosis`) uses the split, scores, effective sample size and
:func:`fit_least_squares`, with its own noise-aware test (:mod:`panto_ros.diagnosis.selection`);
:class:`SignificanceRule` is the pantograph level's rule.

The API is deliberately small:

* :func:`block_split` -- interleaved train / held-out masks over time (blocked cross-validation);
* :func:`nrmse` and :func:`gain` -- the validation error and the relative improvement;
* :func:`effective_n` and :func:`information_criteria` -- Gaussian AIC/BIC with the sample size
  corrected for autocorrelated residuals;
* :func:`fit_least_squares` -- a bounded :func:`scipy.optimize.least_squares` fit with named
  parameters, standard errors and the effective sample size, returned as a :class:`Fit`;
* :class:`SignificanceRule` -- when a candidate effect counts as the cause.

Usage
-----
1. ``train, held = block_split(t)``
2. ``fit = fit_least_squares(lambda p: (model(p) - y)[train], x0, lower, upper, names)``
3. ``nrmse(y, model(fit.x), held)`` for every candidate and for the reference (baseline) model;
4. ``ic = information_criteria(fit.rss, fit.n, fit.k, n_eff=ref.n_eff)``;
5. ``ok, reason = SignificanceRule().check(nrmse_ref, nrmse_cand, bic_ref, bic_cand, z_size)``.

Nothing here knows about dampers or pantographs; the callers supply the residual functions.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np
from scipy.optimize import least_squares

__all__ = ['block_split', 'nrmse', 'gain', 'effective_n', 'information_criteria', 'Fit',
           'fit_least_squares', 'SignificanceRule', 'DEFAULT_RULE']


def block_split(t: np.ndarray, block_s: float | None = None, every: int = 3,
                offset: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """Interleaved blocked split of a time base into training and held-out samples.

    The record is cut into consecutive blocks of ``block_s`` seconds; block ``k`` is held out
    when ``k % every == offset``, so about 1/``every`` of the data is held out and every part
    of an excitation programme appears in both sets.  Blocks (not single samples) keep the
    held-out residuals nearly independent of the training ones.

    Parameters
    ----------
    t : ndarray, shape (n,)
        Time [s], increasing.
    block_s : float, optional
        Block length [s]; default ``clip(duration / 30, 0.5, 2.0)``.
    every, offset : int
        Hold out block k when ``k % every == offset``.

    Returns
    -------
    train, held : ndarray of bool, shape (n,)

    Raises
    ------
    ValueError
        If the record is too short to give at least one block of each kind.
    """
    t = np.asarray(t, dtype=float)
    duration = float(t[-1] - t[0]) if t.size else 0.0
    if block_s is None:
        block_s = min(max(duration / 30.0, 0.5), 2.0)
    if block_s <= 0.0:
        raise ValueError(f'block_s = {block_s!r}: must be > 0')
    k = np.floor((t - t[0]) / block_s).astype(int)
    held = (k % every) == offset
    train = ~held
    if not held.any() or not train.any():
        raise ValueError(f'record of {duration:.3g} s is too short for a train/held-out split '
                         f'with {block_s:.3g} s blocks')
    return train, held


def nrmse(measured: np.ndarray, predicted: np.ndarray, mask: np.ndarray | None = None) -> float:
    """Normalised RMS error: RMS(measured - predicted) / std(measured) over ``mask`` [-].

    0 is a perfect fit; 1 is no better than the mean of the measured signal.
    """
    y = np.asarray(measured, dtype=float)
    p = np.asarray(predicted, dtype=float)
    if mask is not None:
        y, p = y[mask], p[mask]
    scale = float(np.std(y))
    if not scale > 0.0:
        return math.nan
    return float(np.sqrt(np.mean((y - p) ** 2)) / scale)


def gain(before: float, after: float) -> float:
    """Relative improvement ``(before - after) / before`` of an error measure [-]."""
    if not before > 0.0:
        return 0.0
    return float((before - after) / before)


def effective_n(residual: np.ndarray) -> float:
    """Effective number of independent samples of an autocorrelated residual.

    AR(1) approximation ``n (1 - rho1) / (1 + rho1)`` with the lag-1 autocorrelation rho1
    (clipped to [0, 0.999]); a white residual gives n.  Sampled at 1 kHz, even an
    excellent model leaves residuals that are correlated over many samples, and a plain
    ``n`` would make the information criteria and standard errors far too confident.
    """
    r = np.asarray(residual, dtype=float)
    r = r - r.mean()
    n = r.size
    den = float(np.dot(r, r))
    if n < 3 or den <= 0.0:
        return float(n)
    rho = float(np.dot(r[1:], r[:-1]) / den)
    rho = min(max(rho, 0.0), 0.999)
    return max(float(n) * (1.0 - rho) / (1.0 + rho), 2.0)


def information_criteria(rss: float, n: int, k: int, n_eff: float | None = None) -> dict[str, float]:
    """Gaussian AIC and BIC of a least-squares fit.

    ``AIC = m ln(RSS/n) + 2k`` and ``BIC = m ln(RSS/n) + k ln(m)`` with ``m = n_eff`` (the
    effective sample size, :func:`effective_n`; default ``n``).  Compare candidates only with the
    same ``n`` and ``n_eff`` (use the reference model's ``n_eff`` for all).
    """
    m = float(n if n_eff is None else n_eff)
    if rss <= 0.0:
        rss = 1e-300
    ll = m * math.log(rss / n)
    return {'aic': ll + 2.0 * k, 'bic': ll + k * math.log(m), 'n': int(n), 'n_eff': m, 'k': int(k)}


@dataclass
class Fit:
    """Result of :func:`fit_least_squares`.

    Attributes
    ----------
    names : list of str
    x : ndarray, shape (k,)
        Fitted values (the caller's units).
    se : ndarray, shape (k,)
        Standard errors from the Jacobian, inflated by ``sqrt(n / n_eff)``.
    rss : float
        Residual sum of squares at the optimum.
    n, n_eff : int, float
        Number of residuals and effective sample size (:func:`effective_n`).
    nfev : int
    success : bool
    message : str
    residual : ndarray, shape (n,)
    """

    names: list[str]
    x: np.ndarray
    se: np.ndarray
    rss: float
    n: int
    n_eff: float
    nfev: int
    success: bool
    message: str
    residual: np.ndarray = field(repr=False)

    @property
    def k(self) -> int:
        """Number of fitted parameters."""
        return len(self.names)

    @property
    def params(self) -> dict[str, float]:
        """Fitted values by name."""
        return {n: float(v) for n, v in zip(self.names, self.x)}

    def z(self, name: str, null: float = 0.0) -> float:
        """Distance of a parameter from its null value in standard errors."""
        i = self.names.index(name)
        se = float(self.se[i])
        if not se > 0.0:
            return math.inf if self.x[i] != null else 0.0
        return abs(float(self.x[i]) - null) / se


def fit_least_squares(fun: Callable[[np.ndarray], np.ndarray], x0: Sequence[float],
                      lower: Sequence[float], upper: Sequence[float], names: Sequence[str],
                      x_scale: Sequence[float] | None = None, max_nfev: int = 200,
                      diff_step: float | None = None,
                      scale: Sequence[float] | None = None,
                      jac: Callable[[np.ndarray], np.ndarray] | None = None) -> Fit:
    """Bounded nonlinear least squares with named parameters and honest standard errors.

    Parameters
    ----------
    fun : callable
        ``fun(x) -> residuals`` (1-D array).
    x0, lower, upper : sequence of float, shape (k,)
        Initial guess and bounds (``x0`` is clipped into the bounds).
    names : sequence of str, shape (k,)
    x_scale : sequence of float, optional
        Typical magnitude of each parameter (default: ``max(|x0|, (upper-lower)/100)``).
    max_nfev : int
        Budget of residual evaluations.
    diff_step : float, optional
        Relative finite-difference step (scipy's meaning).
    scale : sequence of float, optional
        Work on ``x / scale`` internally (parameters of very different magnitudes, e.g. a
        compliance of 1e-6 m/N next to a damping of 1e4 N s/m); results are in ``x`` units.
    jac : callable, optional
        ``jac(x) -> d fun / d x``, shape (n, k); default finite differences (``2-point``).

    Returns
    -------
    Fit
    """
    if scale is not None:
        sc = np.asarray(scale, dtype=float)
        if np.any(sc <= 0.0):
            raise ValueError(f'scale must be > 0, got {sc}')
        inner = fit_least_squares(lambda u: fun(u * sc), np.asarray(x0, dtype=float) / sc,
                                  np.asarray(lower, dtype=float) / sc,
                                  np.asarray(upper, dtype=float) / sc, names,
                                  x_scale=np.ones_like(sc), max_nfev=max_nfev, diff_step=diff_step,
                                  jac=None if jac is None else (lambda u: jac(u * sc) * sc))
        inner.x = inner.x * sc
        inner.se = inner.se * sc
        return inner
    lo = np.asarray(lower, dtype=float)
    hi = np.asarray(upper, dtype=float)
    x0 = np.clip(np.asarray(x0, dtype=float), lo, hi)
    if x_scale is None:
        span = np.where(np.isfinite(hi - lo), (hi - lo) / 100.0, 1.0)
        xs = np.maximum(np.abs(x0), span)
        xs[xs == 0.0] = 1.0
    else:
        xs = np.asarray(x_scale, dtype=float)
    res = least_squares(fun, x0, bounds=(lo, hi), x_scale=xs, method='trf', max_nfev=max_nfev,
                        diff_step=diff_step, jac='2-point' if jac is None else jac)
    r = np.asarray(res.fun, dtype=float)
    n = r.size
    k = x0.size
    rss = float(np.dot(r, r))
    n_eff = effective_n(r)
    J = np.asarray(res.jac, dtype=float)
    s2 = rss / max(n - k, 1)
    try:
        cov = np.linalg.pinv(J.T @ J) * s2 * (n / n_eff)
        se = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    except np.linalg.LinAlgError:  # pragma: no cover - pinv does not normally fail
        se = np.full(k, math.nan)
    return Fit(list(names), np.asarray(res.x, dtype=float), se, rss, n, n_eff, int(res.nfev),
               bool(res.success), str(res.message), r)


@dataclass(frozen=True)
class SignificanceRule:
    """When a candidate effect is named as the cause.

    A candidate is significant when **all three** hold:

    1. its held-out NRMSE improves on the reference (the refitted baseline) by at least
       ``min_gain`` (relative, :func:`gain`);
    2. its BIC on the training data (effective sample size, :func:`information_criteria`) is
       lower than the reference's by at least ``min_delta_bic`` ("very strong" evidence on the
       Kass-Raftery scale is a BIC difference above 10);
    3. its size parameter lies at least ``min_z`` standard errors from the no-effect value.

    The cause is the significant candidate with the largest held-out gain; none significant
    gives ``'none'``.  The defaults are calibrated to give no false alarm on noise plus a
    baseline parameter mismatch (``test_diagnose_damper``) while effects whose RMS force is
    comparable to the sensor noise are still found.
    """

    min_gain: float = 0.10
    min_delta_bic: float = 10.0
    min_z: float = 3.0

    def check(self, nrmse_ref: float, nrmse_cand: float, bic_ref: float, bic_cand: float,
              z_size: float) -> tuple[bool, str]:
        """Apply the rule; returns (significant, reason in words)."""
        g = gain(nrmse_ref, nrmse_cand)
        dbic = bic_ref - bic_cand
        fails = []
        if not g >= self.min_gain:
            fails.append(f'held-out gain {100 * g:.1f} % < {100 * self.min_gain:.0f} %')
        if not dbic >= self.min_delta_bic:
            fails.append(f'BIC improvement {dbic:.1f} < {self.min_delta_bic:g}')
        if not z_size >= self.min_z:
            fails.append(f'size {z_size:.1f} standard errors from zero < {self.min_z:g}')
        if fails:
            return False, '; '.join(fails)
        return True, (f'held-out gain {100 * g:.1f} %, BIC improvement {dbic:.1f}, '
                      f'size {z_size:.1f} standard errors from zero')

    def describe(self) -> str:
        """The rule in one sentence (for reports)."""
        return (f'held-out NRMSE improvement >= {100 * self.min_gain:.0f} % over the refitted '
                f'baseline AND training BIC (effective sample size) lower by >= '
                f'{self.min_delta_bic:g} AND size parameter >= {self.min_z:g} standard errors '
                f'from its no-effect value; the cause is the significant candidate with the '
                f'largest held-out gain, otherwise none')

    def as_dict(self) -> dict[str, object]:
        """JSON-friendly form."""
        return {'min_gain': self.min_gain, 'min_delta_bic': self.min_delta_bic,
                'min_z': self.min_z, 'text': self.describe()}


DEFAULT_RULE = SignificanceRule()
"""The rule used by ``panto diagnose --level pantograph`` unless told otherwise."""
