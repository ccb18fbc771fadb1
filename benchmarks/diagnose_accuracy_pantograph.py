"""Accuracy of ``panto diagnose --level pantograph`` on data from the independent simulator.

26 run sets from ``test/_indep_pantograph.py`` (imports nothing from panto_ros), each a 6 s
raising, operating at 200 and 120 km/h for 5 s and a 4 s lowering:

* 2 clean on the model line;
* 12 with one effect (actuator_lag, aero_uplift, hinge_friction, each at 0.6, 1, 1.5, 2x its
  typical size);
* 6 effect-free with what the generator's defaults never vary: uplift level (F_u 80, 62 N),
  damper case values (C0 x1.3, F_const x0.8, C0 x0.75 with F_const x1.25) and both at once;
* 4 on lines unlike Eq. 23 (softer and more varied with 50 m spans and 5 bays, twice; stiffer
  and more uniform; stiffer at 65 m);
* 2 with two effects at once (actuator_lag + aero_uplift, aero_uplift + hinge_friction).

Noise 1-2x the default sensor noise; seeds fixed per set (``--seed`` shifts them all).

Prints progress lines, then ONE JSON line: detection per effect ("named right": exactly the
set's effects among ``causes``), false alarms (an effect named in an effect-free set),
catenary-differs detection on the other lines and false catenary-differs on the model line,
share of fitted sizes within 25 % of the truth (every parameter of every named true effect),
``unexplained`` share, seconds per set (wall and CPU of the diagnosis; goal <= 30 s).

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
TRUTH_KEYS = {'tau': 'actuator.tau', 'dead_time': 'actuator.dead_time',
              'aero_c2': 'actuator.aero_c2', 'hinge_friction': 'actuator.hinge_friction'}


def sets(seed: int) -> list[dict]:
    """The 26 sets: kind, effect, scale, line, mismatch, noise, seed."""
    out = []
    for i in range(2):
        out.append({'kind': 'clean', 'effect': None, 'scale': 1.0, 'line': 'model', 'mis': {},
                    'noise': 1.0 + (i % 2)})
    for eff in EFFECTS:
        for i, sc in enumerate((0.6, 1.0, 1.5, 2.0)):
            out.append({'kind': 'effect', 'effect': eff, 'scale': sc, 'line': 'model',
                        'mis': {}, 'noise': 1.0 + (i % 2)})
    for i, mis in enumerate(({'F_u': 80.0}, {'F_u': 62.0}, {'C0_factor': 1.3},
                             {'F_const_factor': 0.8}, {'C0_factor': 0.75, 'F_const_factor': 1.25},
                             {'F_u': 76.0, 'C0_factor': 1.15})):
        out.append({'kind': 'mismatch', 'effect': None, 'scale': 1.0, 'line': 'model',
                    'mis': mis, 'noise': 1.0 + (i == 5)})
    for i, line in enumerate(('soft_varied', 'stiff_uniform', 'stiff_65', 'soft_varied')):
        out.append({'kind': 'catenary', 'effect': None, 'scale': 1.0, 'line': line, 'mis': {},
                    'noise': 1.0 + (i == 3)})
    for i, two in enumerate(('actuator_lag+aero_uplift', 'aero_uplift+hinge_friction')):
        out.append({'kind': 'two', 'effect': two, 'scale': 1.0, 'line': 'model', 'mis': {},
                    'noise': 1.0 + i})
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
        t0, c0 = time.perf_counter(), time.process_time()
        r = diagnose_pantograph(read_pantograph_runs(os.path.join(d, 'runs.yaml')),
                                os.path.join(d, 'out'), figures=False)
        dt, dc = time.perf_counter() - t0, time.process_time() - c0
    named = [c for c in r['causes'] if c in EFFECTS]
    true = spec['effect'].split('+') if spec['effect'] else []
    sizes = {}
    for eff in true:
        if eff in named:
            for k, v in ip.EFFECTS[eff].items():
                want = v * spec['scale']
                got = float(r['params'].get(TRUTH_KEYS[k], float('nan')))
                sizes[TRUTH_KEYS[k]] = {'true': want, 'fitted': got,
                                        'within_25': abs(got - want) <= 0.25 * abs(want)}
    return {**spec, 'true': true, 'causes': r['causes'], 'named': named, 'seconds': dt,
            'cpu_seconds': dc, 'sizes': sizes,
            'catenary_differs': bool(r['baseline_refit']['catenary_differs']),
            'params': {k: float(v) for k, v in r['params'].items()},
            'verdict': r['baseline_refit']['verdict'], 'nrmse_after': r['nrmse_after'],
            'ambiguous': [a['pair'] for a in r['ambiguous']]}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument('--jobs', type=int, default=1)
    ap.add_argument('--seed', type=int, default=2026)
    ap.add_argument('--only', default=None, help='comma-separated set indices')
    ap.add_argument('--records', default=None, help='append one JSON line per set to this file')
    ap.add_argument('--summarise', default=None,
                    help='print the JSON line of a --records file (e.g. of an unfinished run)')
    a = ap.parse_args()
    if a.summarise:
        with open(a.summarise, encoding='utf-8') as fh:
            res = [json.loads(line) for line in fh if line.strip()]
        print(json.dumps({**summary(res, a.seed, a.jobs, float('nan')), 'from_records': True}))
        return
    specs = sets(a.seed)
    if a.only:
        specs = [specs[int(i)] for i in a.only.split(',')]
    t0 = time.perf_counter()
    with ProcessPoolExecutor(a.jobs) as ex:
        res = []
        for r in ex.map(one, specs):
            ratio = {k: round(v['fitted'] / v['true'], 2) for k, v in r['sizes'].items()}
            print(f"{r['kind']:9s} {str(r['effect']):26s} x{r['scale']:.1f} {r['line']:13s} "
                  f"{r['mis']} -> {r['causes']} cat={r['catenary_differs']} "
                  f"sizes={ratio} "
                  f"{r['seconds']:.1f} s (cpu {r['cpu_seconds']:.1f} s)", flush=True)
            res.append(r)
            if a.records:
                with open(a.records, 'a', encoding='utf-8') as fh:
                    fh.write(json.dumps(r) + '\n')
    print(json.dumps(summary(res, a.seed, a.jobs, time.perf_counter() - t0)))


def summary(res: list[dict], seed: int, jobs: int, wall_s: float) -> dict:
    """The JSON line of the benchmark from its per-set records."""
    right = [r for r in res if r['true']]
    det = {}
    for eff in EFFECTS:
        rs = [r for r in res if r['true'] == [eff]]
        if rs:
            det[eff] = sum(r['named'] == [eff] for r in rs) / len(rs)
    two = [r for r in res if len(r['true']) > 1]
    free = [r for r in res if not r['true']]
    cat = [r for r in res if r['kind'] == 'catenary']
    model_line = [r for r in res if r['line'] == 'model']
    sz = [v['within_25'] for r in res for v in r['sizes'].values()]
    secs = [r['seconds'] for r in res]
    cpu = [r['cpu_seconds'] for r in res]
    return {
        'sets': len(res), 'seed': seed, 'jobs': jobs,
        'named_right_per_effect': det,
        'named_right_two_effects': (sum(sorted(r['named']) == sorted(r['true']) for r in two)
                                    / len(two) if two else None),
        'named_right': (sum(sorted(r['named']) == sorted(r['true']) for r in right) / len(right)
                        if right else None),
        'false_alarms': sum(bool(r['named']) for r in free), 'effect_free_sets': len(free),
        'catenary_differs_detected': (sum(r['catenary_differs'] for r in cat) / len(cat)
                                      if cat else None),
        'false_catenary_differs_model_line': sum(r['catenary_differs'] for r in model_line),
        'model_line_sets': len(model_line),
        'sizes_within_25': sum(sz) / len(sz) if sz else None, 'sizes_checked': len(sz),
        'unexplained_share': sum('unexplained' in r['causes'] for r in res) / len(res),
        'seconds_per_set_mean': sum(secs) / len(secs), 'seconds_per_set_max': max(secs),
        'cpu_seconds_per_set_mean': sum(cpu) / len(cpu), 'cpu_seconds_per_set_max': max(cpu),
        'goal_seconds_per_set': 30.0, 'load_avg_1min_end': os.getloadavg()[0],
        'wall_s': wall_s,
    }


if __name__ == '__main__':
    main()
