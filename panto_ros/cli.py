"""``panto``: the command line of panto_ros.

Sub-commands live in their own modules; each provides ``add_arguments(parser)`` and
``main(args) -> int``.  This file only wires them, so it imports them lazily (``panto run`` does
not pay for matplotlib or DDS).
"""
from __future__ import annotations

import argparse
import importlib
import json
import logging
import os
import sys
from typing import Any, Sequence

from panto_ros.errors import PantoError

SUBCOMMANDS = {
    # name: (module, help)
    'run': ('panto_ros.cli', 'run a scenario on the embedded runner (no ROS, no DDS)'),
    'reproduce': ('panto_ros.analysis.reproduce', "run the paper's studies, write figures and report.md"),
    'damper-test': ('panto_ros.analysis.damper_test', 'bench-style characterisation of the damper models'),
    'sweep': ('panto_ros.sim.sweep', 'parameter sweep on all cores or a Dask cluster'),
    'optimize': ('panto_ros.analysis.optimize', 'optimise damper parameters for an objective'),
    'launch': ('panto_ros.launcher', 'start the node graph as processes over DDS (sim | hil)'),
    'diagnose': ('panto_ros.analysis.diagnose', 'find what the simulation gets wrong in measured data'),
    'synth': ('panto_ros.analysis.synth', 'generate measured-like data with a hidden effect'),
    'bag': ('panto_ros.analysis.bagtools', 'check a rosbag2 MCAP bag, or recover one after a crash'),
}


# -- panto run ---------------------------------------------------------------------------------
def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``panto run``."""
    p.add_argument('scenario', help='scenario name (raising, operating, lowering, force_pulse, '
                   'displacement_pulse) or a scenario YAML file')
    p.add_argument('--case', type=int, default=None, help='damper case 1|2|3 (default: parameter file)')
    p.add_argument('--damper', default=None,
                   help='damper model: linear | simplified | full, or a model file from panto diagnose')
    p.add_argument('--speed', type=float, default=None, help='train speed [km/h] (default: scenario)')
    p.add_argument('--duration', type=float, default=None, help='simulated time [s] (default: scenario)')
    p.add_argument('--out', default=None, help='output folder for series.csv and metrics.json')
    p.add_argument('--params', default=None, help='parameter file (default: config/pantograph.yaml)')
    p.add_argument('--model', default=None,
                   help='pantograph model file from panto diagnose --level pantograph (parameter overrides)')
    p.add_argument('--method', default='ode3', help='integrator: ode3 | rk4 | euler')
    p.add_argument('--step', type=float, default=1e-3, help='step [s] (default 0.001)')
    p.add_argument('--coupling', default='sampled', choices=('sampled', 'internal'),
                   help='damper/catenary sampled once per step (as the node graph) or at every stage')


def _check_choice(value: Any, valid: Sequence[Any], what: str) -> None:
    if value not in valid:
        raise PantoError(f'unknown {what} {value!r}; valid: {", ".join(str(v) for v in valid)}')


def main_run(args: argparse.Namespace) -> int:
    """``panto run``: simulate, write series.csv and metrics.json, print a summary."""
    from panto_ros.analysis.metrics import run_metrics
    from panto_ros.model.damper import DAMPERS
    from panto_ros.model.params import load_params
    from panto_ros.sim.integrators import METHODS
    from panto_ros.sim.runner import run
    from panto_ros.sim.scenarios import build, load_scenario

    _check_choice(args.method, list(METHODS), 'integrator')
    scenario = load_scenario(args.scenario)
    params = load_params(args.params)
    if args.case is not None:
        _check_choice(args.case, sorted(params.damper.cases), 'case')
        params = load_params(args.params, case=args.case)
    if args.model:
        from panto_ros.analysis.diagnose_pantograph import load_pantograph_model
        params = load_pantograph_model(args.model, params)
    if args.damper is not None and args.damper not in DAMPERS and not os.path.exists(args.damper):
        raise PantoError(f'unknown damper {args.damper!r}; valid: {", ".join(DAMPERS)} '
                         'or a model file written by panto diagnose')
    setup = build(scenario, params, speed_kmh=args.speed, duration=args.duration)
    result = run(setup, args.damper, h=args.step, method=args.method, coupling=args.coupling)
    metrics = run_metrics(result)
    if args.out:
        os.makedirs(args.out, exist_ok=True)
        write_series_csv(os.path.join(args.out, 'series.csv'), result.series)
        with open(os.path.join(args.out, 'metrics.json'), 'w', encoding='utf-8') as fh:
            json.dump(metrics, fh, indent=2, allow_nan=True)
    print(summary(metrics))
    if args.out:
        print(f'wrote {os.path.join(args.out, "series.csv")} and {os.path.join(args.out, "metrics.json")}')
    return 0


SERIES_UNITS = {
    't': 's', 'alpha': 'rad', 'alpha_dot': 'rad/s', 'alpha_ddot': 'rad/s^2', 'y_e': 'm',
    'y_e_dot': 'm/s', 'y_e_ddot': 'm/s^2', 'y_h': 'm', 'y_h_dot': 'm/s', 'y_h_ddot': 'm/s^2',
    'F_c': 'N', 'F_d': 'N', 'k_c': 'N/m', 's': 'm', 's_dot': 'm/s', 'x': 'm', 'x_dot': 'm/s',
}


def write_series_csv(path: str, series: dict[str, Any]) -> None:
    """Write the time series as CSV with a header row (SI units listed in the README)."""
    import numpy as np
    names = list(series)
    data = np.column_stack([series[n] for n in names])
    np.savetxt(path, data, delimiter=',', header=','.join(names), comments='', fmt='%.12g')


def summary(m: dict[str, Any]) -> str:
    """A few lines for the terminal."""
    cf = m['contact_force']
    lines = [f"{m['scenario']}: case {m['case']}, damper {m['damper']['model']}, "
             f"{m['speed_kmh']:.0f} km/h, {m['duration']:g} s simulated in {m['wall_time']:.2f} s "
             f"({m['real_time_factor']:.0f}x real time)",
             f"  contact force over {m['window'][0]:.2f}-{m['window'][1]:.2f} s: mean {cf['mean']:.1f} N, "
             f"std {cf['std']:.1f} N, max {cf['max']:.1f} N, min {cf['min']:.1f} N",
             f"  shares: <50 {cf['share_lt50']:.1f} %, 50-60 {cf['share_50_60']:.1f} %, "
             f"60-80 {cf['share_60_80']:.1f} %, 80-90 {cf['share_80_90']:.1f} %, >90 {cf['share_gt90']:.1f} %"]
    if 'raising' in m:
        r = m['raising']
        lines.append(f"  raising: first contact {r['first_contact_time']:.2f} s, stable after "
                     f"{r['raising_time']:.2f} s, max contact force {r['max_contact_force']:.0f} N")
    if 'lowering' in m:
        r = m['lowering']
        lines.append(f"  lowering: t1 {r['t1']:.2f} s, t2 {r['t2']:.2f} s, max acceleration "
                     f"{r['max_acceleration_g']:.2f} g, max impact acceleration "
                     f"{r['max_impact_acceleration_g']:.2f} g, rest at {r['rest_height']:.3f} m")
    if 'pulse' in m:
        r = m['pulse']
        lines.append(f"  pulse: force settles in {r['settling_time_force']:.2f} s, height in "
                     f"{r['settling_time_height']:.2f} s")
    return '\n'.join(lines)


# -- wiring ------------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    """The ``panto`` argument parser with every sub-command."""
    parser = argparse.ArgumentParser(prog='panto', description='panto_ros: pantograph damper HIL tool')
    parser.add_argument('-v', '--verbose', action='store_true', help='debug logging')
    sub = parser.add_subparsers(dest='command', required=True)
    for name, (module, help_text) in SUBCOMMANDS.items():
        sp = sub.add_parser(name, help=help_text)
        if module == 'panto_ros.cli':
            add_arguments(sp)
            sp.set_defaults(_main=main_run)
            continue
        try:
            mod = importlib.import_module(module)
        except ImportError as err:
            sp.set_defaults(_main=None, _missing=f'{name} is not available: {err}')
            continue
        mod.add_arguments(sp)
        sp.set_defaults(_main=mod.main)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``panto`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO,
                        format='%(levelname)s %(name)s: %(message)s')
    if args._main is None:
        print(f'panto: {args._missing}', file=sys.stderr)
        return 2
    try:
        return int(args._main(args) or 0)
    except PantoError as err:
        print(f'panto {args.command}: error: {err}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f'panto {args.command}: interrupted', file=sys.stderr)
        return 130


if __name__ == '__main__':  # pragma: no cover
    sys.exit(main())
