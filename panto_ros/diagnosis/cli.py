"""``panto diagnose``: what the simulation gets wrong in measured data, why, and a better model.

``panto diagnose DATA --level damper|pantograph --out DIR [--base simplified] [--case N]``

Damper level: :func:`panto_ros.diagnosis.damper.diagnose_damper`; pantograph level:
:func:`panto_ros.diagnosis.pantograph.diagnose_pantograph` (imported lazily).  A tqdm
progress bar on stderr shows the step and the candidate being fitted (``--no-progress``: none),
as ``panto reproduce`` and ``panto sweep`` do.
"""
from __future__ import annotations

import argparse
import os
from typing import Any, Callable

from panto_ros.diagnosis.signals import SG_WINDOW_S
from panto_ros.errors import ScenarioError


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Arguments of ``panto diagnose``."""
    p.add_argument('data', help='damper: CSV (t, x, force[, xdot, temperature]) or rosbag2 folder; '
                                'pantograph: runs.yaml index, its folder, a CSV or a bag')
    p.add_argument('--level', choices=('damper', 'pantograph'), default='damper')
    p.add_argument('--out', required=True, help='output folder (diagnosis.json, report.md, '
                                                'model.yaml, PNGs)')
    p.add_argument('--base', default='simplified', help='damper baseline: simplified | full | linear')
    p.add_argument('--case', type=int, default=None, help='damper case 1|2|3 (default: parameter file)')
    p.add_argument('--params', default=None, help='parameter file (default: config/pantograph.yaml)')
    p.add_argument('--sg-window', type=float, default=SG_WINDOW_S,
                   help=f'Savitzky-Golay window for xdot and Fdot [s] (default {SG_WINDOW_S})')
    p.add_argument('--series-output-error', action=argparse.BooleanOptionalAction,
                   default=None,
                   help='damper: predict series_compliance by output error (the rod simulated '
                        'behind its spring; the default) or, with --no-series-output-error, by '
                        'equation error (the law at x - c_s F; README "Fifth round"); also '
                        'PANTO_DIAGNOSE_SERIES_OE=1 / 0')
    p.add_argument('--no-figures', action='store_true', help='skip the PNGs')
    p.add_argument('--no-progress', action='store_true', help='no progress bar')
    p.add_argument('--allow-partial', action='store_true',
                   help='diagnose what can be read from a truncated bag instead of refusing it')
    p.add_argument('--scenario', default=None,
                   help='pantograph: scenario of a single CSV or bag (raising | operating | lowering)')
    p.add_argument('--speed', type=float, default=None, help='pantograph: speed of a single run [km/h]')
    p.add_argument('--seed', type=int, default=0, help='pantograph: seed of the held-out choice')
    from panto_ros.outdir import add_overwrite_argument
    add_overwrite_argument(p)


def progress_bar(enabled: bool, desc: str) -> tuple[Callable[[str], None], Callable[[], None]]:
    """(tick(text), close()) of a tqdm bar counting steps (no-ops without tqdm or when off)."""
    bar: Any = None
    if enabled:
        try:
            from tqdm import tqdm
            bar = tqdm(desc=desc, unit='step', smoothing=0.1)
        except ImportError:  # tqdm is optional: no bar without it
            bar = None
    if bar is None:
        return (lambda s: None), (lambda: None)

    def tick(text: str) -> None:
        bar.set_postfix_str(text, refresh=False)
        bar.update(1)
    return tick, bar.close


def main(args: argparse.Namespace) -> int:
    """``panto diagnose``: write the diagnosis and print its headline."""
    from panto_ros.analysis import recording
    from panto_ros.model.params import load_params
    from panto_ros.outdir import check_out_dir, prepare_out_dir
    inputs = (args.data, args.params)
    check_out_dir(args.out, overwrite=args.overwrite, inputs=inputs)
    tick, close = progress_bar(not getattr(args, 'no_progress', False), f'diagnose {args.level}')
    try:
        if args.level == 'pantograph':
            try:
                from panto_ros.diagnosis.pantograph import diagnose_pantograph
            except ImportError as err:
                raise ScenarioError(f'pantograph level not available ({err})') from None
            tick('read runs')
            runs = recording.read_pantograph_runs(args.data, scenario=args.scenario,
                                                  speed_kmh=args.speed, allow_partial=args.allow_partial)
            tick('diagnose')
            prepare_out_dir(args.out, overwrite=args.overwrite, inputs=inputs)
            d = diagnose_pantograph(runs, args.out, seed=args.seed,
                                    params=load_params(args.params, case=args.case),
                                    figures=not args.no_figures)
            tick('done')
        else:
            from panto_ros.diagnosis.damper import diagnose_damper
            if getattr(args, 'series_output_error', None) is not None:
                from panto_ros.diagnosis import candidates
                candidates.SERIES_OUTPUT_ERROR = bool(args.series_output_error)  # this process's one diagnosis
            data = args.data
            if os.path.isdir(data) and os.path.exists(os.path.join(data, 'damper.csv')):
                data = os.path.join(data, 'damper.csv')   # the folder `panto synth --out DIR` wrote
            tick('read record')
            rec = recording.read_damper_recording(data, allow_partial=args.allow_partial)
            params = load_params(args.params)
            prepare_out_dir(args.out, overwrite=args.overwrite, inputs=inputs)
            d = diagnose_damper(rec, args.out, base=args.base, case=args.case, params=params,
                                sg_window_s=args.sg_window, figures=not args.no_figures,
                                progress=tick)
    finally:
        close()
    ps = ', '.join(f'{k} = {v:.4g}' for k, v in (d.get('params') or {}).items())
    print(f"cause: {d['cause']}" + (f' ({ps})' if ps else ''))
    if len(d.get('causes') or []) > 1:
        print(f"causes: {', '.join(d['causes'])}")
    b = d.get('baseline_refit') or {}
    if b.get('verdict'):
        print(f"baseline: {b['verdict']}")
    for a in d.get('ambiguous') or []:
        print(f"ambiguous: {a['pair'][0]} / {a['pair'][1]} -- separate with {a['separating_excitation']}")
    print(f"held-out NRMSE {d['nrmse_before']:.4f} -> {d['nrmse_after']:.4f} "
          f"(gain {100 * d['gain']:.1f} %)")
    print(f"wrote {os.path.join(args.out, 'diagnosis.json')}, report.md, model.yaml")
    return 0
