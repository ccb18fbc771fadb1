#!/usr/bin/env python3
"""Wall time and real-time factor of a 20 s operating run at 1 kHz with ODE3, against solve_ivp.

All figures come from one process, one run after another, so they compare as ratios on a noisy
machine.  "Equal accuracy": the solve_ivp baseline uses the loosest rtol (from a ladder) whose
contact-force error against a tight reference is no larger than the ODE3 run's own error.
The paper's Simulink took 11.46 s for the same 20 s (AMD Ryzen 5 2600X).

Usage: python benchmarks/sim_speed.py [--duration S]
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

from panto_ros.model.params import load_params  # noqa: E402
from panto_ros.sim.reference import run_reference  # noqa: E402
from panto_ros.sim.runner import run  # noqa: E402
from panto_ros.sim.scenarios import build  # noqa: E402


def best_of(fn, repeat=3):
    best, out = float('inf'), None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--duration', type=float, default=20.0)
    args = ap.parse_args()
    p = load_params(case=2)
    st = build('operating', p, duration=args.duration)
    T = st.duration
    wall_sampled, r_s = best_of(lambda: run(st, coupling='sampled'))
    wall_internal, r_i = best_of(lambda: run(st, coupling='internal'))
    ref = run_reference(st, rtol=1e-11, atol=1e-13)
    n = len(r_s['t'])
    err_s = float(np.max(np.abs(r_s['F_c'] - ref['F_c'][:n])))
    err_i = float(np.max(np.abs(r_i['F_c'] - ref['F_c'][:n])))
    def equal_accuracy(target):
        for rtol in (1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9):
            try:
                wall_b, rb = best_of(lambda: run_reference(st, rtol=rtol, atol=rtol * 1e-2, exact=False),
                                     repeat=1)
            except Exception:            # too loose: a trial step leaves the working range
                continue
            err_b = float(np.max(np.abs(rb['F_c'][:n] - ref['F_c'][:n])))
            if err_b <= target:
                return {'method': 'DOP853', 'rtol': rtol, 'wall_time_s': wall_b, 'error_N': err_b,
                        'nfev': int(rb['nfev'])}
        return None

    baseline = equal_accuracy(err_i)
    baseline_s = equal_accuracy(err_s)
    # work-precision: monolithic ODE3 at coarser steps against solve_ivp at each one's accuracy
    ladder = []
    for h in (2e-3, 4e-3):
        wall_h, r_h = best_of(lambda: run(st, coupling='internal', h=h))
        idx = np.rint(r_h['t'] / 1e-3).astype(int)
        err_h = float(np.max(np.abs(r_h['F_c'] - ref['F_c'][idx])))
        b = equal_accuracy(err_h)
        ladder.append({'h_s': h, 'ode3_wall_s': wall_h, 'ode3_error_N': err_h, 'solve_ivp': b,
                       'speedup_vs_solve_ivp': (b['wall_time_s'] / wall_h) if b else None})
    out = {
        'benchmark': 'sim_speed', 'scenario': 'operating', 'case': 2, 'speed_kmh': 200,
        'simulated_s': T, 'step_s': 1e-3,
        'ode3_cosim_wall_s': wall_sampled, 'ode3_cosim_rtf': T / wall_sampled,
        'ode3_cosim_max_error_N': err_s,
        'ode3_monolithic_wall_s': wall_internal, 'ode3_monolithic_rtf': T / wall_internal,
        'ode3_monolithic_max_error_N': err_i,
        'solve_ivp_equal_accuracy': baseline,
        'speedup_monolithic_vs_solve_ivp': (baseline['wall_time_s'] / wall_internal) if baseline else None,
        'solve_ivp_at_cosim_accuracy': baseline_s,
        'speedup_cosim_vs_solve_ivp': (baseline_s['wall_time_s'] / wall_sampled) if baseline_s else None,
        'work_precision_monolithic': ladder,
        'paper_simulink_wall_s_for_20s': 11.46,
        'goal_rtf': 100.0,
    }
    print(f"ODE3 co-simulation: {T:g} s in {wall_sampled:.3f} s ({T / wall_sampled:.0f}x real time)")
    print(json.dumps(out))


if __name__ == '__main__':
    main()
