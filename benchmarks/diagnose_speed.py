#!/usr/bin/env python3
"""Time to diagnose a 60 s, 1 kHz damper recording and a three-run pantograph set (goal < 30 s each).

Damper: ``panto synth`` data (series_compliance hidden: the slowest candidate, a sample-rate
loop) written as CSV, then read, validated and diagnosed with every output (figures, report,
model file and its reload check) -- what ``panto diagnose DATA --level damper`` does.  Also a
``none`` record, and the diagnosis alone without figures.

Pantograph: ``synth_pantograph`` with the ``three`` run set (raising, operating at 200 km/h,
lowering) and ``diagnose_pantograph`` -- if that module is present; otherwise reported missing.

Usage: python benchmarks/diagnose_speed.py [--duration S] [--effect NAME]
Prints one JSON object on its last line.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), '..'))

from panto_ros.analysis.diagnose import diagnose_damper  # noqa: E402
from panto_ros.analysis.recording import read_damper_recording  # noqa: E402
from panto_ros.analysis.synth import synth_damper  # noqa: E402

GOAL_S = 30.0


def damper(tmp: str, effect: str, duration: float, figures: bool = True) -> dict:
    s = synth_damper(effect, None, 7, duration=duration, mismatch=0.1,
                     temperature=True if effect == 'temperature_viscosity' else None)
    path = s.write(os.path.join(tmp, f'{effect}.csv'))
    t0 = time.perf_counter()
    rec = read_damper_recording(path)
    t1 = time.perf_counter()
    d = diagnose_damper(rec, os.path.join(tmp, f'diag_{effect}'), figures=figures)
    t2 = time.perf_counter()
    return {'effect_hidden': effect, 'cause': d['cause'], 'gain': round(d['gain'], 4),
            'samples': rec.n, 'read_s': round(t1 - t0, 3), 'diagnose_s': round(t2 - t1, 3),
            'total_s': round(t2 - t0, 3), 'figures': figures, 'under_goal': (t2 - t0) < GOAL_S}


def pantograph(tmp: str) -> dict:
    try:
        from panto_ros.analysis.diagnose_pantograph import diagnose_pantograph
        from panto_ros.analysis.synth_pantograph import synth_pantograph
    except ImportError as err:
        return {'status': 'missing', 'reason': str(err)}
    from panto_ros.analysis.recording import read_pantograph_runs
    out = os.path.join(tmp, 'panto_runs')
    synth_pantograph('actuator_lag', 1.0, 3, out, runs='three')   # tau 1 s, dead time 0.3 s
    t0 = time.perf_counter()
    runs = read_pantograph_runs(out)
    d = diagnose_pantograph(runs, os.path.join(tmp, 'panto_diag'), seed=0)
    t1 = time.perf_counter()
    return {'status': 'ok', 'effect_hidden': 'actuator_lag', 'size': {'tau_s': 1.0}, 'runs': len(runs),
            'cause': d.get('cause'), 'gain': d.get('gain'), 'total_s': round(t1 - t0, 3),
            'under_goal': (t1 - t0) < GOAL_S}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--duration', type=float, default=60.0, help='damper record length [s]')
    ap.add_argument('--effect', default='series_compliance', help='hidden damper effect')
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        res = {'goal_s': GOAL_S, 'cpu_count': os.cpu_count(),
               'damper': damper(tmp, args.effect, args.duration),
               'damper_none': damper(tmp, 'none', args.duration),
               'damper_no_figures': damper(tmp, args.effect, args.duration, figures=False),
               'pantograph': pantograph(tmp)}
    for k, v in res['damper'].items():
        print(f'damper {k}: {v}')
    print(f"pantograph: {res['pantograph']}")
    print(json.dumps(res))


if __name__ == '__main__':
    main()
