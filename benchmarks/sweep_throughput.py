#!/usr/bin/env python3
"""Sweep throughput: simulated case-seconds per wall-second, batched against one by one.

A grid of operating cases at 200 km/h (default 16 C0 x 16 F_const = 256 cases of 20 s, the
paper's operating run) is evaluated on the process pool with every core, in the same run:

* **one by one** -- :func:`panto_ros.studies.sweep.run_cases` with
  :func:`~panto_ros.studies.sweep.evaluate_case` (one task per case, the scalar coupled stepper);
* **batch** -- the same with :func:`~panto_ros.studies.sweep.make_batches` and
  :func:`~panto_ros.studies.sweep.evaluate_batch` (what ``panto sweep`` runs: each task steps a
  batch of cases together, :mod:`panto_ros.sim.batch`; with numba, the compiled path
  :mod:`panto_ros.sim.compiled`);
* **numpy batch** -- the batch path with the compiled path switched off (``--no-numpy`` skips it).

Besides the wall time, the CPU time of this process and its pool (user + system) is reported
as case-seconds per CPU-second: what an idle host would give per core.

Both start with warm per-process caches (parameter set, kinematics table), as a long sweep has;
the pool's start-up is inside each timing.  ``step_cost`` adds, in this process, one scalar
coupled step against one batch step per case for N = 1, 16, 128, 512 (the gain batching can give
on this host, without the pool).  The largest relative difference between the two
result tables over every contact-force column is reported (goal: <= 1e-9).  With ``--repeat``
the pair is timed several times, alternating, and the spread reported (the host is shared).

Goal: >= 2000 simulated case-seconds per wall-second on the 2-core machine (issue 16).

Usage: python benchmarks/sweep_throughput.py [--cases-c0 16] [--cases-fconst 16] [--duration 20]
       [--workers N] [--repeat 1]
Prints one JSON object on its last line.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import resource
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..'))

import numpy as np  # noqa: E402

from panto_ros.sim import compiled  # noqa: E402
from panto_ros.studies.sweep import (_warm, case_hash, evaluate_batch, evaluate_case,  # noqa: E402
                                     grid_cases, make_batches, run_cases)

GOAL = 2000.0
"""Simulated case-seconds per wall-second on 2 cores (issue 16)."""


def _cpu() -> float:
    """CPU time [s] of this process and its finished children (the pool's workers)."""
    t = 0.0
    for who in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN):
        r = resource.getrusage(who)
        t += r.ru_utime + r.ru_stime
    return t


def _one_by_one(cases, workers):
    return dict(run_cases(cases, evaluate_case, workers=workers, progress=False))


def _batched(cases, workers, jit=True):
    """What ``panto sweep`` runs; ``jit=False``: the numpy batch path (compiled path off in this
    process and the workers it forks)."""
    compiled.set_enabled(jit)
    try:
        out = {}
        for _, rows in run_cases(make_batches(cases, workers), evaluate_batch, workers=workers,
                                 progress=False):
            out.update((r['hash'], r) for r in rows)
    finally:
        compiled.set_enabled(True)
    return {i: out[case_hash(c)] for i, c in enumerate(cases)}


def _timed(fn, *args, **kw):
    c0, t0 = _cpu(), time.perf_counter()
    r = fn(*args, **kw)
    return r, time.perf_counter() - t0, _cpu() - c0


def _step_cost(sizes=(1, 16, 128, 512), case_steps: int = 20000, repeat: int = 5) -> dict:
    """In this process: the cost of one scalar coupled step against one batch step per case of N
    cases (operating, the same held inputs): each timing covers about ``case_steps`` case-steps
    (so each lasts about as long under the same load), alternating, the median of ``repeat`` --
    the gain batching can give on this host, without the pool."""
    from panto_ros.model.params import load_params
    from panto_ros.sim.batch import BatchStepper
    from panto_ros.sim.scenarios import build
    from panto_ros.sim.stepper import CoupledStepper
    st = build('operating', load_params(case=2), duration=1.0)
    k = st.catenary.k_c(0.0)
    times: dict = {'scalar': [], **{n: [] for n in sizes}}
    for _ in range(repeat):
        one = CoupledStepper(st.model, st.y0)
        t0 = time.perf_counter()
        for _ in range(case_steps // 4):
            one.step(0.0, k)
        times['scalar'].append((time.perf_counter() - t0) / (case_steps // 4))
        for n in sizes:
            b = BatchStepper([st.model] * n, [st.y0] * n)
            F, K = np.zeros(n), np.full(n, k)
            steps = max(20, case_steps // n // (4 if n < 16 else 1))
            t0 = time.perf_counter()
            for _ in range(steps):
                b.step(F, K)
            times[n].append((time.perf_counter() - t0) / steps / n)
    med = {k: float(np.median(v)) for k, v in times.items()}
    return {'scalar_us_per_step': round(med['scalar'] * 1e6, 2),
            'batch_us_per_step': {str(n): round(med[n] * n * 1e6, 1) for n in sizes},
            'batch_us_per_step_range': {str(n): [round(min(times[n]) * n * 1e6, 1),
                                                 round(max(times[n]) * n * 1e6, 1)] for n in sizes},
            'batch_us_per_case_step': {str(n): round(med[n] * 1e6, 2) for n in sizes},
            'gain': {str(n): round(med['scalar'] / med[n], 2) for n in sizes},
            'gain_range': {str(n): [round(min(times['scalar']) / max(times[n]), 2),
                                    round(max(times['scalar']) / min(times[n]), 2)] for n in sizes}}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--cases-c0', type=int, default=16)
    ap.add_argument('--cases-fconst', type=int, default=16)
    ap.add_argument('--duration', type=float, default=20.0, help='simulated time per case [s]')
    ap.add_argument('--workers', type=int, default=None, help='pool size (default all cores)')
    ap.add_argument('--repeat', type=int, default=1, help='timed pairs (default 1)')
    ap.add_argument('--no-numpy', action='store_true',
                    help='do not time the numpy batch path (only with the compiled path)')
    a = ap.parse_args()
    axes = [('C0', list(np.linspace(4000.0, 16000.0, a.cases_c0))),
            ('F_const', list(np.linspace(30.0, 930.0, a.cases_fconst)))]
    base = {'scenario': 'operating', 'case': 2, 'speed_kmh': 200.0, 'duration': a.duration}
    cases = grid_cases(axes, base)
    n = len(cases)
    sim = n * a.duration
    workers = a.workers or os.cpu_count() or 1
    _warm(cases)
    _warm(make_batches(cases, workers))          # and the compiled kernel, before the forks
    t_one, t_bat, t_np = [], [], []
    c_one, c_bat, c_np = [], [], []
    for _ in range(max(1, a.repeat)):
        one, t, c = _timed(_one_by_one, cases, workers)
        t_one.append(t)
        c_one.append(c)
        bat, t, c = _timed(_batched, cases, workers)
        t_bat.append(t)
        c_bat.append(c)
        if not a.no_numpy:
            bnp, t, c = _timed(_batched, cases, workers, jit=False)
            t_np.append(t)
            c_np.append(c)
    keys = [k for k in one[0] if k.startswith('cf.')]

    def _worst(other):
        w = 0.0
        for i in range(n):
            for k in keys:
                x, y = float(other[i][k]), float(one[i][k])
                if x != y:
                    w = max(w, abs(x - y) / max(abs(y), 1e-300))
        return w
    worst = _worst(bat)
    worst_np = _worst(bnp) if t_np else 0.0
    step_cost = _step_cost()
    errors = sum(1 for r in list(one.values()) + list(bat.values()) if r['status'] != 'ok')
    rate_one = [sim / t for t in t_one]
    rate_bat = [sim / t for t in t_bat]
    rate_np = [sim / t for t in t_np]
    ratio = [b / o for b, o in zip(rate_bat, rate_one)]

    def _r(v):
        return [round(min(v), 1), round(max(v), 1)] if v else None

    def _m(v):
        return round(float(np.median(v)), 1) if v else None
    out = {
        'benchmark': 'sweep_throughput', 'cases': n, 'sim_seconds_per_case': a.duration,
        'workers': workers, 'cpu_count': os.cpu_count(), 'repeat': len(t_one),
        'batches': len(make_batches(cases, workers)),
        'load_average_1min': os.getloadavg()[0] if hasattr(os, 'getloadavg') else None,
        'one_by_one_wall_s': [round(t, 2) for t in t_one], 'batch_wall_s': [round(t, 2) for t in t_bat],
        'one_by_one_case_s_per_wall_s': round(float(np.median(rate_one)), 1),
        'batch_case_s_per_wall_s': round(float(np.median(rate_bat)), 1),
        'batch_case_s_per_wall_s_range': [round(min(rate_bat), 1), round(max(rate_bat), 1)],
        'speedup_batch_over_one_by_one': round(float(np.median(ratio)), 2),
        'speedup_range': [round(min(ratio), 2), round(max(ratio), 2)],
        'batch_path': 'compiled' if compiled.enabled() else 'numpy',
        'numpy_batch_wall_s': [round(t, 2) for t in t_np],
        'numpy_batch_case_s_per_wall_s': _m(rate_np), 'numpy_batch_case_s_per_wall_s_range': _r(rate_np),
        # CPU time of this process and the pool (user + system): what an idle host would give
        'case_s_per_cpu_s': {'batch': _m([sim / c for c in c_bat]), 'batch_range': _r([sim / c for c in c_bat]),
                             'numpy_batch': _m([sim / c for c in c_np]),
                             'numpy_batch_range': _r([sim / c for c in c_np]),
                             'one_by_one': _m([sim / c for c in c_one]),
                             'one_by_one_range': _r([sim / c for c in c_one])},
        'max_rel_difference': worst, 'max_rel_difference_numpy_batch': worst_np, 'step_cost': step_cost,
        'goal_case_s_per_wall_s': GOAL, 'meets_goal': float(np.median(rate_bat)) >= GOAL,
        'identical_within_1e-9': worst <= 1e-9, 'errors': errors,
    }
    print(f'{n} operating cases of {a.duration:g} s on {workers} workers: one by one '
          f'{min(t_one):.2f} s, batched {min(t_bat):.2f} s')
    print(json.dumps(out))
    ok = max(worst, worst_np) <= 1e-9 and math.isfinite(worst) and math.isfinite(worst_np)
    return 0 if ok and errors == 0 else 1


if __name__ == '__main__':
    sys.exit(main())
