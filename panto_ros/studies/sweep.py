"""Parameter sweeps on every local core or on a Dask cluster: ``panto sweep``.

A sweep is a list of *cases*; a case is a plain mapping (picklable, JSON-able)::

    {'scenario': 'operating', 'case': 2, 'speed_kmh': 200.0, 'duration': None, 'h': 0.001,
     'damper': None, 'params_file': None, 'params_digest': '...',
     'overrides': {'damper.cases.2.C0': 9500.0, 'damper.cases.2.F_const': 480.0}}

:func:`evaluate_case` runs one case on the embedded runner (the same coupled stepper as every
other host) and returns one flat table row of inputs and metrics.  :func:`run_cases` runs many,
locally with :class:`concurrent.futures.ProcessPoolExecutor` (all cores, a tqdm progress bar)
or on an existing Dask distributed scheduler (``scheduler='tcp://host:8786'`` or a
``distributed.Client``).  :class:`ResultTable` is the append-only CSV keyed by a hash of the
case: a row is written and flushed as soon as its case finishes, so an interrupted sweep
resumes where it stopped (finished cases are not run again).

Procedure of ``panto sweep``:

1. expand ``--param NAME=SPEC`` axes into cases: a grid (``a,b,c`` or ``lo:hi:n``) or, with
   ``--sample N``, a Latin-hypercube sample of ``lo:hi`` ranges (:func:`grid_cases`,
   :func:`sample_cases`);
2. drop the cases already in ``OUT/sweep.csv`` and run the others (:func:`run_sweep`);
3. write a heat map of one metric over the first two axes (``OUT/heatmap.png``).

Axis names: ``speed`` [km/h], ``case`` (damper case), ``C0`` [N s/m], ``F_const`` [N] and
``bcd_level`` [-] (shorthands for ``damper.cases.<case>.*``), or any dotted parameter key of
``config/pantograph.yaml`` in SI units, e.g. ``base_stop.k_stop``.
"""
from __future__ import annotations

import argparse
import csv
import hashlib
import io
import json
import logging
import math
import os
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from functools import lru_cache
from typing import Any, Callable, Iterable, Iterator, Mapping, Sequence

import numpy as np

from panto_ros.errors import ParameterError, RecordingError, ScenarioError

log = logging.getLogger(__name__)

CASE_SHORTHANDS = ('C0', 'F_const', 'bcd_level')
"""Axis names that stand for ``damper.cases.<case>.<name>``."""
SPECIAL_AXES = ('speed', 'case')
KEY_COLUMNS = ('hash', 'status', 'scenario', 'case', 'speed_kmh', 'duration')
CONTACT_COLUMNS = ('mean', 'std', 'stat_max', 'stat_min', 'max', 'min', 'share_lt50',
                   'share_50_60', 'share_60_80', 'share_80_90', 'share_gt90', 'share_normal',
                   'share_extreme', 'loss_of_contact_share')
SET_COLUMNS = {
    'raising': ('first_contact_time', 'raising_time', 'stabilisation_time', 'max_contact_force'),
    'lowering': ('t1', 't2', 't_total', 'max_acceleration_g', 'max_impact_acceleration_g',
                 'rest_height', 'impact_speed', 'max_damper_force'),
    'pulse': ('settling_time_force', 'settling_time_height', 'max_contact_force',
              'min_contact_force'),
    'operating': (),
}
"""Metric columns of each scenario metric set (contact-force columns come first)."""


# -- per-process caches ----------------------------------------------------------------------
@lru_cache(maxsize=8)
def _base_params(params_file: str | None) -> Any:
    from panto_ros.model.params import load_params
    return load_params(params_file)


def fast_setup(scenario: Any, params: Any, **kwargs: Any) -> Any:
    """:func:`panto_ros.sim.scenarios.build`; the kinematics table (about 0.4 s to build, more
    than a 20 s run) is shared per process by :func:`panto_ros.model.kinematics.shared_table`,
    since a damper or speed sweep does not change geometry, masses or mounting."""
    from panto_ros.sim.scenarios import build
    return build(_scenario(scenario) if isinstance(scenario, str) else scenario, params, **kwargs)


@lru_cache(maxsize=32)
def _scenario(name: str) -> Any:
    """The scenario file, read once per process (a 1000-case sweep reads it once, not 1000 times)."""
    from panto_ros.sim.scenarios import load_scenario
    return load_scenario(name)


@lru_cache(maxsize=8)
def params_digest(params_file: str | None = None) -> str:
    """Short hash of the base parameter values (a changed parameter file invalidates results)."""
    from panto_ros.model.params import as_dict
    raw = json.dumps(as_dict(_base_params(params_file)), sort_keys=True, default=str)
    return hashlib.sha1(raw.encode()).hexdigest()[:12]


@lru_cache(maxsize=32)
def scenario_digest(name: str) -> str:
    """Short hash of a scenario file's content."""
    from panto_ros.sim.scenarios import load_scenario
    sc = load_scenario(name)
    return hashlib.sha1(json.dumps(sc.raw, sort_keys=True, default=str).encode()).hexdigest()[:12]


# -- cases ------------------------------------------------------------------------------------
def make_case(scenario: str = 'operating', *, case: int = 2, speed_kmh: float | None = None,
              duration: float | None = None, h: float = 1e-3, damper: str | None = None,
              params_file: str | None = None, overrides: Mapping[str, Any] | None = None,
              digest: str | None = None) -> dict[str, Any]:
    """A case mapping (see the module docstring); ``digest`` defaults to the parameter file's."""
    return {'scenario': scenario, 'case': int(case),
            'speed_kmh': None if speed_kmh is None else float(speed_kmh),
            'duration': None if duration is None else float(duration), 'h': float(h),
            'damper': damper, 'params_file': params_file,
            'params_digest': digest if digest is not None else params_digest(params_file),
            'scenario_digest': scenario_digest(scenario),
            'overrides': {k: (float(v) if isinstance(v, (int, float)) else v)
                          for k, v in sorted((overrides or {}).items())}}


def case_hash(case: Mapping[str, Any]) -> str:
    """Stable 16-hex-digit key of a case (canonical JSON of everything that defines it)."""
    raw = json.dumps(case, sort_keys=True, default=str)
    return hashlib.sha1(raw.encode()).hexdigest()[:16]


def resolve_axis(name: str, case: int) -> str:
    """Dotted parameter key of an axis name (``C0`` -> ``damper.cases.<case>.C0``)."""
    if name in CASE_SHORTHANDS:
        return f'damper.cases.{case}.{name}'
    return name


def apply_axes(values: Mapping[str, Any], base: Mapping[str, Any]) -> dict[str, Any]:
    """Case kwargs for :func:`make_case` from axis values (speed, case, parameters)."""
    kw = dict(base)
    kw['overrides'] = dict(base.get('overrides') or {})
    case = int(values.get('case', kw.get('case', 2)))
    kw['case'] = case
    for name, v in values.items():
        if name == 'speed':
            kw['speed_kmh'] = float(v)
        elif name == 'case':
            continue
        else:
            kw['overrides'][resolve_axis(name, case)] = float(v)
    return kw


def parse_axis(text: str, sample: bool = False) -> tuple[str, list[float] | tuple[float, float]]:
    """Parse ``NAME=a,b,c`` / ``NAME=lo:hi:n`` (grid) or ``NAME=lo:hi`` (sample range).

    Raises
    ------
    ScenarioError
        Naming the axis and what is malformed.
    """
    if '=' not in text:
        raise ScenarioError(f'axis {text!r}: expected NAME=VALUES, e.g. C0=4000:16000:5 or speed=120,160')
    name, spec = (s.strip() for s in text.split('=', 1))
    if not name:
        raise ScenarioError(f'axis {text!r}: empty name')

    def numbers(parts: Sequence[str]) -> list[float]:
        try:
            vals = [float(p) for p in parts if p.strip()]
        except ValueError:
            raise ScenarioError(f'axis {name}: cannot read numbers from {spec!r}') from None
        if not vals:
            raise ScenarioError(f'axis {name}: no values in {spec!r}')
        if any(not math.isfinite(v) for v in vals):
            raise ScenarioError(f'axis {name}: non-finite value in {spec!r}')
        return vals

    if ':' in spec:
        parts = numbers(spec.split(':'))
        if sample:
            if len(parts) != 2:
                raise ScenarioError(f'axis {name}: a sampled axis needs lo:hi, got {spec!r}')
            lo, hi = parts
            if not hi > lo:
                raise ScenarioError(f'axis {name}: range {spec!r} needs hi > lo')
            return name, (lo, hi)
        if len(parts) != 3 or parts[2] < 1 or parts[2] != int(parts[2]):
            raise ScenarioError(f'axis {name}: expected lo:hi:n with an integer n >= 1, got {spec!r}')
        return name, [float(v) for v in np.linspace(parts[0], parts[1], int(parts[2]))]
    if sample:
        raise ScenarioError(f'axis {name}: a sampled axis needs lo:hi, got {spec!r}')
    return name, numbers(spec.split(','))


def grid_cases(axes: Sequence[tuple[str, Sequence[float]]], base: Mapping[str, Any]) -> list[dict[str, Any]]:
    """Full-factorial cases over the axes (the last axis varies fastest)."""
    import itertools
    names = [a[0] for a in axes]
    out = []
    for combo in itertools.product(*[a[1] for a in axes]):
        values = dict(zip(names, combo))
        c = make_case(**apply_axes(values, base))
        c['axes'] = values
        out.append(c)
    return out


def sample_cases(ranges: Sequence[tuple[str, tuple[float, float]]], n: int, base: Mapping[str, Any],
                 seed: int = 0) -> list[dict[str, Any]]:
    """n cases from a scrambled Latin-hypercube sample of the ranges (reproducible by seed)."""
    from scipy.stats import qmc
    if n < 1:
        raise ScenarioError(f'--sample {n}: need at least 1 case')
    names = [r[0] for r in ranges]
    lo = np.array([r[1][0] for r in ranges])
    hi = np.array([r[1][1] for r in ranges])
    u = qmc.LatinHypercube(d=len(names), seed=seed).random(n)
    pts = qmc.scale(u, lo, hi)
    out = []
    for row in pts:
        values = dict(zip(names, (float(v) for v in row)))
        if 'case' in values:
            values['case'] = int(round(values['case']))
        c = make_case(**apply_axes(values, base))
        c['axes'] = values
        out.append(c)
    return out


# -- evaluation -------------------------------------------------------------------------------
def _case_params(case: Mapping[str, Any]) -> Any:
    p = _base_params(case.get('params_file'))
    changes = {'damper.case': int(case['case'])}
    changes.update(case.get('overrides') or {})
    return p.replace(**changes)


def simulate(case: Mapping[str, Any], spectra: bool = False) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Run one case; return (series, metrics) -- picklable, no model objects.

    Raises
    ------
    ParameterError, ScenarioError, ModelError
        From the parameter set, scenario or integration.
    """
    from panto_ros.analysis.metrics import run_metrics
    from panto_ros.sim.runner import run
    params = _case_params(case)
    setup = fast_setup(case['scenario'], params, speed_kmh=case.get('speed_kmh'),
                       duration=case.get('duration'))
    result = run(setup, case.get('damper'), h=float(case.get('h', 1e-3)))
    metrics = run_metrics(result, spectra=spectra)
    if spectra and setup.scenario.metrics == 'lowering':
        from panto_ros.analysis.metrics import vertical_momentum
        result.series['momentum'] = vertical_momentum(result)
    return result.series, metrics


def simulate_batch(cases: Sequence[Mapping[str, Any]], spectra: bool = False
                   ) -> list[tuple[dict[str, np.ndarray], dict[str, Any]]]:
    """:func:`simulate` for cases of one :func:`batch_key`, stepped together
    (:func:`panto_ros.sim.batch.run_batch`); the same (series, metrics) per case.

    Raises
    ------
    ParameterError, ScenarioError, ModelError
        As :func:`simulate` (for the first case that fails).
    """
    from panto_ros.analysis.metrics import run_metrics, vertical_momentum
    from panto_ros.model.damper import make_damper
    from panto_ros.sim.batch import run_batch
    from panto_ros.sim.runner import resolve_coupling
    if len(cases) < min(2, BATCH_MIN):
        return [simulate(c, spectra=spectra) for c in cases]
    setups, dampers = [], []
    for c in cases:
        params = _case_params(c)
        setups.append(fast_setup(c['scenario'], params, speed_kmh=c.get('speed_kmh'),
                                 duration=c.get('duration')))
        dampers.append(make_damper(c.get('damper'), params))
    if _one_by_one_better(len(cases), setups, dampers):
        return [simulate(c, spectra=spectra) for c in cases]
    b = run_batch(setups, dampers, h=float(cases[0].get('h', 1e-3)), coupling='auto')
    out = []
    for j, st in enumerate(setups):
        result = b.run_result(j)
        metrics = run_metrics(result, spectra=spectra)
        if spectra and st.scenario.metrics == 'lowering':
            result.series['momentum'] = vertical_momentum(result)
        out.append((result.series, metrics))
    return out


def columns_for(metric_set: str, axes: Sequence[str] = ()) -> list[str]:
    """CSV header: key columns, axis columns, contact-force and metric-set columns, timing."""
    if metric_set not in SET_COLUMNS:
        raise ScenarioError(f'metric set {metric_set!r}; valid: {", ".join(SET_COLUMNS)}')
    axis_cols = [f'axis.{a}' for a in axes]
    return (list(KEY_COLUMNS) + axis_cols + [f'cf.{c}' for c in CONTACT_COLUMNS]
            + [f'{metric_set}.{c}' for c in SET_COLUMNS[metric_set]] + ['wall_time', 'error'])


def evaluate_case(case: Mapping[str, Any]) -> dict[str, Any]:
    """Run one case and return its flat table row (never raises for a model failure).

    A case whose parameters are refused or whose integration fails gives a row with
    ``status = 'error'`` and the message in ``error``, so a sweep records it and moves on.
    """
    from panto_ros.errors import PantoError
    from panto_ros.sim.scenarios import load_scenario
    t0 = time.perf_counter()
    row = _case_row(case)
    try:
        _, m = simulate(case)
    except (PantoError, ValueError, ArithmeticError) as err:
        row.update(status='error', error=f'{type(err).__name__}: {err}',
                   speed_kmh=case.get('speed_kmh'))
        row['wall_time'] = time.perf_counter() - t0
        return row
    metric_set = load_scenario(case['scenario']).metrics
    _fill_row(row, case, m['speed_kmh'], m['duration'], m['contact_force'], metric_set,
              m[metric_set] if metric_set in m else {})
    row['wall_time'] = time.perf_counter() - t0
    return row


def _case_row(case: Mapping[str, Any]) -> dict[str, Any]:
    row: dict[str, Any] = {'hash': case_hash(case), 'scenario': case['scenario'],
                           'case': case['case'], 'duration': case.get('duration')}
    for name, v in (case.get('axes') or {}).items():
        row[f'axis.{name}'] = v
    return row


def _fill_row(row: dict[str, Any], case: Mapping[str, Any], speed_kmh: float, duration: float,
              cf: Mapping[str, float], metric_set: str, set_metrics: Mapping[str, float]) -> None:
    """The columns of a finished case (the one layout of the scalar and the batch path)."""
    speed = case.get('speed_kmh')
    row.update(status='ok', error='', speed_kmh=speed_kmh if speed is None else speed,
               duration=duration)
    for c in CONTACT_COLUMNS:
        row[f'cf.{c}'] = cf[c]
    for c in SET_COLUMNS[metric_set]:
        row[f'{metric_set}.{c}'] = set_metrics[c]
    row['sim_time'] = duration


def batch_key(case: Mapping[str, Any]) -> tuple:
    """Cases with equal keys run in one batch (:mod:`panto_ros.sim.batch`): the same scenario,
    run length, step, damper model, parameter file and kinematics (geometry, masses, mounting);
    speed, damper case and every other parameter may differ."""
    geo = tuple(sorted((k, v) for k, v in (case.get('overrides') or {}).items()
                       if k.startswith(_TABLE_GROUPS)))
    return (case['scenario'], case.get('duration'), float(case.get('h', 1e-3)), str(case.get('damper')),
            case.get('params_file'), geo)


BATCH_MIN = 16
"""Fewer cases than this run one by one on the numpy batch path (the compiled path batches any
2 or more, :func:`_one_by_one_better`): a batch step costs about as much as 15-20 scalar steps
(numpy's per-call overhead, measured with ``benchmarks/sweep_throughput.py``), so a small batch
would be slower than its cases one after the other."""
BATCH_MIN_INTERNAL = 96
"""Fewer cases than this whose coupling is ``internal`` (raising, lowering) run one by one: the
internal batch step evaluates the array damper law at all three stages and sub-steps the cases
near the base stop; measured here (host at load 13) it was 0.6-0.8x one by one for 32 lowering
cases and 1.3x for 128."""


def _one_by_one_better(n: int, setups: Sequence[Any], dampers: Sequence[Any]) -> bool:
    """True if n cases of one batch key run faster one by one: on the numpy batch path fewer
    than :data:`BATCH_MIN` (:data:`BATCH_MIN_INTERNAL` for the internal coupling); on the
    compiled path (:mod:`panto_ros.sim.compiled`, when it covers the cases) fewer than 2."""
    from panto_ros.sim import compiled
    from panto_ros.sim.runner import resolve_coupling
    if compiled.enabled() and compiled.covers(setups, dampers):
        return n < min(2, BATCH_MIN)
    internal = resolve_coupling('auto', setups[0], dampers[0]) == 'internal'
    return n < (BATCH_MIN_INTERNAL if internal else BATCH_MIN)


BATCH_MEMORY = 384 * 2 ** 20
"""Memory a batch may use [bytes] (its stored series, :data:`panto_ros.sim.batch.BYTES_PER_CASE_STEP`)."""


def make_batches(cases: Sequence[Mapping[str, Any]], workers: int = 1,
                 memory: float = BATCH_MEMORY) -> list[list[Mapping[str, Any]]]:
    """Group the cases by :func:`batch_key` and cut each group into batches: at least one per
    worker (so every core has work), none larger than ``memory`` allows."""
    from panto_ros.sim.batch import BYTES_PER_CASE_STEP
    groups: dict[tuple, list[Mapping[str, Any]]] = {}
    for c in cases:
        groups.setdefault(batch_key(c), []).append(c)
    out = []
    for key, group in groups.items():
        dur = key[1]
        if dur is None:
            dur = _scenario(key[0]).duration
        per_case = max(1, round(dur / key[2])) * BYTES_PER_CASE_STEP
        cap = max(1, int(memory // per_case))
        size = min(cap, max(1, math.ceil(len(group) / max(1, workers))))
        out.extend(list(group[i:i + size]) for i in range(0, len(group), size))
    return out


def evaluate_batch(cases: Sequence[Mapping[str, Any]]) -> list[dict[str, Any]]:
    """The rows of :func:`evaluate_case` for cases of one :func:`batch_key`, stepped together
    (fewer than :data:`BATCH_MIN`: one by one), with the coupling :func:`simulate` uses
    (``auto``: internal for raising and lowering with a stateless damper, else sampled).

    Cases whose parameters are refused give their error rows; if the integration of the batch
    fails (a non-finite state), every case is run on its own by :func:`evaluate_case`, so the
    rows are the scalar path's.  Contact-force statistics are computed for all cases at once
    (:func:`panto_ros.analysis.metrics.contact_force_stats_rows`).
    """
    from panto_ros.analysis.metrics import contact_force_stats_rows
    from panto_ros.errors import PantoError
    from panto_ros.model.damper import make_damper
    from panto_ros.sim.batch import run_batch
    from panto_ros.sim.runner import resolve_coupling
    if len(cases) < min(2, BATCH_MIN):
        return [evaluate_case(c) for c in cases]
    t0 = time.perf_counter()
    rows: list[dict[str, Any]] = [_case_row(c) for c in cases]
    setups, dampers, idx = [], [], []
    for k, c in enumerate(cases):
        try:
            params = _case_params(c)
            st = fast_setup(c['scenario'], params, speed_kmh=c.get('speed_kmh'), duration=c.get('duration'))
            dampers.append(make_damper(c.get('damper'), params))
        except (PantoError, ValueError, ArithmeticError) as err:
            rows[k].update(status='error', error=f'{type(err).__name__}: {err}',
                           speed_kmh=c.get('speed_kmh'), wall_time=time.perf_counter() - t0)
            continue
        setups.append(st)
        idx.append(k)
    if not setups:
        return rows
    if _one_by_one_better(len(setups), setups, dampers):
        return [rows[k] if rows[k].get('status') == 'error' else evaluate_case(cases[k])
                for k in range(len(cases))]
    h = float(cases[idx[0]].get('h', 1e-3))
    try:
        b = run_batch(setups, dampers, h=h, coupling='auto')
    except (PantoError, ValueError, ArithmeticError):
        log.debug('batch of %d failed; running its cases one by one', len(setups), exc_info=True)
        return [rows[k] if rows[k].get('status') == 'error' else evaluate_case(cases[k])
                for k in range(len(cases))]
    t = b.t
    F = b.field('F_c')
    windows: dict[tuple[float, float], list[int]] = {}
    for j, st in enumerate(setups):
        windows.setdefault(tuple(st.window), []).append(j)
    cf: list[dict[str, float]] = [{} for _ in setups]
    for (w0, w1), cols in windows.items():
        m = (t >= w0) & (t < w1 + 0.5 * h)
        stats = contact_force_stats_rows(F[m][:, cols].T)
        for i, j in enumerate(cols):
            cf[j] = {k: float(v[i]) for k, v in stats.items()}
    metric_set = setups[0].scenario.metrics
    set_metrics = _set_metrics_batch(b, metric_set) if SET_COLUMNS[metric_set] else [{}] * len(setups)
    wall = (time.perf_counter() - t0) / len(setups)
    for j, (k, st) in enumerate(zip(idx, setups)):
        _fill_row(rows[k], cases[k], st.speed * 3.6, st.duration, cf[j], metric_set, set_metrics[j])
        rows[k]['wall_time'] = wall
    return rows


def _set_metrics_batch(b: Any, metric_set: str) -> list[dict[str, float]]:
    """The metric set of :func:`panto_ros.analysis.metrics.run_metrics` for each case of a batch."""
    from panto_ros.analysis import metrics as M
    t = b.t
    F = b.field('F_c')
    out = []
    if metric_set == 'lowering':
        x, y_e, a_e, v_e, F_d = (b.field(k) for k in ('x', 'y_e', 'y_e_ddot', 'y_e_dot', 'F_d'))
    if metric_set == 'pulse':
        y_h = b.field('y_h')
    for j, st in enumerate(b.setups):
        p = st.params
        if metric_set == 'raising':
            out.append(M.raising_metrics(t, np.ascontiguousarray(F[:, j])))
        elif metric_set == 'lowering':
            zone_start = p.damper.s_a / 2.0 - p.damper.s1
            out.append(M.lowering_metrics(t, x[:, j], y_e[:, j], a_e[:, j], zone_start,
                                          p.base_stop.y_stop, v_e=v_e[:, j], F_d=F_d[:, j]))
            if b.coupling == 'internal' and not b.dampers[j].stateful:    # as run_metrics
                M._dense_lowering(b.run_result(j), out[-1], p.base_stop.y_stop)
        elif metric_set == 'pulse':
            sc = st.scenario
            t_p = float(sc.pulse['t_start']) if sc.pulse else 0.0
            Fj = np.ascontiguousarray(F[:, j])
            out.append({'settling_time_force': M.settling_time(t, Fj, t_p, 0.02 * p.actuator.F_u),
                        'settling_time_height': M.settling_time(t, np.ascontiguousarray(y_h[:, j]), t_p, 5e-4),
                        'max_contact_force': float(Fj.max()), 'min_contact_force': float(Fj.min())})
        else:
            out.append({})
    return out


# -- the result table -------------------------------------------------------------------------
class ResultTable:
    """Append-only CSV of sweep rows keyed by case hash, flushed per row.

    Parameters
    ----------
    path : str
        CSV file; created with ``columns`` as header, or opened for appending if it exists
        with the same header.
    columns : list of str

    Raises
    ------
    RecordingError
        If an existing file has a different header (a different sweep: use another --out).
    """

    def __init__(self, path: str, columns: Sequence[str]) -> None:
        self.path = path
        self.columns = list(columns)
        self.rows: dict[str, dict[str, str]] = {}
        if os.path.exists(path) and os.path.getsize(path) > 0:
            self._load()
        else:
            os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
            with open(path, 'w', encoding='utf-8', newline='') as fh:
                csv.writer(fh).writerow(self.columns)
        self._fh = open(path, 'a', encoding='utf-8', newline='')
        self._writer = csv.DictWriter(self._fh, fieldnames=self.columns, extrasaction='ignore',
                                      restval='')

    def _load(self) -> None:
        with open(self.path, 'rb') as fh:
            data = fh.read()
        if not data.endswith(b'\n'):
            # an interrupted write left half a row: drop it (its case runs again)
            cut = data.rfind(b'\n') + 1
            log.warning('%s: dropping an incomplete last row (%d bytes)', self.path, len(data) - cut)
            with open(self.path, 'r+b') as fh:
                fh.truncate(cut)
            data = data[:cut]
        reader = csv.DictReader(io.StringIO(data.decode('utf-8')))
        if reader.fieldnames is None:
            raise RecordingError(f'{self.path}: empty CSV header')
        if list(reader.fieldnames) != self.columns:
            raise RecordingError(
                f'{self.path}: its columns {reader.fieldnames} differ from this sweep\'s '
                f'{self.columns}; use another --out folder for a different sweep')
        for row in reader:
            if row.get('hash'):
                self.rows[row['hash']] = row

    def done(self, retry_errors: bool = False) -> set[str]:
        """Hashes of the finished cases (errors count as finished unless ``retry_errors``)."""
        return {h for h, r in self.rows.items() if not (retry_errors and r.get('status') != 'ok')}

    def append(self, row: Mapping[str, Any]) -> None:
        """Write one row and flush it to disk."""
        self.extend([row])

    def extend(self, rows: Sequence[Mapping[str, Any]]) -> None:
        """Write rows and flush them to disk (one fsync for all)."""
        outs = [{k: _fmt(row.get(k)) for k in self.columns} for row in rows]
        self._writer.writerows(outs)
        self._fh.flush()
        os.fsync(self._fh.fileno())
        for row, out in zip(rows, outs):
            self.rows[str(row['hash'])] = out

    def close(self) -> None:
        """Close the file (idempotent)."""
        if not self._fh.closed:
            self._fh.close()

    def __enter__(self) -> 'ResultTable':
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def _fmt(v: Any) -> str:
    if v is None:
        return ''
    if isinstance(v, float):
        return repr(v)
    return str(v)


def read_table(path: str) -> list[dict[str, Any]]:
    """Rows of a sweep CSV with numbers converted to float (empty cells to NaN)."""
    try:
        with open(path, encoding='utf-8', newline='') as fh:
            rows = list(csv.DictReader(fh))
    except OSError as err:
        raise RecordingError(f'cannot read sweep table {path!r}: {err.strerror}') from err
    out = []
    for r in rows:
        d: dict[str, Any] = {}
        for k, v in r.items():
            if k in ('hash', 'status', 'scenario', 'error'):
                d[k] = v
            else:
                try:
                    d[k] = float(v) if v != '' else math.nan
                except (TypeError, ValueError):
                    d[k] = v
        out.append(d)
    return out


# -- execution --------------------------------------------------------------------------------
def _progress(total: float, enabled: bool, desc: str, unit: str = 'case', **kw: Any) -> Any:
    """The progress bar of sweep, reproduce and launch (tqdm; None when off or not installed)."""
    if not enabled:
        return None
    try:
        from tqdm import tqdm
    except ImportError:  # tqdm is optional: no bar without it
        return None
    return tqdm(total=total, desc=desc, unit=unit, smoothing=0.1, **kw)


_TABLE_GROUPS = ('geometry.', 'masses.', 'mounting.')


def _warm_compiled() -> None:
    """Load the compiled batch kernel (:mod:`panto_ros.sim.compiled`) once, before a pool forks."""
    try:
        from panto_ros.sim import compiled
        compiled.warm()
    except Exception:  # the workers fall back to the numpy path on their own
        log.debug('warm-up of the compiled batch path failed', exc_info=True)


def _warm(items: Sequence[Any]) -> None:
    """Build the parameter and table caches in this process before workers fork from it.

    One table per distinct (parameter file, geometry/mass/mounting overrides); items that are
    not sweep cases (or that wrap one under ``'case'``) are looked into, anything else ignored.
    """
    seen = set()
    flat: list[Any] = []
    batches = False
    for it in items:                     # a batch (list of cases) is looked into as well
        flat.extend(it if isinstance(it, (list, tuple)) else [it])
        batches = batches or (isinstance(it, (list, tuple)) and len(it) >= BATCH_MIN)
    if batches:
        _warm_compiled()
    for it in flat:
        c = it.get('case') if isinstance(it, Mapping) and isinstance(it.get('case'), Mapping) else it
        if not isinstance(c, Mapping) or 'scenario' not in c:
            continue
        geo = tuple(sorted((k, v) for k, v in (c.get('overrides') or {}).items()
                           if k.startswith(_TABLE_GROUPS)))
        key = (c.get('params_file'), geo)
        if key in seen:
            continue
        seen.add(key)
        try:
            fast_setup(c['scenario'], _case_params(c), speed_kmh=c.get('speed_kmh'), duration=0.01)
        except Exception:  # the worker will report the problem with the case itself
            log.debug('warm-up of %s failed', key, exc_info=True)


def run_cases(cases: Sequence[Mapping[str, Any]], fn: Callable[[Mapping[str, Any]], Any] | None = None,
              *, workers: int | None = None, scheduler: Any = None, progress: bool = True,
              desc: str = 'sweep') -> Iterator[tuple[int, Any]]:
    """Run ``fn(case)`` for every case and yield ``(index, result)`` as each finishes.

    Parameters
    ----------
    cases : sequence of mappings
    fn : callable, optional
        A module-level (picklable) function; default :func:`evaluate_case`.
    workers : int, optional
        Local processes; default ``os.cpu_count()``; 1 runs in this process.
    scheduler : str or distributed.Client, optional
        Run on this Dask scheduler instead (``tcp://host:port``, or a connected client).
    progress : bool
        Show a tqdm bar (when tqdm is installed).
    """
    if fn is None:
        fn = globals()['evaluate_case']
    n = len(cases)
    if n == 0:                  # nothing to run (e.g. a resumed sweep that is complete)
        return
    bar = _progress(n, progress, desc)
    try:
        if scheduler is not None:
            yield from _run_dask(cases, fn, scheduler, bar)
            return
        workers = (os.cpu_count() or 1) if workers is None else int(workers)
        if workers < 1:
            raise ScenarioError(f'workers = {workers}: need at least 1')
        if workers == 1 or n == 1:
            for i, c in enumerate(cases):
                r = fn(c)
                if bar is not None:
                    bar.update(1)
                yield i, r
            return
        _warm(cases)
        with ProcessPoolExecutor(max_workers=min(workers, n)) as ex:
            futures = {ex.submit(fn, c): i for i, c in enumerate(cases)}
            try:
                pending = set(futures)
                while pending:
                    done, pending = wait(pending, return_when=FIRST_COMPLETED)
                    for fut in done:
                        if bar is not None:
                            bar.update(1)
                        yield futures[fut], fut.result()
            except BaseException:
                for fut in futures:
                    fut.cancel()
                ex.shutdown(wait=True, cancel_futures=True)
                raise
    finally:
        if bar is not None:
            bar.close()


def _run_dask(cases: Sequence[Mapping[str, Any]], fn: Callable[..., Any], scheduler: Any,
              bar: Any) -> Iterator[tuple[int, Any]]:
    try:
        from distributed import Client, as_completed
    except ImportError as err:
        raise ScenarioError('--scheduler needs Dask distributed: pip install "dask[distributed]"') from err
    own = not isinstance(scheduler, Client)
    try:
        client = Client(scheduler, timeout='20s') if own else scheduler
    except (OSError, TimeoutError) as err:
        raise ScenarioError(f'cannot connect to the Dask scheduler {scheduler!r}: {err}') from err
    try:
        keys = [f'panto-{fn.__name__}-{case_hash(c)}-{i}' for i, c in enumerate(cases)]
        futures = client.map(fn, list(cases), key=keys, pure=False)
        index = {f.key: i for f, i in zip(futures, range(len(futures)))}
        for fut in as_completed(futures):
            if bar is not None:
                bar.update(1)
            yield index[fut.key], fut.result()
    finally:
        if own:
            client.close()


class PoolMap:
    """A ``map(func, iterable)`` on the sweep machinery, for ``differential_evolution(workers=)``.

    Use as a context manager: the process pool (or Dask client) lives from ``__enter__`` to
    ``__exit__``, so an optimiser does not pay for a new pool every generation.  Without the
    context it opens one per call.

    Parameters
    ----------
    workers : int, optional
        Local processes (default all cores; 1: in this process).
    scheduler : str or distributed.Client, optional
        Map on a Dask cluster instead.
    """

    def __init__(self, workers: int | None = None, scheduler: Any = None) -> None:
        self.workers, self.scheduler = workers, scheduler
        self._ex: Any = None
        self._client: Any = None

    def __enter__(self) -> 'PoolMap':
        n = (os.cpu_count() or 1) if self.workers is None else int(self.workers)
        if self.scheduler is not None:
            from distributed import Client
            self._client = (self.scheduler if isinstance(self.scheduler, Client)
                            else Client(self.scheduler, timeout='20s'))
        elif n > 1:
            _warm_compiled()            # optimize and reproduce map batches on this pool
            self._ex = ProcessPoolExecutor(max_workers=n)
        return self

    def __exit__(self, *exc: Any) -> None:
        if self._ex is not None:
            self._ex.shutdown(wait=True, cancel_futures=True)
            self._ex = None
        if self._client is not None and self._client is not self.scheduler:
            self._client.close()
        self._client = None

    def __call__(self, func: Callable[[Any], Any], iterable: Iterable[Any]) -> list[Any]:
        items = list(iterable)
        if self._ex is not None:
            return list(self._ex.map(func, items))
        if self._client is not None:
            return self._client.gather(self._client.map(func, items, pure=False))
        out: list[Any] = [None] * len(items)
        for i, r in run_cases(items, func, workers=self.workers, scheduler=self.scheduler,
                              progress=False):
            out[i] = r
        return out


def run_sweep(cases: Sequence[Mapping[str, Any]], table: ResultTable, *, workers: int | None = None,
              scheduler: Any = None, progress: bool = True, retry_errors: bool = False,
              batch: bool = True) -> dict[str, Any]:
    """Run the cases not yet in ``table``, appending each row as it finishes.

    With ``batch`` (default) the cases are grouped into batches (:func:`make_batches`) that are
    stepped together (:func:`evaluate_batch`), one batch per task; the rows of a batch are
    written (and flushed) when it finishes.  Without, every case is one task
    (:func:`evaluate_case`).  Both give the same rows to rounding (``test_sweep``).

    Returns
    -------
    dict
        ``total``, ``skipped`` (already done), ``ran``, ``errors``, ``wall_time`` [s] and
        ``sim_time`` [s] (simulated seconds of the cases run).
    """
    done = table.done(retry_errors=retry_errors)
    todo = [c for c in cases if case_hash(c) not in done]
    t0 = time.perf_counter()
    errors = 0
    sim = 0.0
    if batch and todo:
        n_workers = (os.cpu_count() or 1) if workers is None else max(1, int(workers))
        if scheduler is not None:
            n_workers = max(n_workers, 8)
        batches = make_batches(todo, n_workers)
        bar = _progress(len(todo), progress, 'sweep')
        try:
            if scheduler is None and n_workers > 1 and len(batches) > 1:
                _warm(todo)
            results = run_cases(batches, evaluate_batch, workers=workers, scheduler=scheduler,
                                progress=False)
            for _, rows in results:
                table.extend(rows)
                if bar is not None:
                    bar.update(len(rows))
                for row in rows:
                    if row.get('status') != 'ok':
                        errors += 1
                        log.warning('case %s failed: %s', row.get('hash'), row.get('error'))
                    else:
                        sim += float(row.get('sim_time') or 0.0)
        finally:
            if bar is not None:
                bar.close()
    else:
        for _, row in run_cases(todo, workers=workers, scheduler=scheduler, progress=progress):
            table.append(row)
            if row.get('status') != 'ok':
                errors += 1
                log.warning('case %s failed: %s', row.get('hash'), row.get('error'))
            else:
                sim += float(row.get('sim_time') or 0.0)
    return {'total': len(cases), 'skipped': len(cases) - len(todo), 'ran': len(todo),
            'errors': errors, 'wall_time': time.perf_counter() - t0, 'sim_time': sim}


# -- CLI --------------------------------------------------------------------------------------
def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``panto sweep``."""
    p.add_argument('--param', '-p', action='append', default=[], metavar='NAME=SPEC',
                   help='axis: NAME=a,b,c or NAME=lo:hi:n (grid), NAME=lo:hi with --sample; '
                   'NAME is speed [km/h], case, C0 [N s/m], F_const [N], bcd_level or a dotted '
                   'parameter key (SI units). Repeat for more axes.')
    p.add_argument('--sample', type=int, default=None, metavar='N',
                   help='Latin-hypercube sample of N cases instead of the full grid')
    p.add_argument('--seed', type=int, default=0, help='seed of --sample (default 0)')
    p.add_argument('--scenario', default='operating', help='scenario (default operating)')
    p.add_argument('--case', type=int, default=2, help='damper case the shorthands refer to (default 2)')
    p.add_argument('--damper', default=None, help='damper model: linear | simplified | full')
    p.add_argument('--duration', type=float, default=None, help='simulated time [s] (default: scenario)')
    p.add_argument('--step', type=float, default=1e-3, help='step [s] (default 0.001)')
    p.add_argument('--params', default=None, help='parameter file (default config/pantograph.yaml)')
    p.add_argument('--out', required=True, help='output folder: sweep.csv, sweep.json, heatmap.png')
    p.add_argument('--metric', default='cf.share_normal',
                   help='column shown in the heat map (default cf.share_normal)')
    p.add_argument('--workers', type=int, default=None, help='local processes (default: all cores)')
    p.add_argument('--scheduler', default=None, metavar='ADDRESS',
                   help='run on this Dask distributed scheduler (e.g. tcp://10.0.0.5:8786)')
    p.add_argument('--retry-errors', action='store_true', help='run failed cases again')
    p.add_argument('--no-batch', action='store_true',
                   help='run the cases one by one instead of stepping compatible cases together')
    p.add_argument('--no-progress', action='store_true', help='no progress bar')
    from panto_ros.outdir import add_overwrite_argument
    add_overwrite_argument(p)      # discards the resume cache too


def build_cases(args: argparse.Namespace) -> tuple[list[dict[str, Any]], list[str]]:
    """Cases and axis names of a ``panto sweep`` command line."""
    from panto_ros.sim.scenarios import load_scenario
    load_scenario(args.scenario)
    if not args.param:
        raise ScenarioError('give at least one axis, e.g. --param C0=4000:16000:4 --param speed=160,200')
    base = {'scenario': args.scenario, 'case': args.case, 'duration': args.duration,
            'h': args.step, 'damper': args.damper, 'params_file': args.params}
    sample = args.sample is not None
    axes = [parse_axis(a, sample=sample) for a in args.param]
    names = [a[0] for a in axes]
    if len(set(names)) != len(names):
        raise ScenarioError(f'axis given twice in {names}')
    p = _base_params(args.params)
    for name in names:
        if name in SPECIAL_AXES:
            continue
        key = resolve_axis(name, args.case)
        try:
            p.replace(**{key: _probe_value(p, key)})
        except ParameterError as err:
            raise ScenarioError(f'axis {name!r}: {err}; valid shorthands: speed, case, '
                                f'{", ".join(CASE_SHORTHANDS)} or a dotted key') from None
    if sample:
        cases = sample_cases(axes, args.sample, base, seed=args.seed)  # type: ignore[arg-type]
    else:
        cases = grid_cases(axes, base)  # type: ignore[arg-type]
    return cases, names


def _probe_value(p: Any, key: str) -> Any:
    node: Any = p
    for part in key.split('.'):
        if isinstance(node, Mapping):
            node = node[int(part)] if part.isdigit() else node[part]
        else:
            if not hasattr(node, part):
                raise ParameterError(key, None, 'unknown key')
            node = getattr(node, part)
    return node


def main(args: argparse.Namespace) -> int:
    """``panto sweep``: run (or resume) a sweep, write the table and the heat map."""
    from panto_ros.sim.scenarios import load_scenario
    cases, names = build_cases(args)
    metric_set = load_scenario(args.scenario).metrics
    columns = columns_for(metric_set, names)
    if args.metric not in columns:
        valid = [c for c in columns if c.startswith(('cf.', f'{metric_set}.'))]
        raise ScenarioError(f'unknown metric {args.metric!r}; valid: {", ".join(valid)}')
    from panto_ros.outdir import prepare_out_dir
    # a folder holding sweep.csv is resumed (the documented behaviour); any other non-empty
    # folder is refused unless --overwrite
    prepare_out_dir(args.out, overwrite=args.overwrite, resumable=('sweep.csv',))
    csv_path = os.path.join(args.out, 'sweep.csv')
    with ResultTable(csv_path, columns) as table:
        stats = run_sweep(cases, table, workers=args.workers, scheduler=args.scheduler,
                          progress=not args.no_progress, retry_errors=args.retry_errors,
                          batch=not getattr(args, 'no_batch', False))
    rows = read_table(csv_path)
    spec = {'scenario': args.scenario, 'case': args.case, 'axes': args.param, 'sample': args.sample,
            'seed': args.seed, 'duration': args.duration, 'h': args.step, 'damper': args.damper,
            'params': args.params, 'stats': stats}
    with open(os.path.join(args.out, 'sweep.json'), 'w', encoding='utf-8') as fh:
        json.dump(spec, fh, indent=2)
    metric = args.metric
    from panto_ros.analysis.figures import sweep_heatmap
    hashes = {case_hash(c) for c in cases}
    mine = [r for r in rows if r['hash'] in hashes]
    png = sweep_heatmap(mine, names, metric, os.path.join(args.out, 'heatmap.png'),
                        title=f'{args.scenario}, case {args.case}')
    rate = stats['sim_time'] / stats['wall_time'] if stats['wall_time'] > 0 else math.nan
    if stats['ran'] == 0:
        print(f'sweep: all {stats["total"]} cases already done in {csv_path} (--overwrite runs '
              'them again)')
    else:
        print(f'sweep: {stats["total"]} cases, {stats["skipped"]} already done, {stats["ran"]} run '
              f'({stats["errors"]} errors) in {stats["wall_time"]:.1f} s '
              f'({rate:.0f} simulated s per wall s)')
    print(f'wrote {csv_path} and {png}')
    return 0 if stats['errors'] == 0 else 1
