"""``panto``: the command line of panto_ros.

Sub-commands live in their own modules; each provides ``add_arguments(parser)`` and
``main(args) -> int``.  This file only wires them: :func:`build_parser` imports the module of
the sub-command named on the command line and no other, so ``panto --help`` and ``panto run``
do not pay for scipy.signal, scipy.optimize, matplotlib or DDS (``benchmarks/cli_startup.py``).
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
    'reproduce': ('panto_ros.studies.reproduce', "run the paper's studies, write figures and report.md"),
    'damper-test': ('panto_ros.studies.damper_test', 'bench-style characterisation of the damper models'),
    'sweep': ('panto_ros.studies.sweep', 'parameter sweep on all cores or a Dask cluster'),
    'optimize': ('panto_ros.studies.optimize', 'optimise damper parameters for an objective'),
    'launch': ('panto_ros.launcher', 'start the node graph as processes over DDS (sim | hil)'),
    'diagnose': ('panto_ros.analysis.diagnose', 'find what the simulation gets wrong in measured data'),
    'synth': ('panto_ros.analysis.synth', 'generate measured-like data with a hidden effect'),
    'view': ('panto_ros.view.server', 'live view of the topics: Foxglove WebSocket + web page (read-only)'),
    'bag': ('panto_ros.analysis.bagtools', 'check a rosbag2 MCAP bag, or recover one after a crash'),
    'security': ('panto_ros.security', 'DDS Security keystore of the HIL graph (init | enclave | list)'),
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
    p.add_argument('--coupling', default='auto', choices=('auto', 'sampled', 'internal'),
                   help='damper/catenary sampled once per step (as sim_node and a bench: 1 kHz '
                        'zero-order hold) or at every integrator stage; auto (default): internal '
                        'for raising and lowering, sampled otherwise')
    from panto_ros.outdir import add_overwrite_argument
    add_overwrite_argument(p)


def _check_choice(value: Any, valid: Sequence[Any], what: str) -> None:
    if value not in valid:
        raise PantoError(f'unknown {what} {value!r}; valid: {", ".join(str(v) for v in valid)}')


def main_run(args: argparse.Namespace) -> int:
    """``panto run``: simulate, write series.csv and metrics.json, print a summary.

    Every argument is checked first (:func:`panto_ros.runargs.validate_run_args`, shared with
    ``panto launch``); the output folder is created only when the results are written.
    """
    from panto_ros.analysis.metrics import run_metrics
    from panto_ros.outdir import prepare_out_dir
    from panto_ros.runargs import input_paths, validate_run_args
    from panto_ros.sim.integrators import METHODS
    from panto_ros.sim.runner import run
    from panto_ros.sim.scenarios import build

    _check_choice(args.method, list(METHODS), 'integrator')
    ra = validate_run_args(args.scenario, case=args.case, speed_kmh=args.speed,
                           duration=args.duration, damper=args.damper, params_file=args.params,
                           model_file=args.model, out=args.out,
                           overwrite=getattr(args, 'overwrite', False), step=args.step)
    setup = build(ra.scenario, ra.params, speed_kmh=ra.speed_kmh, duration=ra.duration)
    result = run(setup, ra.damper_spec, h=args.step, method=args.method, coupling=args.coupling)
    metrics = run_metrics(result)
    if args.out:
        prepare_out_dir(args.out, overwrite=getattr(args, 'overwrite', False),
                        inputs=input_paths(args.scenario, args.damper, args.params, args.model))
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


CSV_CHUNK_ROWS = 4096
"""Rows formatted per write of :func:`write_series_csv`."""


def write_series_csv(path: str, series: dict[str, Any]) -> None:
    """Write the time series as CSV with a header row (SI units listed in the README).

    The same bytes as ``np.savetxt(fmt='%.12g')``, formatted a chunk of rows per ``%``
    operation (1.3-2.8x faster, median 1.5x, than savetxt in 5 runs on 20 000 x 17 values on
    the shared 2-core VM) and without a copy of the whole table.
    """
    names = list(series)
    cols = [series[n] for n in names]
    n = len(cols[0]) if cols else 0
    row = ','.join(['%.12g'] * len(names)) + '\n'
    import numpy as np
    with open(path, 'w', encoding='utf-8') as fh:
        fh.write(','.join(names) + '\n')
        for i in range(0, n, CSV_CHUNK_ROWS):
            block = np.column_stack([c[i:i + CSV_CHUNK_ROWS] for c in cols])
            fh.write((row * len(block)) % tuple(block.ravel().tolist()))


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
def command_of(argv: Sequence[str]) -> str | None:
    """The sub-command named on a command line (the first word that is not an option), or None."""
    for a in argv:
        if a == '--':
            return None
        if not a.startswith('-'):
            return a
    return None


def build_parser(argv: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The ``panto`` argument parser.

    Without ``argv`` every sub-command's arguments are declared (importing every sub-command
    module).  With ``argv`` only the sub-command it names is: the others are listed with their
    help text from :data:`SUBCOMMANDS` but their modules are not imported, so ``panto --help``
    imports no sub-command module and ``panto run`` none but this one (no scipy.signal,
    scipy.optimize, matplotlib or DDS).
    """
    parser = argparse.ArgumentParser(prog='panto', description='panto_ros: pantograph damper HIL tool')
    parser.add_argument('-v', '--verbose', action='store_true', help='debug logging')
    sub = parser.add_subparsers(dest='command', required=True, metavar='COMMAND',
                                title='commands', description=', '.join(SUBCOMMANDS))
    wanted = None if argv is None else command_of(argv)
    for name, (module, help_text) in SUBCOMMANDS.items():
        sp = sub.add_parser(name, help=help_text, description=help_text)
        if argv is not None and name != wanted:
            continue                    # not chosen: its arguments are never parsed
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
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(argv)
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
    except OSError as err:          # the file system refused (disk full, permission): no traceback
        where = f' {err.filename!r}' if getattr(err, 'filename', None) else ''
        print(f'panto {args.command}: error:{where} {err.strerror or err}', file=sys.stderr)
        return 1


if __name__ == '__main__':  # pragma: no cover
    sys.exit(main())
