#!/usr/bin/env python3
"""Sweep throughput: simulated case-seconds per wall-second, all cores against one by one.

A grid of operating cases at 200 km/h (default 8 C0 x 4 F_const = 32 cases of 20 s, the
paper's operating run) is evaluated twice with :func:`panto_ros.sim.sweep.run_cases` and
:func:`panto_ros.sim.sweep.evaluate_case` (exactly what ``panto sweep`` runs): once in this
process, case after case, and once on the process pool with every core.  Both start with warm
per-process caches (parameter set and kinematics table), as a long sweep has; the pool's
start-up is inside its timing.  The two result tables must agree to the last bit.

Goal: >= 200 simulated case-seconds per wall-second on the 2-core machine.

Usage: python benchmarks/sweep_throughput.py [--cases-c0 8] [--cases-fconst 4] [--duration 20]
       [--workers N]
Prints one JSON object on its last line.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..'))

import numpy as np  # noqa: E402

from panto_ros.sim.sweep import _warm, evaluate_case, grid_cases, run_cases  # noqa: E402

GOAL = 200.0
"""Simulated case-seconds per wall-second on 2 cores (issue 3)."""


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--cases-c0', type=int, default=8)
    ap.add_argument('--cases-fconst', type=int, default=4)
    ap.add_argument('--duration', type=float, default=20.0, help='simulated time per case [s]')
    ap.add_argument('--workers', type=int, default=None, help='pool size (default all cores)')
    a = ap.parse_args()
    axes = [('C0', list(np.linspace(4000.0, 16000.0, a.cases_c0))),
            ('F_const', list(np.linspace(30.0, 930.0, a.cases_fconst)))]
    base = {'scenario': 'operating', 'case': 2, 'speed_kmh': 200.0, 'duration': a.duration}
    cases = grid_cases(axes, base)
    n = len(cases)
    sim = n * a.duration
    workers = a.workers or os.cpu_count() or 1
    _warm(cases)

    t0 = time.perf_counter()
    serial = dict(run_cases(cases, evaluate_case, workers=1, progress=False))
    t_serial = time.perf_counter() - t0

    t0 = time.perf_counter()
    parallel = dict(run_cases(cases, evaluate_case, workers=workers, progress=False))
    t_par = time.perf_counter() - t0

    keys = [k for k in serial[0] if k.startswith('cf.')]
    identical = all(serial[i][k] == parallel[i][k] for i in range(n) for k in keys)
    errors = sum(1 for r in parallel.values() if r['status'] != 'ok')
    per_case = [r['wall_time'] for r in serial.values()]
    out = {
        'benchmark': 'sweep_throughput', 'cases': n, 'sim_seconds_per_case': a.duration,
        'workers': workers, 'cpu_count': os.cpu_count(),
        'load_average_1min': os.getloadavg()[0] if hasattr(os, 'getloadavg') else None,
        'serial_wall_s': round(t_serial, 3), 'parallel_wall_s': round(t_par, 3),
        'serial_case_s_per_wall_s': round(sim / t_serial, 1),
        'parallel_case_s_per_wall_s': round(sim / t_par, 1),
        'speedup': round(t_serial / t_par, 2),
        'serial_wall_per_case_s': round(float(np.median(per_case)), 4),
        'goal_case_s_per_wall_s': GOAL, 'meets_goal': sim / t_par >= GOAL,
        'results_identical': identical, 'errors': errors,
    }
    print(f'{n} operating cases of {a.duration:g} s: serial {t_serial:.2f} s, '
          f'{workers} workers {t_par:.2f} s')
    print(json.dumps(out))
    return 0 if identical and errors == 0 else 1


if __name__ == '__main__':
    sys.exit(main())
