"""Pantograph-level diagnosis: replay measured runs, re-fit the baseline, rank candidate effects.

Given measured runs of a pantograph (raising, operating at a speed, lowering) with contact force
and/or collector height, this module shows what the simulation of Sect. 2 (Eqs. 5-23 with the
damper of Eqs. 41-42) gets wrong, names the cause among a set of model extensions, writes the
extended model as a parameter-override file, and measures the gain on held-out data.

Procedure (:func:`diagnose_pantograph`)
---------------------------------------
1. **Validate** the runs (:func:`validate_runs`): known scenario, finite increasing time from
   the scenario's command (t = 0 s is the raise/lower command), at least one channel, no NaN,
   plausible units.  Problems raise :class:`~panto_ros.errors.DataError` naming run and column.
2. **Replay** every run through the embedded runner (:func:`panto_ros.sim.runner.run`, ODE3,
   h = 1 ms, the paper's solver) with the nominal parameters: the *nominal* prediction.
3. **Split** each run into interleaved blocks (:func:`panto_ros.analysis.fitting.block_split`,
   one block in three held out; ``seed`` picks which one, per run).  Every fit below uses the
   training blocks only; every score is computed on the held-out blocks.
4. **Re-fit the baseline's own parameters** (:data:`BASELINE_PARAMS`): the static uplift
   ``actuator.F_u`` (Eq. 16) always, and the active damper case's ``C0`` (Eq. 41, section
   a-b) when a lowering run is present (the a-b stroke at C0 governs its fall).  A mere
   parameter mismatch is thereby reported as such, in ``baseline_refit``.
5. **Fit each candidate** of :data:`CANDIDATES` jointly with the baseline parameters:
   ``actuator_lag`` (first-order pneumatic lag ``actuator.tau`` with ``actuator.dead_time``),
   ``aero_uplift`` (``actuator.aero_c2`` times v^2 on the head), ``hinge_friction``
   (``actuator.hinge_friction``, a Coulomb moment at O).  These are the model's own extension
   parameters (:class:`panto_ros.model.pantograph.Pantograph`), so a fitted candidate is a
   first-class model.  Each candidate also reports the *evidence* that points to it, computed
   from the data and the refitted baseline without fitting (delays, mean-force trend with v^2,
   contact-force variance ratio).
6. **Name the cause** with the shared :data:`~panto_ros.analysis.fitting.DEFAULT_RULE`:
   significant when the held-out NRMSE improves on the refitted baseline by at least
   ``min_gain`` AND the training BIC (effective sample size of the baseline residual) drops by
   at least ``min_delta_bic`` AND the effect's size parameter is at least ``min_z`` standard
   errors from zero (for ``actuator_lag`` the larger of the tau and dead-time z).  The cause is
   the significant candidate with the largest held-out gain, otherwise ``'none'``.
7. **Write** ``diagnosis.json``, ``report.md``, the figures (overlay, residuals before/after,
   residual PSD, error table) and ``model.yaml`` (:func:`write_pantograph_model`).

Scores
------
The residual of run r, channel c is ``e = simulated - measured``, both low-passed at
:data:`EVAL_BAND_HZ` (20 Hz, zero phase); its NRMSE is
``RMS(e) / std(measured)`` over the held-out samples -- as
:func:`~panto_ros.analysis.fitting.nrmse`, but with the std of the whole run, so that training
and held-out parts share a scale (a held-out block of a raising run may hold only the steady
contact).  The total NRMSE is the RMS over the (run, channel) pairs, each pair weighted equally;
the fits minimise the same quantity over the training samples.  ``gain = 1 - after / before``
with *before* the refitted baseline and *after* the named extension (both held out).

Fitting (why it looks the way it does)
--------------------------------------
A simulation of a run costs 0.05-0.3 s, so each fit is a bounded Levenberg-Marquardt with one
forward-difference Jacobian and Broyden updates (:func:`_fit_model`), whose difference columns
re-simulate only the runs a parameter can affect (:meth:`Replay.affects`: ``aero_c2`` nothing
at 0 km/h, tau and dead time nothing in operation).  The raising contact force has sharp
impacts that make the raw cost a needle a few 10 ms wide in every timing parameter (dead time,
tau, friction, F_u); hence (a) a coarse stage on residuals averaged over 0.5 s, at a 2 ms step,
before the fine stage (:data:`FIT_STAGES`); (b) starts from the data, not from a baseline that
has absorbed the effect: the static uplift held at rest, the nominal C0, and per candidate the
evidence (regression of the mean force on v^2 for ``aero_uplift``) or a pre-fit (tau and dead
time on the smooth lowering run, then with the raising height, for ``actuator_lag``);
(c) candidates whose linearised or coarse optimum promises no gain stop early
(:data:`SCREEN_RATIO`) and are scored where they stopped; (d) the reference is the best
baseline found: a promising candidate's baseline values with its effect switched off replace
the baseline refit if their training cost is lower.

Model file (``model.yaml``)
---------------------------
::

    kind: panto_ros/pantograph_model
    version: 1
    cause: actuator_lag               # or none: then only the baseline re-fit
    damper_case: 2                    # the case the C0 override belongs to
    overrides:                        # dotted keys of config/pantograph.yaml
      actuator.F_u:       {value: 71.3, unit: N, source: "calibrated to: ... (panto diagnose)"}
      damper.cases.2.C0:  {value: 9480.0, unit: N s/m, source: "calibrated to: ..."}
      actuator.tau:       {value: 0.82, unit: s, source: "calibrated to: ..."}
      actuator.dead_time: {value: 0.31, unit: s, source: "calibrated to: ..."}

:func:`load_pantograph_model` applies it to a :class:`~panto_ros.model.params.PantographParams`.
"""
from __future__ import annotations

import math
import os
import time
from collections import OrderedDict
from dataclasses import dataclass, field
from functools import lru_cache
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from panto_ros.analysis.fitting import (DEFAULT_RULE, Fit, SignificanceRule, block_split,
                                        effective_n, gain)
from panto_ros.errors import DataError, ModelError, ParameterError
from panto_ros.model.params import PantographParams, from_raw, to_raw

__all__ = ['diagnose_pantograph', 'validate_runs', 'read_runs', 'load_pantograph_model',
           'write_pantograph_model', 'CANDIDATES', 'BASELINE_PARAMS', 'MODEL_FILE_KIND',
           'FitParam', 'Candidate', 'MeasuredRun', 'Replay']

MODEL_FILE_KIND = 'panto_ros/pantograph_model'
RUNS_FILE_KIND = 'panto_ros/pantograph_runs'
SCENARIOS = ('raising', 'operating', 'lowering')
CHANNELS = {'contact_force': ('F_c', 'N'), 'collector_height': ('y_h', 'm')}
"""Measured channel -> (simulated series of :mod:`panto_ros.sim.runner`, SI unit)."""

HELD_OUT_EVERY = 3
"""One block in three is held out (``fitting.block_split(every=3)``)."""

MIN_DURATION = 1.0
"""Shortest usable run [s]: a raising or lowering transient lasts about 1 s (parameters.md §6)."""
MIN_SAMPLES = 200
MAX_SAMPLE_INTERVAL = 0.02
"""Coarsest usable sampling [s] (50 Hz): the modes of interest are 0.85-8 Hz (parameters.md §6)."""
MAX_START_TIME = 0.5
"""Largest accepted t[0] [s]: time is counted from the scenario's command at t = 0."""
EVAL_BAND_HZ = 20.0
"""Residuals are compared in the 0-20 Hz band (4th-order Butterworth, zero phase, on measured
and simulated signals alike): contact forces are assessed low-passed at 20 Hz in the EN
50317/50318/50367 family (L: as commonly cited; clause not checked here), and the lumped model's
modes lie below 15 Hz (parameters.md §1), so the band holds all it can explain and little of
the sensor noise."""
CHANGE_REL = 0.02
"""A refitted baseline parameter is reported as a mismatch when it moves by more than three
standard errors and more than 2 % of its nominal value (1.4 N of F_u): the standard errors
assume the model exact, and smaller moves are what 1 ms discretisation and sensor noise give
on synthetic data."""


# ---------------------------------------------------------------------------------------------
# Parameters that are fitted, and the candidates


@dataclass(frozen=True)
class FitParam:
    """A fitted parameter.

    Attributes
    ----------
    key : str
        Dotted key of ``config/pantograph.yaml``; ``'damper.C0'`` stands for the active damper
        case's C0 (``damper.cases.<case>.C0``).
    unit : str
        SI unit.
    lower, upper : float
        Bounds of the fit (in ``unit``), absolute; for ``damper.C0`` factors on the nominal value.
    step : float
        Forward finite-difference step [unit] (the simulation is deterministic and smooth).
    scale : float
        Typical magnitude [unit] (``x_scale`` of the trust region).
    initial : float
        Default initial guess [unit] when the evidence gives none.
    bounds_source : str
        Where the bounds come from.
    """

    key: str
    unit: str
    lower: float
    upper: float
    step: float
    scale: float
    initial: float
    bounds_source: str


@dataclass(frozen=True)
class Candidate:
    """A named model extension: its parameters and the runs it can affect.

    ``affects(run, setup)`` is True when the candidate's parameters change that run's
    simulation at all (used to skip simulations in the finite-difference Jacobian).
    """

    name: str
    description: str
    params: tuple[FitParam, ...]
    affects: Callable[['MeasuredRun', Any], bool]


BASELINE_PARAMS = {
    'F_u': FitParam('actuator.F_u', 'N', 20.0, 200.0, 0.1, 10.0, 70.0,
                    'D: 0.02-0.2 kN covers any air-bag setting (about 1 N/kPa, DSA200, '
                    'parameters.md §3)'),
    'C0': FitParam('damper.C0', 'N s/m', 0.3, 3.0, 2e-3, 0.1, 1.0,
                   'D: factor 0.3-3 on the nominal case (the three cases span 4.0-15.6 kN s/m, P)'),
}
"""Baseline parameters re-fitted before any candidate (Eq. 16 F_u; Eq. 41 C0 of the active case)."""


def _has_command_change(run: 'MeasuredRun', setup: Any) -> bool:
    a = setup.scenario.actuator
    return float(a.get('level0', 1.0)) != float(a.get('level1', 1.0))


def _moving(run: 'MeasuredRun', setup: Any) -> bool:
    return run.speed_kmh > 0.0


def _always(run: 'MeasuredRun', setup: Any) -> bool:
    return True


BLIND_REASON = {'actuator_lag': 'no raising or lowering run: the uplift command never changes',
                'aero_uplift': 'every run at 0 km/h',
                'hinge_friction': 'never'}


CANDIDATES: dict[str, Candidate] = {
    'actuator_lag': Candidate(
        'actuator_lag',
        'pneumatic actuator: first-order lag tau with dead time on the uplift command '
        '(the paper idealises it, Sect. 2; parameters.md §5)',
        (FitParam('actuator.tau', 's', 0.0, 5.0, 5e-3, 0.5, 0.5,
                  'D: 0-5 s around the 0.5-2 s of parameters.md §5 (L)'),
         FitParam('actuator.dead_time', 's', 0.0, 2.0, 5e-3, 0.2, 0.2,
                  'D: 0-2 s around the 0.2-0.6 s of parameters.md §5 (L)')),
        _has_command_change),
    'aero_uplift': Candidate(
        'aero_uplift',
        'aerodynamic uplift on the head, F = aero_c2 v^2 (v in km/h; EN 50367 0.00097 v^2, S)',
        (FitParam('actuator.aero_c2', 'N/(km/h)^2', 0.0, 0.01, 1e-5, 5e-4, 5e-4,
                  'D: 0-0.01 N/(km/h)^2, ten times the EN 50367 / measured 0.00095-0.00097 (S)'),),
        _moving),
    'hinge_friction': Candidate(
        'hinge_friction',
        'dry (Coulomb) friction moment in the framework hinge O, smoothed by tanh(alpha_dot/omega)',
        (FitParam('actuator.hinge_friction', 'N m', 0.0, 100.0, 0.2, 5.0, 10.0,
                  'D: 0-100 N m around the 10-20 N m of parameters.md §5'),),
        _always),
}
"""The pantograph-level candidate effects (issue 6), by name."""


# ---------------------------------------------------------------------------------------------
# Measured data


@dataclass
class MeasuredRun:
    """One validated measured run.

    Attributes
    ----------
    index : int
        Position in the input list.
    scenario : str
        'raising', 'operating' or 'lowering' (:mod:`panto_ros.sim.scenarios`).
    speed_kmh : float
        Train speed [km/h].
    t : ndarray, shape (n,)
        Time since the scenario's command [s].
    channels : dict of str to ndarray, shape (n,)
        Measured ``contact_force`` [N] and/or ``collector_height`` [m].
    notes : tuple of str
        What the reader found missing or odd (a late start, gaps, a topic without messages;
        :mod:`panto_ros.analysis.recording`), carried into diagnosis.json and report.md.
    """

    index: int
    scenario: str
    speed_kmh: float
    t: np.ndarray
    channels: dict[str, np.ndarray]
    label: str = ''
    notes: tuple[str, ...] = ()

    @property
    def duration(self) -> float:
        """Covered time [s]."""
        return float(self.t[-1])


def _as_array(value: Any, what: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as err:
        raise DataError(f'{what}: not numeric ({err})') from None
    if arr.ndim != 1:
        raise DataError(f'{what}: expected a 1-D series, got shape {arr.shape}')
    return arr


def validate_runs(runs: Sequence[Mapping[str, Any]]) -> list[MeasuredRun]:
    """Check measured runs and turn them into :class:`MeasuredRun`.

    Parameters
    ----------
    runs : sequence of mapping
        Each ``{'scenario': 'raising'|'operating'|'lowering', 'speed_kmh': float, 't': array,
        'contact_force': array or None, 'collector_height': array or None}``; t [s] from the
        scenario's command, contact force [N], collector height [m].

    Returns
    -------
    list of MeasuredRun

    Raises
    ------
    DataError
        Naming the run and the problem: no runs, a missing key or column, an unknown scenario,
        NaN or inf values, non-increasing time, a record too short or too coarsely sampled, a
        time base not starting at the command, or values whose units are clearly wrong (a
        contact force in kN, a height in mm, a speed outside 0-500 km/h).
    """
    if isinstance(runs, Mapping) or not isinstance(runs, Sequence) or len(runs) == 0:
        raise DataError('expected a non-empty list of runs (dicts with scenario, speed_kmh, t, '
                        'contact_force, collector_height)')
    out: list[MeasuredRun] = []
    for i, run in enumerate(runs):
        where = f'run {i}'
        if not isinstance(run, Mapping):
            raise DataError(f'{where}: expected a mapping, got {type(run).__name__}')
        for key in ('scenario', 't'):
            if key not in run or run[key] is None:
                raise DataError(f'{where}: missing {key!r}')
        sc = run['scenario']
        if sc not in SCENARIOS:
            raise DataError(f'{where}: scenario {sc!r} unknown; valid: {", ".join(SCENARIOS)}')
        v = run.get('speed_kmh', 0.0 if sc != 'operating' else None)
        if v is None:
            raise DataError(f'{where} ({sc}): missing speed_kmh')
        if isinstance(v, bool) or not isinstance(v, (int, float, np.floating, np.integer)):
            raise DataError(f'{where} ({sc}): speed_kmh = {v!r} is not a number')
        v = float(v)
        if not math.isfinite(v) or v < 0.0 or v > 500.0:
            raise DataError(f'{where} ({sc}): speed_kmh = {v!r} outside 0-500 km/h '
                            '(units clearly wrong: expected km/h)')
        where = f'run {i} ({sc} {v:g} km/h)'
        t = _as_array(run['t'], f'{where}: t')
        if t.size < MIN_SAMPLES:
            raise DataError(f'{where}: too short, {t.size} samples (need at least {MIN_SAMPLES})')
        bad = ~np.isfinite(t)
        if bad.any():
            raise DataError(f'{where}: t has {int(bad.sum())} NaN/inf value(s), first at sample '
                            f'{int(np.flatnonzero(bad)[0])}')
        dt = np.diff(t)
        if (dt <= 0.0).any():
            k = int(np.flatnonzero(dt <= 0.0)[0])
            raise DataError(f'{where}: time is not strictly increasing at sample {k + 1} '
                            f'(t = {t[k]:.6g} s then {t[k + 1]:.6g} s)')
        if t[0] < -1e-9 or t[0] > MAX_START_TIME:
            raise DataError(f'{where}: t starts at {t[0]:.6g} s; time must count from the '
                            f'scenario command at t = 0 (accepted start 0-{MAX_START_TIME:g} s)')
        if t[-1] - t[0] < MIN_DURATION:
            raise DataError(f'{where}: too short, {t[-1] - t[0]:.3g} s (need at least '
                            f'{MIN_DURATION:g} s)')
        if dt.max() > MAX_SAMPLE_INTERVAL:
            raise DataError(f'{where}: sampling gap of {dt.max():.3g} s at t = '
                            f'{t[int(np.argmax(dt))]:.6g} s exceeds {MAX_SAMPLE_INTERVAL:g} s')
        chans: dict[str, np.ndarray] = {}
        for name in CHANNELS:
            if run.get(name) is None:
                continue
            y = _as_array(run[name], f'{where}: {name}')
            if y.size != t.size:
                raise DataError(f'{where}: {name} has {y.size} samples, t has {t.size}')
            bad = ~np.isfinite(y)
            if bad.any():
                k = int(np.flatnonzero(bad)[0])
                raise DataError(f'{where}: {name} has {int(bad.sum())} NaN/inf value(s), first '
                                f'at t = {t[k]:.6g} s')
            _check_units(where, name, sc, y)
            chans[name] = y
        if not chans:
            raise DataError(f'{where}: missing column: neither contact_force nor '
                            'collector_height is given')
        label = f'{sc} {v:g} km/h'
        same = [r for r in out if r.label.split(' #')[0] == label]
        if same:
            label = f'{label} #{len(same) + 1}'
        out.append(MeasuredRun(i, sc, v, t, chans, label, tuple(run.get('notes') or ())))
    return out


def _check_units(where: str, name: str, scenario: str, y: np.ndarray) -> None:
    """Refuse values whose units are clearly not N / m."""
    if name == 'contact_force':
        top = float(np.max(np.abs(y)))
        if top < 2.0:
            raise DataError(f'{where}: contact_force never exceeds {top:.3g}: units clearly '
                            'wrong (expected N, these look like kN)')
        if top > 1e4:
            raise DataError(f'{where}: contact_force reaches {top:.3g}: units clearly wrong '
                            '(expected N; a pantograph presses with 0.05-1 kN)')
        if scenario == 'operating' and not 10.0 <= float(np.mean(y)) <= 1000.0:
            raise DataError(f'{where}: mean operating contact_force {float(np.mean(y)):.3g} N '
                            'is outside 10-1000 N: units clearly wrong (expected N)')
    else:
        lo, hi = float(np.min(y)), float(np.max(y))
        if hi > 10.0:
            raise DataError(f'{where}: collector_height reaches {hi:.4g}: units clearly wrong '
                            '(expected m, these look like mm)')
        if lo < -0.5 or hi < 0.05:
            raise DataError(f'{where}: collector_height spans {lo:.4g}..{hi:.4g}: units clearly '
                            'wrong (expected m above the base frame, 0.27-1.72 m in the paper)')


def read_runs(path: str | os.PathLike[str], scenario: str | None = None) -> list[dict[str, Any]]:
    """Read measured runs from CSV files (the format written by :mod:`synth_pantograph`).

    Parameters
    ----------
    path : path-like
        A ``runs.yaml`` index (``kind: panto_ros/pantograph_runs`` with ``runs: [{file,
        scenario, speed_kmh}]``), a folder holding one, or a single CSV file.
    scenario : str, optional
        The scenario of a single CSV file (required then).

    Returns
    -------
    list of dict
        In the form :func:`diagnose_pantograph` takes.

    Raises
    ------
    DataError
        Unreadable file, missing ``t`` column, or a speed column that is not constant.

    Notes
    -----
    CSV columns (header row, SI): ``t`` [s], ``speed_kmh`` [km/h], ``contact_force`` [N],
    ``collector_height`` [m]; either channel may be absent.  Bags are read by
    :mod:`panto_ros.analysis.recording` (shared infrastructure).
    """
    from panto_ros.analysis.recording import read_pantograph_runs   # the one reader of files
    return read_pantograph_runs(path, scenario=scenario)


# ---------------------------------------------------------------------------------------------
# Replay: the simulation of every run for a parameter set


def _same_kinematics(p: PantographParams, q: PantographParams) -> bool:
    """Equal geometry, masses and mounting (to rounding: angles pass through degrees)."""
    import dataclasses
    for group in ('geometry', 'masses', 'mounting'):
        a, b = getattr(p, group), getattr(q, group)
        for f in dataclasses.fields(a):
            if not math.isclose(getattr(a, f.name), getattr(b, f.name), rel_tol=1e-12,
                                abs_tol=1e-15):
                return False
    return True


def table_sharing_supported() -> bool:
    """Whether :func:`build_sharing_table` can share a table (always: ``build(table=...)``)."""
    return True


def build_sharing_table(scenario: Any, params: PantographParams, table: Any, *,
                        speed_kmh: float | None = None, duration: float | None = None) -> Any:
    """:func:`panto_ros.sim.scenarios.build` with a prebuilt kinematics table.

    Building the dense table costs about 0.4 s, a simulation of a run 0.05-0.3 s; the table
    depends only on geometry, masses and mounting, so a diagnosis that varies actuator and
    damper parameters builds it once and passes it to ``build(table=...)``;
    test_diagnose_pantograph checks the result against a plain build().

    Raises
    ------
    ModelError
        If ``params`` has other kinematics than the table.
    """
    from panto_ros.sim.scenarios import build
    if not _same_kinematics(params, table.kin.params):
        raise ModelError('the shared kinematics table needs the same geometry, masses, mounting')
    return build(scenario, params, speed_kmh=speed_kmh, duration=duration, table=table)


class Replay:
    """Simulate measured runs for parameter values, with a per-run cache.

    Builds one :class:`~panto_ros.model.kinematics.KinematicsTable` and shares it between runs
    and parameter sets: only actuator and damper parameters vary here, which the table does not
    depend on (it holds geometry, masses and mounting).  Each run's result is cached by the
    values of the parameters that can affect it, so a finite-difference column of a parameter
    that cannot affect a run (``aero_c2`` at 0 km/h, ``tau`` with a constant command) costs
    nothing.  With numba, each run goes through the compiled kernel of
    :mod:`panto_ros.sim.compiled` as a one-case batch (:meth:`_run_compiled`: the same numbers,
    10-20x less CPU); otherwise through the scalar :func:`panto_ros.sim.runner.run`.

    Parameters
    ----------
    runs : list of MeasuredRun
    params : PantographParams
        Nominal parameters.
    h : float
        Integration step [s] (ODE3).
    """

    CACHE = 96
    """Cached results per run."""

    def __init__(self, runs: list[MeasuredRun], params: PantographParams, h: float = 1e-3,
                 table: Any = None) -> None:
        from panto_ros.model.kinematics import Kinematics, KinematicsTable
        from panto_ros.sim.scenarios import build, load_scenario
        self.runs = runs
        self.params = params
        self.h = h
        self.case = params.damper.case
        self.c0_nominal = params.damper.active.C0
        self._build = build
        # a table of another replay with the same kinematics is reused (it costs ~1 s to build)
        if table is None or not _same_kinematics(params, table.kin.params):
            table = KinematicsTable(Kinematics(params))
        self._table = table
        # each scenario file is parsed once (a parse costs about as much as a short simulation)
        self._scenarios = {s: load_scenario(s) for s in sorted({r.scenario for r in runs})}
        self._share = table_sharing_supported()
        self.setups = [self._setup(r, params) for r in runs]
        self._cache: list[OrderedDict] = [OrderedDict() for _ in runs]
        self.n_sim = 0
        self.n_compiled = 0
        """Runs of :attr:`n_sim` done by the compiled kernel (:meth:`_run_compiled`)."""
        self.n_steps = 0
        self.sim_time = 0.0

    def dotted(self, key: str) -> str:
        """Dotted key of config/pantograph.yaml for a fit key ('damper.C0' -> active case)."""
        return f'damper.cases.{self.case}.C0' if key == 'damper.C0' else key

    def value_of(self, key: str, params: PantographParams | None = None) -> float:
        """Current value of a fit key in ``params`` (default the nominal ones)."""
        p = params or self.params
        if key == 'damper.C0':
            return p.damper.cases[self.case].C0
        group, name = key.split('.')
        return float(getattr(getattr(p, group), name))

    def params_for(self, values: Mapping[str, float]) -> PantographParams:
        """Nominal parameters with the fit keys in ``values`` replaced."""
        if not values:
            return self.params
        return self.params.replace(**{self.dotted(k): float(v) for k, v in values.items()})

    def _setup(self, run: MeasuredRun, params: PantographParams) -> Any:
        sc = self._scenarios[run.scenario]
        if not self._share:
            return self._build(sc, params, speed_kmh=run.speed_kmh,
                               duration=run.duration + 2.0 * self.h)
        return build_sharing_table(sc, params, self._table, speed_kmh=run.speed_kmh,
                                   duration=run.duration + 2.0 * self.h)

    def affects(self, key: str, k: int) -> bool:
        """Can the fit key change the simulation of run k?"""
        run, setup = self.runs[k], self.setups[k]
        for cand in CANDIDATES.values():
            if any(p.key == key for p in cand.params):
                return cand.affects(run, setup)
        return True

    def simulate(self, values: Mapping[str, float],
                 h: float | None = None) -> list[dict[str, np.ndarray]]:
        """Simulated channels of every run at its measured times.

        Parameters
        ----------
        values : mapping of fit key to value
            Parameters that differ from the nominal ones (SI units; ``damper.C0`` in N s/m).
        h : float, optional
            Step [s]; default the replay's (a coarser one serves the coarse fit stage).

        Returns
        -------
        list of dict
            Per run: ``{'contact_force': F_c [N], 'collector_height': y_h [m]}`` at run.t,
            in the evaluation band (:func:`band_limit`).
        """
        h = self.h if h is None else float(h)
        out: list[dict[str, np.ndarray] | None] = [None] * len(self.runs)
        todo = []
        for k in range(len(self.runs)):
            key = (h,) + tuple(sorted((n, float(v)) for n, v in values.items()
                                      if self.affects(n, k)))
            cache = self._cache[k]
            if key in cache:
                cache.move_to_end(key)
                out[k] = cache[key]
            else:
                todo.append((k, key))
        if todo:
            params = self.params_for(values)
            for k, key in todo:
                res = self._run(k, params, h)
                cache = self._cache[k]
                cache[key] = res
                if len(cache) > self.CACHE:
                    cache.popitem(last=False)
                out[k] = res
        return out  # type: ignore[return-value]

    def _run(self, k: int, params: PantographParams, h: float) -> dict[str, np.ndarray]:
        from panto_ros.sim.runner import run as run_sim
        r = self.runs[k]
        setup = self._setup(r, params) if params is not self.params else self.setups[k]
        t0 = time.perf_counter()
        series = self._run_compiled(setup, h)
        if series is None:
            res = run_sim(setup, None, h=h)
            series = res.series
        else:
            self.n_compiled += 1
        self.sim_time += time.perf_counter() - t0
        self.n_sim += 1
        self.n_steps += int(round(setup.duration / h))
        ts = series['t']
        return {name: band_limit(r.t, np.interp(r.t, ts, series[var]))
                for name, (var, _) in CHANNELS.items()}

    def _run_compiled(self, setup: Any, h: float) -> dict[str, np.ndarray] | None:
        """The run by the compiled batch kernel (:mod:`panto_ros.sim.compiled`, one case):
        the same numbers as :func:`panto_ros.sim.runner.run` (coupling ``auto``; ``test_batch``
        checks <= 1e-9, bit-equal here) at 10-20x less CPU.  None when numba is missing or
        disabled, or the kernel does not cover the set-up (the caller then runs the scalar
        stepper; a run that leaves the kinematics table falls back to the numpy batch, the
        same numbers, slower)."""
        from panto_ros.sim import compiled as jit
        if not jit.enabled():
            return None
        from panto_ros.model.damper import make_damper
        from panto_ros.sim.batch import run_batch
        model = make_damper(None, setup.params)
        if not jit.covers([setup], [model]):
            return None
        res = run_batch([setup], [model], h=h, coupling='auto')
        return {'t': res.t, **{var: np.ascontiguousarray(res.field(var)[:, 0])
                               for var, _ in CHANNELS.values()}}


# ---------------------------------------------------------------------------------------------
# Scores


@dataclass
class _Data:
    """Measured runs with their masks and scales, in one place for the residual functions."""

    runs: list[MeasuredRun]
    train: list[np.ndarray]
    held: list[np.ndarray]
    pairs: list[tuple[int, str]]              # (run index, channel)
    scale: dict[tuple[int, str], float]       # std of the measured channel [N or m]
    meas: dict[tuple[int, str], np.ndarray]   # measured channel in the evaluation band
    n_blocks_held: int = 0


def _make_data(runs: list[MeasuredRun], seed: int) -> _Data:
    rng = np.random.default_rng(seed)
    train, held = [], []
    n_blocks = 0
    for r in runs:
        offset = int(rng.integers(HELD_OUT_EVERY))
        try:
            tr, he = block_split(r.t, every=HELD_OUT_EVERY, offset=offset)
        except ValueError as err:
            raise DataError(f'run {r.index} ({r.label}): {err}') from None
        train.append(tr)
        held.append(he)
        n_blocks += int(np.count_nonzero(np.diff(he.astype(int)) == 1) + int(he[0]))
    pairs = [(k, c) for k, r in enumerate(runs) for c in CHANNELS if c in r.channels]
    scale, meas = {}, {}
    for k, c in pairs:
        meas[(k, c)] = band_limit(runs[k].t, runs[k].channels[c])
        s = float(np.std(meas[(k, c)]))
        if not s > 0.0:
            raise DataError(f'run {runs[k].index} ({runs[k].label}): {c} is constant; nothing '
                            'to compare')
        scale[(k, c)] = s
    return _Data(runs, train, held, pairs, scale, meas, n_blocks)


def band_limit(t: np.ndarray, y: np.ndarray, f_hz: float = EVAL_BAND_HZ) -> np.ndarray:
    """Zero-phase 4th-order Butterworth low-pass at ``f_hz`` (0.45 of the sample rate at most).

    Parameters
    ----------
    t : ndarray, shape (n,)
        Time [s] (sample rate from its median step).
    y : ndarray, shape (n,)
        Signal (any unit).
    """
    from scipy.signal import sosfiltfilt
    fs = 1.0 / float(np.median(np.diff(t)))
    return sosfiltfilt(_band_sos(min(f_hz, 0.45 * fs), fs).copy(), y)


@lru_cache(maxsize=32)
def _band_sos(fc: float, fs: float) -> np.ndarray:
    """The filter of :func:`band_limit` (designed once per corner and rate: a design costs
    more than filtering a run)."""
    from scipy.signal import butter
    return butter(4, fc, fs=fs, output='sos')


def _pair_scores(data: _Data, sims: list[dict[str, np.ndarray]]) -> list[dict[str, Any]]:
    rows = []
    for k, c in data.pairs:
        y = data.meas[(k, c)]
        p = sims[k][c]
        s = data.scale[(k, c)]
        row = {'run': data.runs[k].index, 'label': data.runs[k].label,
               'scenario': data.runs[k].scenario, 'speed_kmh': data.runs[k].speed_kmh,
               'channel': c, 'unit': CHANNELS[c][1]}
        for part, m in (('train', data.train[k]), ('held_out', data.held[k])):
            rmse = float(np.sqrt(np.mean((p[m] - y[m]) ** 2)))
            row[f'rmse_{part}'] = rmse
            row[f'nrmse_{part}'] = rmse / s
        row['bias_held_out'] = float(np.mean(p[data.held[k]] - y[data.held[k]]))
        rows.append(row)
    return rows


def _total(rows: list[dict[str, Any]], part: str) -> float:
    return float(np.sqrt(np.mean([r[f'nrmse_{part}'] ** 2 for r in rows])))


# ---------------------------------------------------------------------------------------------
# Fitting


@dataclass
class _ModelFit:
    """A fitted model (baseline or candidate) with its scores."""

    name: str
    keys: list[str]
    values: dict[str, float]
    fit: Fit | None
    sims: list[dict[str, np.ndarray]]
    rows: list[dict[str, Any]]
    nrmse_train: float
    nrmse_held: float
    n_sim: int = 0
    evidence: dict[str, Any] = field(default_factory=dict)
    state: dict[str, Any] = field(default_factory=dict, repr=False)

    def exact_se(self) -> None:
        """Replace the standard errors by ones from a fresh difference Jacobian at the optimum."""
        st = self.state
        J = _fd_jacobian(st['prob'], st['to_si'], st['x'], st['e'], st['specs'], st['hi'],
                         st['factor'])
        self.fit = _make_fit(st['prob'], self.keys, st['x'], st['e'], J, st['factor'],
                             self.fit.nfev if self.fit else 0)


@dataclass(frozen=True)
class _Stage:
    """One stage of the fit.

    Attributes
    ----------
    smooth_s : float
        Moving-average length applied to the residual [s] (0: raw).  Only the fitted part's
        samples enter the average (normalised convolution), so held-out data never leak in.
    h_factor : float
        Integration step of this stage in units of the replay's step.
    max_it : int
        Most Levenberg-Marquardt steps.
    fresh_jac : bool
        Start the stage with a new difference Jacobian instead of the previous stage's secant
        one.
    mu0 : float
        Initial Levenberg-Marquardt damping (relative to the diagonal of J^T J): large values
        keep the first steps near the (evidence-based) start.
    """

    smooth_s: float
    h_factor: float
    max_it: int
    fresh_jac: bool = False
    mu0: float = 0.1


FIT_STAGES = (_Stage(0.5, 2.0, 5), _Stage(0.0, 1.0, 4))
"""Coarse-to-fine.  The raising contact force has sharp impacts: its raw least-squares cost is
a needle in timing parameters (dead time, tau, friction, F_u) a few 10 ms wide.  Averaged over
0.5 s the impact error becomes a broad bump, so the coarse stage (2 ms step, half the cost;
its secant Jacobian still serves the fine stage, which a 4 ms one does not) reaches the
needle from the evidence-based start; the fine stage fits the raw residual at the replay's step.
(A running integral of the residual is smoother still, but accumulates noise into a random walk
that biases the fit where the signal's own integral barely varies, e.g. lowering force.)"""
BASELINE_STAGES = (_Stage(0.5, 2.0, 5), _Stage(0.0, 1.0, 4, fresh_jac=True))
"""The baseline (one or two parameters) is fitted more thoroughly: every candidate's gain is
measured against it, so an unconverged baseline would flatter every candidate."""
FTOL = 5e-3
SCREEN_RATIO = 0.95
"""A candidate continues to the fine stage only if its coarse cost is below 0.95 of the
refitted baseline's (a 2.5 % lower smoothed NRMSE)."""
"""Stop a stage when an accepted step lowers the cost by less than this fraction."""


class _Problem:
    """Raw residuals e = simulated - measured of (run, channel) pairs, and the weighting.

    ``weigh(M, smooth_s, part)`` maps a raw vector (or Jacobian, rows = samples) to the
    weighted residual; unsmoothed, its sum of squares is the total NRMSE^2 over ``part`` (each
    pair divided by std(measured) sqrt(n_part n_pairs)).  It is linear, so Jacobians transform
    like residuals.

    Parameters
    ----------
    pairs : list of (run index, channel), optional
        Subset of ``data.pairs`` (default all).
    """

    def __init__(self, replay: Replay, data: _Data,
                 pairs: Sequence[tuple[int, str]] | None = None) -> None:
        self.replay, self.data = replay, data
        self.pairs = list(data.pairs if pairs is None else pairs)
        self.slices = []
        pos = 0
        for k, c in self.pairs:
            n = data.runs[k].t.size
            self.slices.append(slice(pos, pos + n))
            pos += n
        self.n = pos
        self.meas = np.concatenate([data.meas[(k, c)] for k, c in self.pairs])
        self.dt = [float(np.median(np.diff(data.runs[k].t))) for k, _ in self.pairs]

    def raw(self, values: Mapping[str, float], h: float | None = None) -> np.ndarray:
        sims = self.replay.simulate(values, h)
        return np.concatenate([sims[k][c] for k, c in self.pairs]) - self.meas

    def weigh(self, M: np.ndarray, smooth_s: float = 0.0, part: str = 'train') -> np.ndarray:
        from scipy.ndimage import uniform_filter1d
        d = self.data
        masks = d.train if part == 'train' else d.held
        n_pairs = len(self.pairs)
        out = []
        for j, ((k, c), sl) in enumerate(zip(self.pairs, self.slices)):
            seg = M[sl]
            m = masks[k]
            if smooth_s > 0.0:
                size = max(1, int(round(smooth_s / self.dt[j])))
                mf = m.astype(float)
                shape = (-1,) + (1,) * (seg.ndim - 1)
                num = uniform_filter1d(seg * mf.reshape(shape), size=size, axis=0, mode='constant')
                den = uniform_filter1d(mf, size=size, mode='constant')
                keep = den >= 0.5
                seg = num[keep] / den[keep].reshape(shape)
            else:
                seg = seg[m]
            out.append(seg / (d.scale[(k, c)] * math.sqrt(seg.shape[0] * n_pairs)))
        return np.concatenate(out)


def _fd_jacobian(prob: _Problem, to_si: Callable[[np.ndarray], dict[str, float]],
                 x: np.ndarray, e: np.ndarray, specs: Sequence[FitParam], hi: np.ndarray,
                 factor: np.ndarray, h: float | None = None) -> np.ndarray:
    """Forward-difference Jacobian of the raw residual; a column re-simulates only the runs
    its parameter can affect (the others come from the cache)."""
    h_sim = h
    J = np.empty((e.size, x.size))
    for j, s in enumerate(specs):
        h = s.step if x[j] + s.step <= hi[j] else -s.step
        xp = x.copy()
        xp[j] += h
        J[:, j] = (prob.raw(to_si(xp), h_sim) - e) / h
    return J


def _fit_model(replay: Replay, data: _Data, name: str, specs: Sequence[FitParam],
               x0: Mapping[str, float], fixed: Mapping[str, float],
               stages: Sequence[_Stage] = FIT_STAGES, exact_se: bool = False,
               trace: list | None = None, pairs: Sequence[tuple[int, str]] | None = None,
               score: bool = True, coarse_ref: float | None = None) -> _ModelFit:
    """Bounded Levenberg-Marquardt fit of the training residuals over ``specs``.

    Simulations are the cost (0.05-0.3 s each), so the fit is frugal: one forward-difference
    Jacobian at the start (:func:`_fd_jacobian`), then Broyden rank-1 updates from every new
    evaluation (the good-Broyden secant update in scaled variables), coarse-to-fine stages
    (:data:`FIT_STAGES`), bounds by projection with an active set.  Standard errors as
    :func:`panto_ros.analysis.fitting.fit_least_squares` (Jacobian, inflated by n / n_eff),
    from the updated Jacobian, or from a fresh difference Jacobian with ``exact_se``.

    Parameters
    ----------
    specs : sequence of FitParam
        Fitted parameters (empty: evaluate ``fixed`` only).
    x0, fixed : mapping of fit key to value
        Start of the fitted and values of the held parameters (SI; damper.C0 in N s/m).
    stages : sequence of _Stage
    exact_se : bool
        Standard errors from a fresh difference Jacobian at the optimum.
    trace : list, optional
        Receives (smooth_s, x, cost, trial cost, mu) per trial step (for debugging).
    pairs : sequence of (run, channel), optional
        Fit a subset of the pairs (pre-fits); with ``score=False`` nothing is scored.
    coarse_ref : float, optional
        See below.

    ``coarse_ref`` is the refitted baseline's optimum in the first stage: a candidate whose
    linearised optimum at the start, or whose coarse-stage result, does not lower it by
    :data:`SCREEN_RATIO` stops there (its raw-residual gain could not reach the significance
    rule's minimum: smoothing only removes noise, which no candidate explains) and is scored
    where it stopped.
    """
    n_before = replay.n_sim
    keys = [s.key for s in specs]
    c0 = replay.c0_nominal
    prob = _Problem(replay, data, pairs)
    # fit variables: SI, except damper.C0 as a factor on the nominal value
    factor = np.array([c0 if s.key == 'damper.C0' else 1.0 for s in specs])

    def to_si(x: np.ndarray) -> dict[str, float]:
        vals = dict(fixed)
        for s, v, f in zip(specs, x, factor):
            vals[s.key] = float(v) * f
        return vals

    if not specs:
        sims = replay.simulate(dict(fixed))
        rows = _pair_scores(data, sims)
        return _ModelFit(name, keys, dict(fixed), None, sims, rows, _total(rows, 'train'),
                         _total(rows, 'held_out'), replay.n_sim - n_before)
    lo = np.array([s.lower for s in specs])
    hi = np.array([s.upper for s in specs])
    xs = np.array([s.scale for s in specs])          # fit units, like lower/upper/step
    x = np.clip(np.array([x0[s.key] for s in specs]) / factor, lo, hi)
    J = None
    nfev = 0
    screened = False
    stage_costs: list[float] = []
    cost = math.inf                                    # of the previous stage
    for i_stage, stage in enumerate(stages):
        if i_stage == 1 and coarse_ref is not None and cost > SCREEN_RATIO * coarse_ref:
            screened = True
            break
        h_st = replay.h * stage.h_factor
        e = prob.raw(to_si(x), h_st)
        nfev += 1
        if J is None or stage.fresh_jac:
            J = _fd_jacobian(prob, to_si, x, e, specs, hi, factor, h_st)
        r = prob.weigh(e, stage.smooth_s)
        cost = float(r @ r)
        if i_stage == 0 and coarse_ref is not None:
            # screen on the linear model: the bounded Gauss-Newton optimum from the start
            from scipy.optimize import lsq_linear
            Jw = prob.weigh(J, stage.smooth_s) * xs
            lin = lsq_linear(Jw, -r, bounds=((lo - x) / xs, (hi - x) / xs))
            pred = float(np.sum((r + Jw @ lin.x) ** 2))
            if min(pred, cost) > SCREEN_RATIO * coarse_ref:
                x = np.clip(x + lin.x * xs, lo, hi) if pred < cost else x
                screened = True
                break
        mu = stage.mu0
        for _ in range(stage.max_it):
            Jw = prob.weigh(J, stage.smooth_s) * xs
            A = Jw.T @ Jw
            g = Jw.T @ r
            free = ~(((x <= lo) & (g > 0.0)) | ((x >= hi) & (g < 0.0)))
            if not free.any():
                break
            Af = A[np.ix_(free, free)]
            D = np.diag(np.maximum(np.diag(Af), 1e-12 * max(float(np.max(np.diag(A))), 1e-300)))
            try:
                dz = -np.linalg.solve(Af + mu * D, g[free])
            except np.linalg.LinAlgError:
                mu *= 10.0
                continue
            step = np.zeros_like(x)
            step[free] = dz * xs[free]
            x_new = np.clip(x + step, lo, hi)
            dx = x_new - x
            dzv = dx / xs
            if float(np.max(np.abs(dzv))) < 1e-7:
                break
            e_new = prob.raw(to_si(x_new), h_st)
            nfev += 1
            J += np.outer(e_new - e - J @ dx, dzv / xs) / float(dzv @ dzv)
            r_new = prob.weigh(e_new, stage.smooth_s)
            c_new = float(r_new @ r_new)
            if trace is not None:
                trace.append((stage.smooth_s, (x_new * factor).tolist(), cost, c_new, mu))
            if c_new < cost:
                rel = (cost - c_new) / cost
                x, e, r, cost = x_new, e_new, r_new, c_new
                mu = max(mu / 3.0, 1e-8)
                if rel < FTOL:
                    break
            else:
                if mu >= 1.0 and (c_new - cost) < FTOL * cost:   # flat: a bound, the noise floor
                    break
                mu *= 4.0
                if mu > 1e6:
                    break
        stage_costs.append(cost)
    values = to_si(x)
    if not score:   # a pre-fit on a subset of the pairs: values only
        return _ModelFit(name, keys, values, None, [], [], math.nan, math.nan,
                         replay.n_sim - n_before)
    e = prob.raw(values)     # at the replay's step (a cache hit after a fine stage)
    fit = _make_fit(prob, keys, x, e, J, factor, nfev)
    if screened:
        fit.message = ('screened: the coarse stage (or its linear model) promises no gain over '
                       'the refitted baseline; scored where it stopped')
    sims = replay.simulate(values)
    rows = _pair_scores(data, sims)
    mf = _ModelFit(name, keys, values, fit, sims, rows, _total(rows, 'train'),
                   _total(rows, 'held_out'), replay.n_sim - n_before,
                   state={'prob': prob, 'to_si': to_si, 'x': x, 'e': e, 'specs': list(specs),
                          'hi': hi, 'factor': factor, 'stage_costs': stage_costs})
    if exact_se:
        mf.exact_se()
        mf.n_sim = replay.n_sim - n_before
    return mf


def _nested_null(replay: Replay, data: _Data, mf: _ModelFit, base_specs: Sequence[FitParam],
                 base: _ModelFit) -> _ModelFit:
    """The baseline at a candidate's fitted baseline values (its effect switched off).

    One evaluation; the standard errors are the candidate fit's for those parameters.
    """
    keys = [s.key for s in base_specs]
    values = {k: mf.values[k] for k in keys}
    prob = _Problem(replay, data)
    r = prob.weigh(prob.raw(values))
    rss = float(r @ r)
    se = np.array([mf.fit.se[mf.fit.names.index(k)] for k in keys])
    fit = Fit(keys, np.array([values[k] for k in keys]), se, rss, r.size, effective_n(r),
              1, True, f'{mf.name} with its effect off', r)
    sims = replay.simulate(values)
    rows = _pair_scores(data, sims)
    return _ModelFit('baseline', keys, values, fit, sims, rows, _total(rows, 'train'),
                     _total(rows, 'held_out'), 1, state=base.state)


def _make_fit(prob: _Problem, keys: list[str], x: np.ndarray, e: np.ndarray, J: np.ndarray,
              factor: np.ndarray, nfev: int) -> Fit:
    """A :class:`~panto_ros.analysis.fitting.Fit` (SI values) from the training residuals."""
    r = prob.weigh(e)
    Jw = prob.weigh(J)
    n, k = r.size, x.size
    rss = float(r @ r)
    n_eff = effective_n(r)
    cov = np.linalg.pinv(Jw.T @ Jw) * (rss / max(n - k, 1)) * (n / n_eff)
    se = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    return Fit(keys, x * factor, se * factor, rss, n, n_eff, nfev, True, 'converged', r)


# ---------------------------------------------------------------------------------------------
# Evidence (from the data and the refitted baseline, no fitting)


def _noise_sigma(y: np.ndarray) -> float:
    """Robust white-noise estimate from second differences (MAD / 0.6745 / sqrt(6))."""
    d2 = np.diff(y, 2)
    return float(np.median(np.abs(d2 - np.median(d2))) / 0.6745 / math.sqrt(6.0))


def _first_time(t: np.ndarray, cond: np.ndarray) -> float:
    idx = np.flatnonzero(cond)
    return float(t[idx[0]]) if idx.size else math.nan


def _evidence_lag(replay: Replay, data: _Data, base: _ModelFit) -> dict[str, Any]:
    """Onset delays of lowering and raising against the refitted baseline; initial tau, dead time.

    In lowering the head is held by the wire while the uplift decays, so the contact force is
    quasi-static, ``F_c = lam (A + F_0) - A`` with ``A = G_f / k4 + W_h`` at the start (Eq. 16
    scaled by the actuator level lam); a first-order lag makes ``ln lam`` linear in time after
    the dead time, so a straight-line fit gives tau and the dead time directly.
    """
    ev: dict[str, Any] = {'delays': [], 'text': []}
    guesses: list[tuple[float, float]] = []      # (tau, dead) from lowering
    raising_delay = []
    for k, r in enumerate(data.runs):
        sim = base.sims[k]
        if r.scenario == 'lowering' and 'contact_force' in r.channels:
            F = r.channels['contact_force']
            Fs = sim['contact_force']
            n0 = max(3, int(np.searchsorted(r.t, 0.02)))
            F0 = float(np.median(F[:n0]))
            thr = max(5.0, 6.0 * _noise_sigma(F))
            t_m = _first_time(r.t, F < F0 - thr)
            t_s = _first_time(r.t, Fs < float(Fs[0]) - thr)
            t15 = _first_time(r.t, F < 0.15 * F0)
            ev['delays'].append({'run': r.index, 'signal': 'contact force release',
                                 'measured_s': t_m, 'model_s': t_s, 'delay_s': t_m - t_s})
            ev['text'].append(f'{r.label}: contact force starts to fall at {t_m:.3f} s, the '
                              f'ideal actuator at {t_s:.3f} s (delay {t_m - t_s:.3f} s); below '
                              f'15 % at {t15:.3f} s')
            setup = replay.setups[k]
            _, k4, _, _, _, _, G_f = setup.model.lookup(setup.y0[0])
            A = G_f / k4 + setup.model.W_h
            # the later part of the decay: the 2.6 Hz frame-head mode has settled by then
            sel = (F > 0.15 * F0) & (F < 0.6 * F0) & (r.t < (t15 if math.isfinite(t15) else np.inf))
            if np.count_nonzero(sel) >= 20 and F0 > 0:
                lam = (F[sel] + A) / (F0 + A)
                slope, icpt = np.polyfit(r.t[sel], np.log(lam), 1)
                if slope < 0:
                    tau = -1.0 / slope
                    dead = icpt * tau   # ln lam = -(t - dead) / tau
                    guesses.append((tau, dead))
                    ev['text'].append(f'{r.label}: quasi-static uplift level decays like '
                                      f'exp(-(t - {dead:.3f} s) / {tau:.3f} s)')
            elif math.isfinite(t_m):
                guesses.append((0.02, max(0.0, t_m - t_s)))
        if r.scenario in ('raising', 'lowering') and 'collector_height' in r.channels:
            y = r.channels['collector_height']
            ys = sim['collector_height']
            thr = max(0.02, 10.0 * _noise_sigma(y))
            sign = 1.0 if r.scenario == 'raising' else -1.0
            n0 = max(3, int(np.searchsorted(r.t, 0.02)))
            y0 = float(np.median(y[:n0]))
            t_m = _first_time(r.t, sign * (y - y0) > thr)
            t_s = _first_time(r.t, sign * (ys - float(ys[0])) > thr)
            ev['delays'].append({'run': r.index,
                                 'signal': f'collector height moves {thr * 1e3:.0f} mm',
                                 'measured_s': t_m, 'model_s': t_s, 'delay_s': t_m - t_s})
            ev['text'].append(f'{r.label}: collector moves by {thr * 1e3:.0f} mm at {t_m:.3f} s, '
                              f'the model at {t_s:.3f} s (delay {t_m - t_s:.3f} s)')
            if r.scenario == 'raising' and math.isfinite(t_m - t_s):
                raising_delay.append(max(0.0, t_m - t_s))
    spec = {p.key: p for p in CANDIDATES['actuator_lag'].params}
    if guesses:
        tau0 = float(np.median([g[0] for g in guesses]))
        dead0 = float(np.median([g[1] for g in guesses]))
    elif raising_delay:
        # motion starts once lam exceeds the weight share; split the delay evenly (D)
        tau0 = dead0 = 0.5 * float(np.median(raising_delay))
    else:
        tau0, dead0 = spec['actuator.tau'].initial, spec['actuator.dead_time'].initial
    ev['initial'] = {'actuator.tau': float(np.clip(tau0, 0.0, spec['actuator.tau'].upper)),
                     'actuator.dead_time': float(np.clip(dead0, 0.0,
                                                         spec['actuator.dead_time'].upper))}
    return ev


def _evidence_aero(replay: Replay, data: _Data, base: _ModelFit) -> dict[str, Any]:
    """Mean operating contact force against v^2 (measured and refitted baseline)."""
    ev: dict[str, Any] = {'per_speed': [], 'text': []}
    v2, Fm, Fs = [], [], []
    for k, r in enumerate(data.runs):
        if r.scenario == 'operating' and 'contact_force' in r.channels:
            F = r.channels['contact_force']
            half = r.t >= 0.5 * r.t[-1]   # after the start-up transient
            v2.append(r.speed_kmh ** 2)
            Fm.append(float(F[half].mean()))
            Fs.append(float(base.sims[k]['contact_force'][half].mean()))
            ev['per_speed'].append({'run': r.index, 'speed_kmh': r.speed_kmh,
                                    'mean_measured_N': Fm[-1], 'mean_model_N': Fs[-1]})
            ev['text'].append(f'{r.label}: mean contact force {Fm[-1]:.1f} N measured, '
                              f'{Fs[-1]:.1f} N refitted baseline')
    c2 = math.nan
    if v2:
        # the baseline has no speed dependence; regress the measured excess over it on v^2
        excess = np.array(Fm) - np.array(Fs)
        x = np.array(v2)
        if len(x) >= 2 and np.ptp(x) > 0:
            A = np.column_stack([x, np.ones_like(x)])
            coef, *_ = np.linalg.lstsq(A, excess, rcond=None)
            c2 = float(coef[0])
            ev['text'].append(f'excess mean force over the baseline grows by {c2:.3g} N/(km/h)^2 '
                              'with v^2 (EN 50367: 0.00097)')
        else:
            c2 = float(excess[0] / x[0]) if x[0] > 0 else math.nan
            ev['text'].append(f'excess mean force {excess[0]:.1f} N at {math.sqrt(x[0]):.0f} km/h '
                              f'({c2:.3g} N/(km/h)^2 if it is all v^2)')
    ev['slope_excess_N_per_kmh2'] = c2
    # initial guess: measured mean minus static F_u over v^2
    F_u = base.values.get('actuator.F_u', replay.value_of('actuator.F_u'))
    guesses = [(f - F_u) / x for f, x in zip(Fm, v2) if x > 0]
    init = float(np.clip(np.median(guesses), 0.0, 0.01)) if guesses else 5e-4
    ev['initial'] = {'actuator.aero_c2': max(init, 1e-4)}
    return ev


def _evidence_friction(replay: Replay, data: _Data, base: _ModelFit) -> dict[str, Any]:
    """Contact-force variance in operation and raising timing against the refitted baseline."""
    ev: dict[str, Any] = {'std_ratio': [], 'text': []}
    for k, r in enumerate(data.runs):
        if r.scenario == 'operating' and 'contact_force' in r.channels:
            F = r.channels['contact_force']
            Fs = base.sims[k]['contact_force']
            half = r.t >= 0.5 * r.t[-1]
            sig = _noise_sigma(F)
            sm = math.sqrt(max(float(F[half].var()) - sig ** 2, 0.0))
            ss = float(Fs[half].std())
            ev['std_ratio'].append({'run': r.index, 'measured_std_N': sm, 'model_std_N': ss,
                                    'ratio': sm / ss if ss > 0 else math.nan})
            ev['text'].append(f'{r.label}: contact-force std {sm:.2f} N measured (noise removed), '
                              f'{ss:.2f} N refitted baseline (ratio {sm / ss:.2f}; dry friction '
                              'lowers it)')
        if r.scenario == 'raising' and 'contact_force' in r.channels:
            F = r.channels['contact_force']
            Fs = base.sims[k]['contact_force']
            thr = max(10.0, 6.0 * _noise_sigma(F))
            t_m, t_s = _first_time(r.t, F > thr), _first_time(r.t, Fs > thr)
            ev['text'].append(f'{r.label}: first contact at {t_m:.3f} s measured, {t_s:.3f} s '
                              f'model; peak {F.max():.0f} N measured, {Fs.max():.0f} N model')
    ev['initial'] = {'actuator.hinge_friction': CANDIDATES['hinge_friction'].params[0].initial}
    return ev


def _start_lag(replay: Replay, data: _Data, base: _ModelFit, ev: dict[str, Any],
               F_u0: float) -> dict[str, float]:
    """Start of the actuator_lag fit: a pre-fit of (tau, dead time) on the lowering run(s).

    Lowering holds the head on the wire while the uplift decays, so its contact force and
    height are smooth, single-minimum functions of tau and the dead time, unlike the raising
    contact force whose impacts make a needle-shaped cost.  Without a lowering run the raising
    collector height serves.  F_u is held at the static estimate from the data and C0 at its
    nominal value (see the candidate loop of :func:`diagnose_pantograph`).
    """
    low = [(k, c) for k, c in data.pairs if data.runs[k].scenario == 'lowering']
    rise = [(k, c) for k, c in data.pairs
            if data.runs[k].scenario == 'raising' and c == 'collector_height']
    start = {'actuator.F_u': F_u0, 'damper.C0': replay.c0_nominal, **ev['initial']}
    specs = list(CANDIDATES['actuator_lag'].params)
    guess = dict(ev['initial'])
    steps = []
    # 1: lowering alone (robust: single minimum); 2: with the raising height, whose lift-off
    # time pins down the other combination of tau and dead time (a slow lag makes the raising
    # contact force a needle a few 10 ms wide that only a start this close can reach)
    for pairs in (low, low + rise) if low else (rise,):
        if not pairs or (steps and pairs == steps[-1][0]):
            continue
        pre = _fit_model(replay, data, 'actuator_lag/pre-fit', specs, guess,
                         {'actuator.F_u': F_u0}, stages=(_Stage(0.0, 2.0, 8, mu0=1e-3),),
                         pairs=pairs, score=False)
        guess = {k: pre.values[k] for k in pre.keys}
        steps.append((pairs, dict(guess), pre.n_sim))
    ev['prefit'] = [{'pairs': [f'{data.runs[k].label} {c}' for k, c in pairs], 'values': vals,
                     'n_sim': n} for pairs, vals, n in steps]
    start.update(guess)
    return start


STARTERS: dict[str, Callable[..., dict[str, float]]] = {'actuator_lag': _start_lag}
"""Candidate-specific starting points (others: static F_u, nominal C0, evidence)."""


EVIDENCE: dict[str, Callable[[Replay, _Data, _ModelFit], dict[str, Any]]] = {
    'actuator_lag': _evidence_lag, 'aero_uplift': _evidence_aero,
    'hinge_friction': _evidence_friction,
}


def _initial_F_u(data: _Data, nominal: float) -> float:
    """Static uplift from the data: the held contact force at 0 km/h (F_c = F_u at rest, Eq. 16)."""
    est = []
    for r in data.runs:
        F = r.channels.get('contact_force')
        if F is None:
            continue
        if r.scenario == 'lowering':
            n0 = max(3, int(np.searchsorted(r.t, 0.02)))
            est.append(float(np.median(F[:n0])))
        elif r.scenario == 'raising':
            tail = r.t >= r.t[-1] - 0.5
            if float(F[tail].std()) < 5.0 and float(F[tail].mean()) > 10.0:
                est.append(float(F[tail].mean()))
    if not est:
        est = [float(r.channels['contact_force'].mean()) for r in data.runs
               if r.scenario == 'operating' and 'contact_force' in r.channels]
    return float(np.clip(np.median(est), 25.0, 190.0)) if est else nominal


# ---------------------------------------------------------------------------------------------
# The diagnosis


def diagnose_pantograph(runs: Sequence[Mapping[str, Any]], out_dir: str | os.PathLike[str],
                        seed: int = 0, *, params: PantographParams | None = None,
                        h: float = 1e-3, figures: bool = True,
                        rule: SignificanceRule = DEFAULT_RULE,
                        candidates: Sequence[str] | None = None) -> dict[str, Any]:
    """Diagnose measured pantograph runs: now :func:`panto_ros.diagnosis.pantograph.diagnose_pantograph`
    (the level module: catenary structure, noise-aware selection, ``causes``, ``unexplained``);
    kept here for the former import path.  Steps 1-5 of this module's docstring are its
    building blocks; its step 6 (the fixed-gain rule) is replaced by that module's test.

    Parameters
    ----------
    runs : sequence of mapping
        ``{'scenario', 'speed_kmh', 't' [s], 'contact_force' [N] or None,
        'collector_height' [m] or None}`` per run (:func:`validate_runs`).
    out_dir : path-like
        Output folder (created): diagnosis.json, report.md, model.yaml, PNGs.
    seed : int
        Picks, per run, which one of three interleaved blocks is held out.
    params : PantographParams, optional
        Nominal parameters (default ``config/pantograph.yaml``).
    h : float
        Integration step [s] (1 ms, the paper's ODE3 step).
    figures : bool
        Write the PNGs (matplotlib, about 2 s).
    rule : SignificanceRule
        When a candidate is named (the shared default).
    candidates : sequence of str, optional
        Subset of :data:`CANDIDATES` (default all).

    Returns
    -------
    dict
        The content of diagnosis.json.

    Raises
    ------
    DataError
        Unusable runs (:func:`validate_runs`).
    """
    from panto_ros.diagnosis.pantograph import diagnose_pantograph as level
    return level(runs, out_dir, seed, params=params, h=h, figures=figures, rule=rule,
                 candidates=candidates)


# ---------------------------------------------------------------------------------------------
# Model file


PARAM_UNITS = {'actuator.F_u': 'N', 'actuator.tau': 's', 'actuator.dead_time': 's',
               'actuator.aero_c2': 'N/(km/h)^2', 'actuator.hinge_friction': 'N m',
               'actuator.friction_omega': 'rad/s', 'catenary.k0': 'N/m', 'catenary.a1': '1',
               'catenary.a2': '1', 'catenary.a3': '1', 'catenary.L_c': 'm', 'catenary.L_d': 'm'}


def _unit_of(key: str) -> str:
    if key.startswith('damper.cases.') and key.endswith('.C0'):
        return 'N s/m'
    return PARAM_UNITS.get(key, '')


def write_pantograph_model(path: str | os.PathLike[str], overrides: Mapping[str, float], *,
                           cause: str, damper_case: int, label: str) -> None:
    """Write a pantograph model file (format in the module docstring).

    Parameters
    ----------
    path : path-like
    overrides : mapping of dotted key to value (SI)
    cause : str
        The named effect or 'none'.
    damper_case : int
        Damper case the ``damper.cases.<n>`` overrides were fitted with.
    label : str
        What the values were calibrated to (goes into each source label).
    """
    import yaml
    doc = {
        'kind': MODEL_FILE_KIND, 'version': 1, 'cause': cause, 'damper_case': int(damper_case),
        'overrides': {k: {'value': float(v), 'unit': _unit_of(k),
                          'source': f'calibrated to: {label}'} for k, v in overrides.items()},
    }
    with open(os.fspath(path), 'w', encoding='utf-8') as fh:
        fh.write('# Pantograph model from panto diagnose --level pantograph; load with\n'
                 '# panto_ros.analysis.diagnose_pantograph.load_pantograph_model(path, params)\n')
        yaml.safe_dump(doc, fh, sort_keys=False)


def load_pantograph_model(path: str | os.PathLike[str],
                          params: PantographParams) -> PantographParams:
    """Apply a pantograph model file to parameters.

    Parameters
    ----------
    path : path-like
        A file written by :func:`write_pantograph_model` (``kind: panto_ros/pantograph_model``);
        an override may be ``{value, unit, source}`` or a bare number (source: the file).
    params : PantographParams

    Returns
    -------
    PantographParams
        Validated copy with the overrides and their source labels.

    Raises
    ------
    ParameterError
        Unreadable file, wrong kind or version, an unknown key, a wrong unit, an invalid value,
        or a damper case other than the one the file was fitted with.
    """
    import yaml
    path = os.fspath(path)
    try:
        with open(path, encoding='utf-8') as fh:
            doc = yaml.safe_load(fh)
    except OSError as err:
        raise ParameterError('<model file>', path, f'cannot read: {err.strerror}') from err
    except yaml.YAMLError as err:
        raise ParameterError('<model file>', path, f'not valid YAML: {err}') from err
    if not isinstance(doc, Mapping) or doc.get('kind') != MODEL_FILE_KIND:
        kind = doc.get('kind') if isinstance(doc, Mapping) else None
        raise ParameterError('kind', kind, f'{path}: expected kind: {MODEL_FILE_KIND}')
    if doc.get('version', 1) != 1:
        raise ParameterError('version', doc.get('version'), f'{path}: only version 1 is known')
    overrides = doc.get('overrides') or {}
    if not isinstance(overrides, Mapping):
        raise ParameterError('overrides', overrides, f'{path}: expected a mapping')
    case = doc.get('damper_case')
    if case is not None and case != params.damper.case:
        raise ParameterError('damper_case', case, f'{path} was fitted with damper case {case}; '
                             f'the parameters select case {params.damper.case}')
    raw = to_raw(params)
    sources = dict(params.sources)
    for key, leaf in overrides.items():
        if isinstance(leaf, Mapping):
            if 'value' not in leaf:
                raise ParameterError(f'overrides.{key}', leaf, 'expected {value, unit, source}')
            value, unit = leaf['value'], leaf.get('unit')
            source = leaf.get('source') or f'model file {path}'
            want = _unit_of(str(key))
            if unit is not None and want and unit != want:
                raise ParameterError(f'overrides.{key}', value, f'unit {unit!r}, expected {want!r}')
        else:
            value, source = leaf, f'model file {path}'
        node = _leaf_of(raw, str(key), value)
        node['value'] = value
        node['source'] = source
        sources[str(key)] = source
    return from_raw(raw, sources=sources)


def _leaf_of(raw: dict[str, Any], key: str, value: Any) -> dict[str, Any]:
    node: Any = raw
    for part in key.split('.'):
        if isinstance(node, Mapping) and part in node:
            node = node[part]
        elif isinstance(node, Mapping) and part.isdigit() and int(part) in node:
            node = node[int(part)]
        else:
            raise ParameterError(f'overrides.{key}', value, 'unknown parameter key')
    if not (isinstance(node, dict) and 'value' in node):
        raise ParameterError(f'overrides.{key}', value, 'not a parameter leaf')
    return node


# ---------------------------------------------------------------------------------------------
# Report and figures


def _fmt(v: float, unit: str = '') -> str:
    s = f'{v:.4g}' if isinstance(v, float) and math.isfinite(v) else str(v)
    return f'{s} {unit}'.strip()


def _report(res: dict[str, Any], rule: SignificanceRule) -> str:
    L = ['# Pantograph diagnosis', '']
    if res['cause'] == 'none':
        L.append('**Cause: none** -- no candidate effect passes the significance rule; the '
                 'refitted baseline explains the data.')
    else:
        ps = ', '.join(f'{k} = {_fmt(v, res["param_units"].get(k, ""))}'
                       for k, v in res['params'].items())
        L.append(f'**Cause: {res["cause"]}** ({ps}).')
    L += ['', f'Held-out NRMSE: nominal {res["nrmse_nominal"]:.4f}, refitted baseline '
          f'(before) {res["nrmse_before"]:.4f}, extended (after) {res["nrmse_after"]:.4f}: '
          f'gain {100 * res["gain"]:.1f} % ({100 * res["gain_vs_nominal"]:.1f} % over the '
          'nominal model).', '']
    b = res['baseline_refit']
    L += ['## Baseline re-fit', '', b['text'], '', '| parameter | nominal | refit | s.e. |',
          '|---|---|---|---|']
    for k in b['params']:
        L.append(f'| {k} [{b["units"][k]}] | {b["nominal"][k]:.5g} | {b["params"][k]:.5g} | '
                 f'{b["param_se"][k]:.2g} |')
    only = b['baseline_only']
    L += ['', 'Baseline-only refit (no effect): ' + ', '.join(
        f'{k} = {v:.5g} {b["units"][k]}' for k, v in only['params'].items())
        + f' ({only["note"]}); held-out NRMSE nominal {b["nrmse_nominal"]:.4f} -> refit '
        f'{b["nrmse_refit"]:.4f} (gain {100 * b["gain"]:.1f} %).', '', '## Candidates', '',
          '| candidate | parameters | held-out NRMSE | gain | dBIC | z | significant |',
          '|---|---|---|---|---|---|---|']
    for d in res['ranking']:
        ps = ', '.join(f'{k.split(".")[-1]} = {v:.4g} +- {d["param_se"][k]:.2g} {d["units"][k]}'
                       for k, v in d['params'].items())
        L.append(f'| {d["name"]} | {ps} | {d["nrmse_held_out"]:.4f} | {100 * d["gain"]:.1f} % | '
                 f'{d["delta_bic"]:.1f} | {d["z_size"]:.1f} | '
                 f'{"yes" if d["significant"] else "no"} |')
    L += ['', f'Rule: {rule.describe()}.', '', '### Evidence', '']
    for d in res['ranking']:
        L.append(f'- **{d["name"]}** ({d["reason"]}):')
        for line in d['evidence'].get('text', []):
            L.append(f'  - {line}')
    L += ['', '## Error table (held-out samples)', '',
          '| run | channel | RMSE nominal | RMSE baseline | RMSE extended | NRMSE baseline | '
          'NRMSE extended |', '|---|---|---|---|---|---|---|']
    for e in res['error_table']:
        u = e['unit']
        L.append(f'| {e["label"]} | {e["channel"]} | {_fmt(e["rmse_nominal"], u)} | '
                 f'{_fmt(e["rmse_baseline"], u)} | {_fmt(e["rmse_extended"], u)} | '
                 f'{e["nrmse_baseline"]:.4f} | {e["nrmse_extended"]:.4f} |')
    s = res['split']
    L += ['', '## Method', '',
          f'Interleaved blocks ({s["method"]}): one block in {s["every"]} held out '
          f'({s["n_held_out"]} held-out samples in {s["n_held_out_blocks"]} blocks, '
          f'{s["n_train"]} training samples; seed {s["seed"]}). Fits use training samples only; '
          'NRMSE = RMS(residual) / std(measured) per run and channel, total = RMS over them. '
          f'Simulation: ODE3, h = {res["h"] * 1e3:g} ms, {res["timing"]["n_sim"]} run simulations '
          f'in {res["timing"]["sim_time_s"]:.1f} s.', '']
    L += ['The extended model is `model.yaml` (kind panto_ros/pantograph_model): parameter '
          'overrides loaded by `load_pantograph_model(path, params)`.', '']
    if res.get('files'):
        L += ['## Files', ''] + [f'- `{f}`' for f in res['files']] + ['']
        for f in res['files']:
            if f.endswith('.png'):
                L.append(f'![{f}]({f})')
    L.append('')
    return '\n'.join(L)


def _figures(out_dir: str, data: _Data, nominal: _ModelFit, base: _ModelFit,
             final: _ModelFit, cause: str) -> list[str]:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    from scipy.signal import welch
    files = []
    pairs = data.pairs
    n = len(pairs)
    scale = {'contact_force': 1.0, 'collector_height': 1e3}
    ylab = {'contact_force': 'N', 'collector_height': 'mm'}
    ext = f'extended ({cause})' if cause != 'none' else 'extended (= baseline)'

    fig, axes = plt.subplots(n, 1, figsize=(10, 2.2 * n), squeeze=False)
    for ax, (k, c) in zip(axes[:, 0], pairs):
        r = data.runs[k]
        s = scale[c]
        ax.plot(r.t, r.channels[c] * s, color='0.6', lw=0.8, label='measured')
        ax.plot(r.t, base.sims[k][c] * s, color='C0', lw=1.0, label='baseline (refit)')
        ax.plot(r.t, final.sims[k][c] * s, color='C3', lw=1.0, ls='--', label=ext)
        ax.set_ylabel(f'{c} [{ylab[c]}]', fontsize=8)
        ax.set_title(r.label, fontsize=9)
    axes[0, 0].legend(fontsize=8, loc='best')
    axes[-1, 0].set_xlabel('t [s]')
    fig.tight_layout()
    fig.savefig(os.path.join(out_dir, 'overlay.png'), dpi=80)
    plt.close(fig)
    files.append('overlay.png')

    fig, axes = plt.subplots(n, 1, figsize=(10, 2.0 * n), squeeze=False)
    for ax, (k, c) in zip(axes[:, 0], pairs):
        r = data.runs[k]
        s = scale[c]
        ax.plot(r.t, (base.sims[k][c] - data.meas[(k, c)]) * s, color='C0', lw=0.7,
                label='before (baseline)')
        ax.plot(r.t, (final.sims[k][c] - data.meas[(k, c)]) * s, color='C3', lw=0.7,
                label=f'after ({cause})')
        lim = ax.get_ylim()
        ax.fill_between(r.t, lim[0], lim[1], where=data.held[k], color='0.9', zorder=0)
        ax.set_ylim(lim)
        ax.set_ylabel(f'residual [{ylab[c]}]', fontsize=8)
        ax.set_title(f'{r.label}: {c} (grey: held out)', fontsize=9)
    axes[0, 0].legend(fontsize=8)
    axes[-1, 0].set_xlabel('t [s]')
    fig.tight_layout()
    fig.savefig(os.path.join(out_dir, 'residuals.png'), dpi=80)
    plt.close(fig)
    files.append('residuals.png')

    chans = [c for c in CHANNELS if any(cc == c for _, cc in pairs)]
    fig, axes = plt.subplots(1, len(chans), figsize=(5 * len(chans), 3.5), squeeze=False)
    for ax, c in zip(axes[0], chans):
        for lab, mf, col in (('before', base, 'C0'), ('after', final, 'C3')):
            f_ref: np.ndarray | None = None
            acc = None
            for k, cc in pairs:
                if cc != c:
                    continue
                r = data.runs[k]
                fs = 1.0 / float(np.median(np.diff(r.t)))
                f, P = welch((mf.sims[k][c] - data.meas[(k, c)]) * scale[c], fs=fs,
                             nperseg=min(1024, r.t.size))
                if f_ref is None:
                    f_ref, acc = f, P
                else:
                    acc = acc + np.interp(f_ref, f, P)
            keep = (f_ref > 0) & (f_ref <= 5.0 * EVAL_BAND_HZ)
            ax.loglog(f_ref[keep], acc[keep], color=col, label=lab)
        ax.set_xlabel('f [Hz]')
        ax.set_ylabel(f'PSD of {c} residual [{ylab[c]}^2/Hz]', fontsize=8)
        ax.set_title(f'in the 0-{EVAL_BAND_HZ:g} Hz evaluation band', fontsize=9)
        ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(os.path.join(out_dir, 'residual_psd.png'), dpi=80)
    plt.close(fig)
    files.append('residual_psd.png')

    fig, ax = plt.subplots(figsize=(max(6, 1.2 * n), 3.5))
    x = np.arange(n)
    w = 0.27
    for j, (lab, mf) in enumerate((('nominal', nominal), ('baseline (refit)', base), (ext, final))):
        ax.bar(x + (j - 1) * w, [row['nrmse_held_out'] for row in mf.rows], w, label=lab)
    ax.set_xticks(x)
    ax.set_xticklabels([f'{data.runs[k].label}\n{c}' for k, c in pairs], fontsize=7)
    ax.set_ylabel('held-out NRMSE')
    ax.set_yscale('log')
    ax.legend(fontsize=8)
    ax.set_title('error per phase, speed and channel')
    fig.tight_layout()
    fig.savefig(os.path.join(out_dir, 'error_table.png'), dpi=80)
    plt.close(fig)
    files.append('error_table.png')
    return files
