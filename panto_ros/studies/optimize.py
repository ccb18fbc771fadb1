"""Optimise the damper parameters for an objective from the metrics: ``panto optimize``.

Decision variables: C0 [N s/m] (Eq. 41, section a-b), F_const [N] (d-e-a) and the b-c-d level
[-] (the factor on k11 of Eq. 42), of one damper case slot.  Every candidate is evaluated with
the sweep machinery (:func:`panto_ros.studies.sweep.simulate`, the same stepper as everywhere):

* an operating run at ``--speed`` (default the paper's 200 km/h) over spans 5-7 gives the
  objective, by default the share of normal contact force 60-80 N (maximised);
* a lowering run gives the constraints: total lowering time <= ``--max-lowering-time`` [s] and
  maximum impact acceleration <= ``--max-impact`` [g] (optionally the maximum acceleration
  <= ``--max-acceleration`` [g]).

Constraints enter as penalties, ``J = -objective + W sum(max(0, g_i / limit_i - 1))`` with
W = :data:`PENALTY` percentage points per 100 % violation, so an infeasible candidate always
ranks below a feasible one of any normal share.

Methods: ``de`` -- :func:`scipy.optimize.differential_evolution` with ``vectorized=True``
(scipy >= 1.9): each generation is one call, whose operating and lowering runs are stepped as
batches (:mod:`panto_ros.sim.batch`) on the sweep pool (all cores or a Dask cluster),
deterministic for a seed; ``powell`` and
``nelder-mead`` -- bounded :func:`scipy.optimize.minimize` from a start point (serial).  The
optimum is reported with its full metrics (operating, lowering, raising) beside the paper's
three cases, as ``OUT/optimum.json``, ``OUT/optimize.md`` and a damper model file
``OUT/optimum_damper.yaml`` that ``panto run --damper`` and the damper node load.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import time
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from panto_ros.errors import ScenarioError

NAMES = ('C0', 'F_const', 'bcd_level')
UNITS = {'C0': 'N s/m', 'F_const': 'N', 'bcd_level': '-'}
DEFAULT_BOUNDS = {'C0': (2000.0, 20000.0), 'F_const': (20.0, 1000.0), 'bcd_level': (0.2, 5.0)}
"""Search box: C0 and F_const bracket the paper's cases (4.0-15.57 kN s/m, 31-927.7 N) with
margin; the b-c-d level spans the calibrated 0.32-3.2 likewise."""
PENALTY = 100.0
"""Objective units (percentage points) per 100 % constraint violation."""
OBJECTIVES = {
    'share_normal': ('cf.share_normal', -1.0),
    'share_extreme': ('cf.share_extreme', 1.0),
    'std': ('cf.std', 1.0),
}
"""name: (metric, sign) -- J adds sign * metric (so share_normal is maximised)."""


@dataclass
class Objective:
    """Picklable objective J(x) for a damper case slot (see the module docstring).

    Parameters
    ----------
    slot : int
        Damper case whose C0, F_const and b-c-d level are replaced.
    speed_kmh : float
        Operating speed [km/h].
    objective : str
        Key of :data:`OBJECTIVES`.
    max_lowering_time, max_impact, max_acceleration : float
        Limits [s], [g], [g] (inf: no limit).
    operating_duration, lowering_duration : float or None
        Run lengths [s] (None: the operating window spans 5-7 / the scenario's 5 s).
    params_file : str or None
    """

    slot: int = 2
    speed_kmh: float = 200.0
    objective: str = 'share_normal'
    max_lowering_time: float = 2.0
    max_impact: float = 3.0
    max_acceleration: float = math.inf
    operating_duration: float | None = None
    lowering_duration: float | None = 3.5
    params_file: str | None = None

    def cases(self, x: Sequence[float]) -> tuple[dict[str, Any], dict[str, Any]]:
        """Operating and lowering sweep cases for decision vector x = (C0, F_const, bcd_level)."""
        from panto_ros.studies.sweep import _base_params, make_case
        ov = {f'damper.cases.{self.slot}.{n}': float(v) for n, v in zip(NAMES, x)}
        p = _base_params(self.params_file)
        dur = self.operating_duration
        if dur is None:
            dur = 3 * p.catenary.L_c / (self.speed_kmh / 3.6) + 0.002
        op = make_case('operating', case=self.slot, speed_kmh=self.speed_kmh, duration=dur,
                       params_file=self.params_file, overrides=ov)
        low = make_case('lowering', case=self.slot, duration=self.lowering_duration,
                        params_file=self.params_file, overrides=ov)
        return op, low

    def evaluate(self, x: Sequence[float]) -> dict[str, Any]:
        """Metrics, constraint ratios and J of one candidate."""
        from panto_ros.studies.sweep import evaluate_case
        op, low = self.cases(x)
        return self.judge(x, evaluate_case(op), evaluate_case(low))

    def evaluate_many(self, X: Sequence[Sequence[float]], pool: Any = None,
                      workers: int = 1) -> list[dict[str, Any]]:
        """:meth:`evaluate` of many candidates, their operating and lowering runs stepped as
        batches (:func:`panto_ros.studies.sweep.evaluate_batch`) on ``pool`` (a
        :class:`~panto_ros.studies.sweep.PoolMap`; None: in this process), split in ``workers``
        batches of each kind."""
        from panto_ros.studies.sweep import case_hash, evaluate_batch, make_batches
        pairs = [self.cases(x) for x in X]
        batches = make_batches([c for pr in pairs for c in pr], workers)
        results = pool(evaluate_batch, batches) if pool is not None else map(evaluate_batch, batches)
        rows = {r['hash']: r for rs in results for r in rs}
        return [self.judge(x, rows[case_hash(op)], rows[case_hash(low)])
                for x, (op, low) in zip(X, pairs)]

    def judge(self, x: Sequence[float], r_op: Mapping[str, Any], r_low: Mapping[str, Any]) -> dict[str, Any]:
        """J, objective and constraint ratios of a candidate from its two sweep rows."""
        if r_op['status'] != 'ok' or r_low['status'] != 'ok':
            return {'x': list(map(float, x)), 'J': math.inf,
                    'error': r_op.get('error') or r_low.get('error')}
        metric, sign = OBJECTIVES[self.objective]
        value = float(r_op[metric])
        g = {'t_total': (r_low['lowering.t_total'], self.max_lowering_time),
             'max_impact_acceleration_g': (r_low['lowering.max_impact_acceleration_g'], self.max_impact),
             'max_acceleration_g': (r_low['lowering.max_acceleration_g'], self.max_acceleration)}
        viol = {}
        for k, (v, lim) in g.items():
            v = float(v)
            if not math.isfinite(v):          # never reached the stop within the run
                viol[k] = 1.0
            elif math.isfinite(lim):
                viol[k] = max(0.0, v / lim - 1.0)
            else:
                viol[k] = 0.0
        J = sign * value + PENALTY * sum(viol.values())
        return {'x': list(map(float, x)), 'J': J, 'objective': value, 'violation': viol,
                'feasible': all(v == 0.0 for v in viol.values()),
                'operating': {k[3:]: r_op[k] for k in r_op if k.startswith('cf.')},
                'lowering': {k[9:]: r_low[k] for k in r_low if k.startswith('lowering.')}}

    def __call__(self, x: Sequence[float]) -> float:
        return float(self.evaluate(x)['J'])


def optimise(obj: Objective, bounds: Mapping[str, tuple[float, float]] = DEFAULT_BOUNDS, *,
             method: str = 'de', maxiter: int = 12, popsize: int = 8, seed: int = 0,
             x0: Sequence[float] | None = None, workers: int | None = None,
             scheduler: Any = None, progress: bool = True) -> dict[str, Any]:
    """Run the optimiser; return the optimum, its evaluation and the optimiser's statistics.

    Raises
    ------
    ScenarioError
        For an unknown method or empty bounds.
    """
    from scipy.optimize import differential_evolution, minimize
    from panto_ros.studies.sweep import PoolMap
    b = [tuple(map(float, bounds[n])) for n in NAMES]
    for n, (lo, hi) in zip(NAMES, b):
        if not (math.isfinite(lo) and math.isfinite(hi) and 0.0 < lo < hi):
            raise ScenarioError(f'bounds of {n}: need 0 < lo < hi, got {lo:g}:{hi:g}')
    t0 = time.perf_counter()
    if method == 'de':
        bar = None
        if progress:
            try:
                from tqdm import tqdm
                bar = tqdm(total=maxiter + 1, desc='optimize', unit='gen')
            except ImportError:
                bar = None

        def callback(*_a: Any, **_k: Any) -> None:
            if bar is not None:
                bar.update(1)
        n_workers = (os.cpu_count() or 1) if workers is None else max(1, int(workers))
        with PoolMap(workers=workers, scheduler=scheduler) as pool:
            def generation(X: np.ndarray) -> np.ndarray:
                """J of a whole population (X of shape (variables, S)), one batch per worker."""
                ev = obj.evaluate_many(list(np.asarray(X, dtype=float).T), pool, n_workers)
                evaluated[0] += len(ev)
                return np.array([e['J'] for e in ev], dtype=float)
            evaluated = [0]
            res = differential_evolution(generation, b, maxiter=maxiter, popsize=popsize, seed=seed,
                                         vectorized=True, updating='deferred', polish=False,
                                         tol=0.0, init='latinhypercube', callback=callback)
        if bar is not None:
            bar.close()
        stats = {'nit': int(res.nit), 'nfev': evaluated[0], 'generations_evaluated': int(res.nfev),
                 'message': str(res.message)}
    elif method in ('powell', 'nelder-mead'):
        lo = np.array([v[0] for v in b])
        hi = np.array([v[1] for v in b])
        start = np.asarray(x0 if x0 is not None else 0.5 * (lo + hi), dtype=float)

        def scaled(u: np.ndarray) -> float:     # unit box keeps the simplex well shaped
            return obj(lo + np.clip(u, 0.0, 1.0) * (hi - lo))
        r = minimize(scaled, (start - lo) / (hi - lo), method='Powell' if method == 'powell' else 'Nelder-Mead',
                     bounds=[(0.0, 1.0)] * len(NAMES), options={'maxiter': maxiter, 'xatol': 1e-3}
                     if method == 'nelder-mead' else {'maxiter': maxiter, 'xtol': 1e-3})
        res = type('R', (), {})()
        res.x = lo + np.clip(r.x, 0.0, 1.0) * (hi - lo)
        stats = {'nit': int(getattr(r, 'nit', 0)), 'nfev': int(r.nfev), 'message': str(r.message)}
    else:
        raise ScenarioError(f'unknown method {method!r}; valid: de, powell, nelder-mead')
    best = obj.evaluate(res.x)
    return {'x': dict(zip(NAMES, map(float, res.x))), 'evaluation': best, 'stats': stats,
            'method': method, 'wall_time': time.perf_counter() - t0,
            'bounds': dict(zip(NAMES, b))}


def paper_cases(obj: Objective) -> dict[int, dict[str, Any]]:
    """The same evaluation for the paper's three cases (for comparison)."""
    from panto_ros.studies.sweep import _base_params
    p = _base_params(obj.params_file)
    out = {}
    for c in sorted(p.damper.cases):
        dc = p.damper.cases[c]
        out[c] = obj.evaluate((dc.C0, dc.F_const, dc.bcd_level))
    return out


def raising_of(obj: Objective, x: Sequence[float]) -> dict[str, Any]:
    """Raising metrics of a candidate (reported, not optimised)."""
    from panto_ros.studies.sweep import evaluate_case, make_case
    ov = {f'damper.cases.{obj.slot}.{n}': float(v) for n, v in zip(NAMES, x)}
    r = evaluate_case(make_case('raising', case=obj.slot, params_file=obj.params_file, overrides=ov))
    return {k[8:]: r[k] for k in r if k.startswith('raising.')}


def write_outputs(result: Mapping[str, Any], baseline: Mapping[int, Mapping[str, Any]],
                  raising: Mapping[str, Any], obj: Objective, out: str) -> list[str]:
    """optimum.json, optimize.md and optimum_damper.yaml in folder ``out``."""
    import yaml
    os.makedirs(out, exist_ok=True)
    paths = []
    p = os.path.join(out, 'optimum.json')
    with open(p, 'w', encoding='utf-8') as fh:
        json.dump({'result': result, 'baseline': baseline, 'raising': raising,
                   'objective': obj.__dict__}, fh, indent=2, default=str)
    paths.append(p)
    x = result['x']
    model = {'kind': 'panto_ros/damper_model', 'base': 'simplified', 'case': obj.slot,
             'overrides': {k: round(v, 6) for k, v in x.items()}, 'effects': [],
             'source': f'panto optimize ({result["method"]}): {obj.objective} at {obj.speed_kmh:g} km/h, '
                       f't_total <= {obj.max_lowering_time:g} s, impact <= {obj.max_impact:g} g'}
    p = os.path.join(out, 'optimum_damper.yaml')
    with open(p, 'w', encoding='utf-8') as fh:
        yaml.safe_dump({k: v for k, v in model.items() if k != 'source'}, fh, sort_keys=False)
        fh.write(f'# {model["source"]}\n')
    paths.append(p)
    ev = result['evaluation']
    lines = ['# panto optimize', '',
             f'Objective: {obj.objective} at {obj.speed_kmh:g} km/h (spans 5-7); constraints: total '
             f'lowering time <= {obj.max_lowering_time:g} s, maximum impact acceleration <= '
             f'{obj.max_impact:g} g' + (f', maximum acceleration <= {obj.max_acceleration:g} g'
                                        if math.isfinite(obj.max_acceleration) else '') + '.',
             f'Method {result["method"]}: {result["stats"]["nfev"]} evaluations, '
             f'{result["stats"]["nit"]} iterations, {result["wall_time"]:.1f} s.', '',
             '| damper | C0 [N s/m] | F_const [N] | b-c-d level | normal [%] | extreme [%] | sigma [N] | '
             't_total [s] | impact [g] | max acc. [g] | feasible |', '|---|---|---|---|---|---|---|---|---|---|---|']

    def row(name: str, e: Mapping[str, Any]) -> str:
        if 'operating' not in e:
            return f'| {name} | ' + ' | '.join(f'{v:.4g}' for v in e['x']) + ' | failed: ' + str(e.get('error')) + ' |'
        o, lo = e['operating'], e['lowering']
        return (f'| {name} | {e["x"][0]:.0f} | {e["x"][1]:.1f} | {e["x"][2]:.3f} | {o["share_normal"]:.1f} | '
                f'{o["share_extreme"]:.1f} | {o["std"]:.2f} | {lo["t_total"]:.2f} | '
                f'{lo["max_impact_acceleration_g"]:.2f} | {lo["max_acceleration_g"]:.1f} | '
                f'{"yes" if e["feasible"] else "no"} |')
    lines.append(row('**optimum**', ev))
    for c, e in baseline.items():
        lines.append(row(f'paper Case {c}', e))
    lines += ['', 'Raising with the optimum: ' + ', '.join(f'{k} {v:.3g}' for k, v in raising.items()
                                                         if isinstance(v, float)), '',
              f'Damper model file: optimum_damper.yaml (`panto run operating --case {obj.slot} '
              f'--damper {os.path.join(out, "optimum_damper.yaml")}`).']
    p = os.path.join(out, 'optimize.md')
    with open(p, 'w', encoding='utf-8') as fh:
        fh.write('\n'.join(lines) + '\n')
    paths.append(p)
    return paths


def _bounds_arg(text: str) -> tuple[str, tuple[float, float]]:
    from panto_ros.studies.sweep import parse_axis
    name, rng = parse_axis(text, sample=True)
    if name not in NAMES:
        raise ScenarioError(f'--bounds {text!r}: unknown variable {name!r}; valid: {", ".join(NAMES)}')
    return name, rng  # type: ignore[return-value]


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``panto optimize``."""
    p.add_argument('--out', required=True, help='output folder (optimum.json, optimize.md, optimum_damper.yaml)')
    p.add_argument('--objective', default='share_normal', choices=sorted(OBJECTIVES),
                   help='share_normal (maximised), share_extreme or std (minimised)')
    p.add_argument('--speed', type=float, default=200.0, help='operating speed [km/h] (default 200)')
    p.add_argument('--max-lowering-time', type=float, default=2.0, help='limit of the total lowering time [s]')
    p.add_argument('--max-impact', type=float, default=3.0, help='limit of the maximum impact acceleration [g]')
    p.add_argument('--max-acceleration', type=float, default=math.inf, help='limit of the maximum acceleration [g]')
    p.add_argument('--bounds', action='append', default=[], metavar='NAME=LO:HI',
                   help='search range of C0 [N s/m], F_const [N] or bcd_level [-] (repeatable)')
    p.add_argument('--method', default='de', choices=('de', 'powell', 'nelder-mead'))
    p.add_argument('--maxiter', type=int, default=12, help='generations (de) or iterations (default 12)')
    p.add_argument('--popsize', type=int, default=8, help='de population per variable (default 8)')
    p.add_argument('--seed', type=int, default=0, help='de seed (default 0)')
    p.add_argument('--case', type=int, default=2, help='damper case slot to modify (default 2)')
    p.add_argument('--params', default=None, help='parameter file (default config/pantograph.yaml)')
    p.add_argument('--workers', type=int, default=None, help='local processes (default all cores)')
    p.add_argument('--scheduler', default=None, metavar='ADDRESS', help='evaluate on a Dask scheduler')
    p.add_argument('--no-progress', action='store_true')
    from panto_ros.outdir import add_overwrite_argument
    add_overwrite_argument(p)


def main(args: argparse.Namespace) -> int:
    """``panto optimize``: search the damper parameters, report the optimum and its metrics."""
    from panto_ros.studies.sweep import _base_params
    p = _base_params(args.params)
    if args.case not in p.damper.cases:
        raise ScenarioError(f'unknown damper case {args.case}; valid: {", ".join(map(str, sorted(p.damper.cases)))}')
    for name, v in (('--max-lowering-time', args.max_lowering_time), ('--max-impact', args.max_impact),
                    ('--max-acceleration', args.max_acceleration), ('--speed', args.speed)):
        if not v > 0.0:
            raise ScenarioError(f'{name} = {v!r} must be > 0')
    if args.maxiter < 1 or args.popsize < 2:
        raise ScenarioError('--maxiter must be >= 1 and --popsize >= 2')
    bounds = dict(DEFAULT_BOUNDS)
    bounds.update(dict(_bounds_arg(b) for b in args.bounds))
    from panto_ros.outdir import check_out_dir, prepare_out_dir
    check_out_dir(args.out, overwrite=args.overwrite)       # refused before the search
    obj = Objective(slot=args.case, speed_kmh=args.speed, objective=args.objective,
                    max_lowering_time=args.max_lowering_time, max_impact=args.max_impact,
                    max_acceleration=args.max_acceleration, params_file=args.params)
    res = optimise(obj, bounds, method=args.method, maxiter=args.maxiter, popsize=args.popsize,
                   seed=args.seed, workers=args.workers, scheduler=args.scheduler,
                   progress=not args.no_progress)
    base = paper_cases(obj)
    rai = raising_of(obj, [res['x'][n] for n in NAMES])
    prepare_out_dir(args.out, overwrite=args.overwrite)
    paths = write_outputs(res, base, rai, obj, args.out)
    ev = res['evaluation']
    x = res['x']
    print(f'optimum: C0 {x["C0"]:.0f} N s/m, F_const {x["F_const"]:.1f} N, b-c-d level {x["bcd_level"]:.3f}: '
          f'{obj.objective} {ev.get("objective", math.nan):.2f}, '
          f'{"feasible" if ev.get("feasible") else "INFEASIBLE"} '
          f'({res["stats"]["nfev"]} evaluations in {res["wall_time"]:.1f} s)')
    for path in paths:
        print(f'wrote {path}')
    return 0
