#!/usr/bin/env python3
"""Command-line start-up: wall time of ``panto --help`` and ``panto run operating``, end to end.

Each command runs as a fresh process (``python -m panto_ros.cli ...``, what the console script
runs), ``--repeat`` times (default 5), alternating; the median, minimum and maximum are
reported, with each process's CPU time (user + system: the wall time it would take on an idle
core; on the shared host the load stretches the wall time).  ``panto run operating`` is the full 20 s operating study at 200 km/h with
``series.csv`` and ``metrics.json`` written to a temporary folder.  Beside each, the modules a
run must not import (scipy.signal, scipy.optimize, matplotlib, cyclonedds) are checked in a
process of its own, and as a reference in the same run the time to build the parser with every
sub-command module imported (the wiring before issue 16).

Goal: both under 1 s on this machine (issue 16), with the package's bytecode cached as on any
install (see :data:`PYCACHE`; the first run without a cache is reported beside it).

Usage: python benchmarks/cli_startup.py [--repeat 5]
Prints one JSON object on its last line.
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), '..')
GOAL = 1.0
"""[s] end to end (issue 16)."""
HEAVY = ('scipy.signal', 'scipy.optimize', 'matplotlib', 'cyclonedds', 'numba')


SCRATCH = tempfile.mkdtemp(prefix='panto-cli-')
"""Every folder the benchmark writes (runs' outputs, bytecode caches); removed at its end."""
PYCACHE = os.path.join(SCRATCH, 'pyc')
"""Bytecode cache of the timed processes.  A user's install has one: ``pip install`` compiles
the package, an editable install writes ``__pycache__`` on first import.  This machine's
environment sets ``PYTHONDONTWRITEBYTECODE=1`` (and ``.ci/run`` does, to keep the clone clean),
so without this every run compiled every module from source (0.15-0.2 s, measured): the timed
runs use a cache of their own (``PYTHONPYCACHEPREFIX``), filled by one untimed warm-up run, and
``cold_first_run`` reports one run without any cache."""


def _env(cold: bool = False) -> dict:
    env = dict(os.environ)
    env['PYTHONPATH'] = os.path.abspath(ROOT) + os.pathsep + env.get('PYTHONPATH', '')
    if cold:
        env['PYTHONDONTWRITEBYTECODE'] = '1'
        env['PYTHONPYCACHEPREFIX'] = tempfile.mkdtemp(prefix='pyc-cold-', dir=SCRATCH)
    else:
        env.pop('PYTHONDONTWRITEBYTECODE', None)
        env['PYTHONPYCACHEPREFIX'] = PYCACHE
    return env


def _cpu_children() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


CPU: dict[str, list[float]] = {}
"""CPU time [s] (user + system) of each timed process, by command: what the wall time would be
on an idle core (the shared host's load stretches the wall time, not this)."""


def _time(argv: list[str], key: str = '', cold: bool = False) -> float:
    c0 = _cpu_children()
    t0 = time.perf_counter()
    subprocess.run([sys.executable, '-m', 'panto_ros.cli'] + argv, check=True, env=_env(cold),
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wall = time.perf_counter() - t0
    if key:
        CPU.setdefault(key, []).append(_cpu_children() - c0)
    return wall


def _heavy_imports(argv: list[str]) -> list[str]:
    code = ('import sys\nfrom panto_ros.cli import main\n'
            'try:\n    main(sys.argv[1:])\nexcept SystemExit:\n    pass\n'
            f'print("HEAVY:" + ",".join(m for m in {HEAVY!r} if m in sys.modules))')
    r = subprocess.run([sys.executable, '-c', code] + argv, check=True, env=_env(),
                       capture_output=True, text=True)
    line = [x for x in r.stdout.splitlines() if x.startswith('HEAVY:')][-1]
    return [m for m in line[6:].split(',') if m]


def _time_all_modules() -> float:
    """Reference: building the parser with every sub-command module (the wiring before issue 16)."""
    t0 = time.perf_counter()
    subprocess.run([sys.executable, '-c', 'from panto_ros.cli import build_parser; build_parser()'],
                   check=True, env=_env())
    return time.perf_counter() - t0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--repeat', type=int, default=5)
    a = ap.parse_args()
    try:
        return _measure(a.repeat)
    finally:
        shutil.rmtree(SCRATCH, ignore_errors=True)


def _measure(repeat: int) -> int:
    out_dir = os.path.join(SCRATCH, 'runs')
    cmds = {'help': ['--help'], 'run_operating': ['run', 'operating', '--out', out_dir]}
    times: dict[str, list[float]] = {k: [] for k in cmds}
    ref: list[float] = []
    cold = {'help': _time(['--help'], cold=True),
            'run_operating': _time(['run', 'operating', '--out', os.path.join(out_dir, 'cold')], cold=True)}
    _time(['run', 'operating', '--out', os.path.join(out_dir, 'warm-up')])      # fills PYCACHE
    for i in range(max(1, repeat)):
        for k, argv in cmds.items():
            if k == 'run_operating':        # a fresh folder each time (a used one is refused)
                argv = argv[:-1] + [os.path.join(out_dir, f'run{i}')]
            times[k].append(_time(argv, k))
        ref.append(_time_all_modules())
    out = {'benchmark': 'cli_startup', 'repeat': max(1, repeat), 'cpu_count': os.cpu_count(),
           'load_average_1min': os.getloadavg()[0] if hasattr(os, 'getloadavg') else None}
    ok = True
    for k, ts in times.items():
        med = statistics.median(ts)
        heavy = _heavy_imports(cmds[k] if k == 'help' else ['run', 'operating', '--duration', '0.1'])
        cpu = CPU[k]
        out[k] = {'median_s': round(med, 3), 'min_s': round(min(ts), 3), 'max_s': round(max(ts), 3),
                  'cpu_median_s': round(statistics.median(cpu), 3), 'cpu_min_s': round(min(cpu), 3),
                  'cpu_max_s': round(max(cpu), 3),
                  'heavy_modules_imported': heavy, 'meets_goal': med < GOAL}
        ok = ok and med < GOAL and not heavy
    out['parser_with_every_module_s'] = {'median_s': round(statistics.median(ref), 3),
                                         'min_s': round(min(ref), 3), 'max_s': round(max(ref), 3)}
    out['cold_first_run_s'] = {k: round(v, 3) for k, v in cold.items()}
    out['goal_s'] = GOAL
    out['meets_goal'] = ok
    print(f"panto --help {out['help']['median_s']:.2f} s, panto run operating "
          f"{out['run_operating']['median_s']:.2f} s (median of {out['repeat']})")
    print(json.dumps(out))
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
