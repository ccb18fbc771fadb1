"""The one check of a run's arguments, shared by ``panto run`` and ``panto launch``.

Everything a run needs is checked here, before anything starts (no process, no folder, no bag):
the scenario, the parameter file, the damper case, the pantograph model file, the speed, the
duration (> 0: ``0`` and negative values are refused, as ``panto run`` always did), the damper
(a model name, or a model file that exists, is text, is YAML/JSON and builds), the memory the
embedded run would hold, and the output folder (:mod:`panto_ros.outdir`). Each problem is a
:class:`~panto_ros.errors.PantoError` naming the argument and the value (exit code 2).
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Any, Mapping

from panto_ros.errors import PantoError, ScenarioError
from panto_ros.outdir import check_out_dir

__all__ = ['RunArgs', 'validate_run_args', 'check_damper', 'check_memory', 'available_memory',
           'input_paths']

MEMORY_SHARE = 0.8
"""Share of the available memory a run's series may take [-]."""


@dataclass(frozen=True)
class RunArgs:
    """A run's arguments after :func:`validate_run_args`."""

    scenario: Any                 #: :class:`~panto_ros.sim.scenarios.Scenario`
    params: Any                   #: :class:`~panto_ros.model.params.PantographParams` (case selected)
    case: int
    speed_kmh: float              #: resolved (the given one or the scenario's) [km/h]
    duration: float               #: resolved [s]
    damper: str | None            #: model name or model-file path (None: the parameter file's)
    damper_spec: str | Mapping[str, Any] | None   #: what make_damper takes (a file as its mapping)
    out: str | None


def check_damper(damper: str | None, params: Any, option: str = '--damper'
                 ) -> str | Mapping[str, Any] | None:
    """Check a damper argument; return what :func:`~panto_ros.model.damper.make_damper` takes.

    A model name of :data:`~panto_ros.model.damper.DAMPERS`, or a model file written by
    ``panto diagnose`` (YAML or JSON, ``kind: panto_ros/damper_model``); the model is built once
    so that a bad file fails here. A path that does not exist is "no such file" (not "unknown
    damper"); a folder, a binary file or a file that is not YAML is named as such.
    """
    from panto_ros.model.damper import DAMPERS, make_damper
    if damper is None:
        make_damper(None, params)
        return None
    if damper in DAMPERS:
        return damper
    looks_like_path = os.sep in damper or damper.endswith(('.yaml', '.yml', '.json'))
    if not os.path.lexists(damper):
        if looks_like_path:
            raise ScenarioError(f'{option} {damper!r}: no such file')
        raise ScenarioError(f'{option}: unknown damper {damper!r}; valid: {", ".join(DAMPERS)} '
                            'or a model file written by panto diagnose')
    if os.path.isdir(damper):
        raise ScenarioError(f'{option} {damper!r} is a folder; expected a damper model file '
                            '(model.yaml written by panto diagnose)')
    from panto_ros.model.damper_effects import load_model_file    # only for a model file
    spec = load_model_file(damper)
    try:
        make_damper(spec, params)
    except PantoError as err:
        raise ScenarioError(f'{option} {damper!r}: {err}') from None
    return spec


def input_paths(scenario: str | None = None, damper: str | None = None,
                params_file: str | None = None, model_file: str | None = None) -> list[str]:
    """The files a run reads (the ones that are paths, not names): ``--overwrite`` keeps them."""
    from panto_ros.model.damper import DAMPERS
    paths = [params_file, model_file]
    if scenario and (os.sep in scenario or scenario.endswith('.yaml')):
        paths.append(scenario)
    if damper and damper not in DAMPERS:
        paths.append(damper)
    return [p for p in paths if p]


def available_memory() -> int | None:
    """Memory available to a new allocation [B] (Linux ``MemAvailable``), None if unknown."""
    try:
        with open('/proc/meminfo', encoding='ascii') as fh:
            for line in fh:
                if line.startswith('MemAvailable:'):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def _size(n: float) -> str:
    for unit in ('B', 'kB', 'MB', 'GB', 'TB', 'PB'):
        if abs(n) < 1000 or unit == 'PB':
            return f'{n:.3g} {unit}'
        n /= 1000.0
    return f'{n:.3g} PB'   # pragma: no cover


def check_memory(duration: float, h: float, available: int | None = None) -> int:
    """Refuse an embedded run whose series would not fit in memory; return its estimate [B].

    The estimate is :data:`~panto_ros.sim.runner.SERIES_BYTES_PER_STEP` times the steps; the
    limit is :data:`MEMORY_SHARE` of :func:`available_memory` (not checked when unknown).
    """
    from panto_ros.sim.runner import SERIES_BYTES_PER_STEP, series_bytes
    need = series_bytes(duration, h)
    avail = available_memory() if available is None else available
    if avail is not None and need > MEMORY_SHARE * avail:
        fit = MEMORY_SHARE * avail / SERIES_BYTES_PER_STEP * h
        raise PantoError(f'--duration {duration:g} s at a {h:g} s step is {duration / h:.3g} steps: '
                         f'the series needs about {_size(need)} of memory, {_size(avail)} are '
                         f'available; at most about {fit:.3g} s fit in one run')
    return need


def validate_run_args(scenario: str, *, case: int | None = None, speed_kmh: float | None = None,
                      duration: float | None = None, damper: str | None = None,
                      params_file: str | None = None, model_file: str | None = None,
                      out: str | None = None, overwrite: bool = False,
                      step: float | None = None) -> RunArgs:
    """Check every argument of a run; return them resolved.

    Parameters
    ----------
    scenario : str
        Scenario name or file.
    case : int, optional
        Damper case (default: the parameter file's).
    speed_kmh : float, optional
        Train speed [km/h] (default: the scenario's).
    duration : float, optional
        Simulated time [s] (default: the scenario's); must be > 0.
    damper : str, optional
        Damper model name or model file.
    params_file, model_file : str, optional
        Parameter file; pantograph model file of ``panto diagnose --level pantograph``.
    out : str, optional
        Output folder (checked, not created).
    overwrite : bool
        ``--overwrite``.
    step : float, optional
        Integration step [s] of an embedded run: its memory is checked (the node graph
        streams into a bag and does not hold the series).

    Raises
    ------
    PantoError
        Naming the argument and the value of the first problem.
    """
    from panto_ros.model.params import load_params
    from panto_ros.sim.scenarios import load_scenario, speed_and_duration
    sc = load_scenario(scenario)
    params = load_params(params_file)
    if case is not None:
        if isinstance(case, bool) or not isinstance(case, int) or case not in params.damper.cases:
            raise ScenarioError(f'--case: unknown damper case {case!r}; valid: '
                                f'{", ".join(str(c) for c in sorted(params.damper.cases))}')
        params = load_params(params_file, case=case)
    if model_file:
        from panto_ros.analysis.diagnose_pantograph import load_pantograph_model
        params = load_pantograph_model(model_file, params)
    if duration is not None and not (math.isfinite(duration) and duration > 0):
        raise ScenarioError(f'--duration {duration!r} s: must be > 0')
    v_kmh, T = speed_and_duration(sc, speed_kmh, duration)
    if step is not None:
        if not (math.isfinite(step) and 0 < step <= 0.1):
            raise ScenarioError(f'--step {step!r} s: must be within (0, 0.1]')
        check_memory(T, step)
    spec = check_damper(damper, params)
    if out is not None:
        check_out_dir(out, overwrite=overwrite,
                      inputs=input_paths(scenario, damper, params_file, model_file))
    return RunArgs(sc, params, params.damper.case, v_kmh, T, damper, spec, out)
