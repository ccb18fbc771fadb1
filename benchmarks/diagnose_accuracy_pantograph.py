"""Accuracy of ``panto diagnose --level pantograph`` on data from the independent simulator.

24 run sets from ``test/_indep_pantograph.py`` (imports nothing from panto_ros): 4 clean on the
model line, 4 per effect (actuator_lag, aero_uplift, hinge_friction at 0.6-2x their typical
size), 4 with a baseline mismatch (uplift level, damper C0 / F_const), 4 on lines unlike
Eq. 23 (softer and more varied, 50 m spans; stiffer and more uniform; stiffer at 65 m).
Noise 1-2x the default sensor noise; seeds fixed per set.

Prints progress lines, then ONE JSON line: detection per effect ("named right": the effect is
among ``causes`` and no other effect is), false alarms (an effect named in an effect-free set),
catenary-differs detection on the other lines and false catenary-differs on the model line,
``unexplained`` share, seconds per set (goal <= 30 s).

``python benchmarks/diagnose_accuracy_pantograph.py [--jobs N] [--only K,K,...] [--seed S]``
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, '..', 'test'))
sys.path.insert(0, os.path.join(HERE, '..'))

EFFECTS = ('actuator_lag', 'aero_uplift', 'hinge_friction')


def sets(seed: int) -> list[dict]:
    """The 24 sets: kind, effect, scale, line, mismatch, noise, seed."""
    out = []
    for i in range(4):
        out.append({'kind': 'clean', 'effect': None, 'scale': 1.0, 'line': 'model', 'mis': {},
                    'noise': 1.0 + (i % 2)})
    for eff in EFFECTS:
        for i, sc in enumerate((0.6, 1.0, 1.5, 2.0)):
            out.append({'kind': 'effect', 'effect': eff, 'scale': sc, 'line': 'model',
                        'mis': {}, 'noise': 1.0 + (i % 2)})
    for mis in ({'F_u': 80.0}, {'F_u': 62.0}, {'C0_factor': 1.3}, {'F_const_factor': 0.8}):
        out.append({'kind': 'mismatch', 'effect': None, 'scale': 1.0, 'line': 'model',
                    'mis': mis, 'noise': 1.0})
    for i, line in enumerate(('soft_varied', 'stiff_uniform', 'stiff_65', 'soft_varied')):
        out.append({'kind': 'catenary', 'effect': None, 'scale': 1.0, 'line': line, 'mis': {},
                    'noise': 1.0 + (i == 3)})
    for k, s in enumerate(out):
        s['seed'] = seed + k
    return out


def one(spec: dict) -> dict:
    import _indep_pantograph as ip
    from panto_ros.analysis.recording import read_pantograph_runs
    from panto_ros.diagnosis.pantograph import diagnose_pantograph
    with tempfile.TemporaryDirectory() as d:
        tr = ip.truth_for(spec['effect'], spec['scale'], spec['line'], **spec['mis'])
        ip.write_set(tr, d, spec['seed'], noise=spec['noise'])
        t0 = time.perf_counter()
        r = diagnose_pantograph(read_pantograph_runs(os.path.join(d, 'runs.yaml')),
                                os.path.join(d, 'out'), figures=False)
        dt = time.perf_counter() - t0
    named = [c for c in r['causes'] if c in EFFECTS]
    return {**spec, 'causes': r['causes'], 'named': named, 'seconds': dt,
            'catenary_differs': bool(r['baseline_refit']['catenary_differs']),
            'params': r['params'], 'verdict': r['baseline_refit']['verdict'],
            'nrmse_after': r['nrmse_after']}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument('--jobs', type=int, default=1)
    ap.add_argument('--seed', type=int, default=2026)
    ap.add_argument('--only', default=None, help='comma-separated set indices')
    a = ap.parse_args()
    specs = sets(a.seed)
    if a.only:
        specs = [specs[int(i)] for i in a.only.split(',')]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(a.jobs) as ex:
        res = []
        for r in ex.map(one, specs):
            print(f"{r['kind']:9s} {str(r['effect']):15s} x{r['scale']:.1f} {r['line']:13s} "
                  f"{r['mis']} -> {r['causes']} cat={r['catenary_differs']} "
                  f"{r['seconds']:.1f} s", flush=True)
            res.append(r)
    det = {}
    for eff in EFFECTS:
        rs = [r for r in res if r['effect'] == eff]
        if rs:
            det[eff] = sum(r['named'] == [eff] for r in rs) / len(rs)
    free = [r for r in res if r['effect'] is None]
    cat = [r for r in res if r['kind'] == 'catenary']
    model_line = [r for r in res if r['line'] == 'model']
    eff_sets = [r for r in res if r['effect']]
    secs = [r['seconds'] for r in res]
    out = {
        'sets': len(res), 'seed': a.seed, 'jobs': a.jobs,
        'named_right_per_effect': det,
        'named_right': (sum(r['named'] == [r['effect']] for r in eff_sets) / len(eff_sets)
                        if eff_sets else None),
        'false_alarms': sum(bool(r['named']) for r in free), 'effect_free_sets': len(free),
        'catenary_differs_detected': (sum(r['catenary_differs'] for r in cat) / len(cat)
                                      if cat else None),
        'false_catenary_differs_model_line': sum(r['catenary_differs'] for r in model_line),
        'model_line_sets': len(model_line),
        'unexplained_share': sum('unexplained' in r['causes'] for r in res) / len(res),
        'seconds_per_set_mean': sum(secs) / len(secs), 'seconds_per_set_max': max(secs),
        'goal_seconds_per_set': 30.0, 'wall_s': time.perf_counter() - t0,
    }
    print(json.dumps(out))


if __name__ == '__main__':
    main()
