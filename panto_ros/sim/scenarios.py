"""Scenarios of the paper (raising, operating, lowering, pulses) from ``config/scenarios``.

A scenario fixes the speed, duration, initial state, actuator command, disturbances and which
metrics apply.  :func:`build` turns one into a ready :class:`Setup` (model, catenary, initial
state) for any host of the coupled stepper.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

from panto_ros.errors import ScenarioError
from panto_ros.model.catenary import Catenary, kmh_to_ms
from panto_ros.model.pantograph import ActuatorCommand, Pantograph
from panto_ros.model.params import PantographParams, find_config, safe_load_yaml

SCENARIO_KEYS = {'name', 'description', 'speed_kmh', 'duration', 'initial', 'actuator',
                 'wire_collector_height', 'metrics', 'pulse', 'start_span', 'window_spans'}
INITIAL = ('on_stop', 'in_contact')
METRIC_SETS = ('raising', 'operating', 'lowering', 'pulse')


@dataclass(frozen=True)
class Scenario:
    """A validated scenario file."""

    name: str
    description: str
    speed_kmh: float
    duration: float
    initial: str
    actuator: Mapping[str, float]
    wire_collector_height: float
    metrics: str
    pulse: Mapping[str, Any] | None = None
    start_span: int = 1
    window_spans: tuple[int, int] | None = None
    raw: Mapping[str, Any] = field(default_factory=dict, compare=False, repr=False)


def scenario_dir() -> str:
    """Folder of the packaged scenario files."""
    return os.path.dirname(find_config(os.path.join('scenarios', 'operating.yaml')))


def available() -> list[str]:
    """Names of the packaged scenarios."""
    return sorted(f[:-5] for f in os.listdir(scenario_dir()) if f.endswith('.yaml'))


def load_scenario(name_or_path: str) -> Scenario:
    """Load a scenario by packaged name or file path.

    Raises
    ------
    ScenarioError
        Unknown name (the message lists the valid ones) or malformed file.
    """
    import yaml
    if os.path.sep in name_or_path or name_or_path.endswith('.yaml'):
        path = name_or_path
    else:
        names = available()
        if name_or_path not in names:
            raise ScenarioError(f'unknown scenario {name_or_path!r}; valid scenarios: {", ".join(names)}')
        path = os.path.join(scenario_dir(), name_or_path + '.yaml')
    try:
        with open(path, encoding='utf-8') as fh:
            raw = safe_load_yaml(fh)
    except OSError as err:
        raise ScenarioError(f'scenario file {path!r}: {err.strerror}') from err
    except UnicodeDecodeError:
        raise ScenarioError(f'scenario file {path!r}: not a text file') from None
    except yaml.YAMLError as err:
        raise ScenarioError(f'scenario file {path!r}: not valid YAML: {str(err).splitlines()[0]}') from None
    if not isinstance(raw, Mapping):
        raise ScenarioError(f'scenario file {path!r}: expected a mapping')
    unknown = set(raw) - SCENARIO_KEYS
    if unknown:
        raise ScenarioError(f'scenario {path!r}: unknown key(s) {sorted(unknown)}')
    for key in ('name', 'speed_kmh', 'duration', 'initial', 'actuator', 'wire_collector_height', 'metrics'):
        if key not in raw:
            raise ScenarioError(f'scenario {path!r}: missing key {key!r}')
    if raw['initial'] not in INITIAL:
        raise ScenarioError(f'scenario {path!r}: initial = {raw["initial"]!r}; valid: {", ".join(INITIAL)}')
    if raw['metrics'] not in METRIC_SETS:
        raise ScenarioError(f'scenario {path!r}: metrics = {raw["metrics"]!r}; valid: {", ".join(METRIC_SETS)}')
    for key in ('speed_kmh', 'duration', 'wire_collector_height'):
        v = raw[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
            raise ScenarioError(f'scenario {path!r}: {key} = {v!r} must be a finite number >= 0')
    ws = raw.get('window_spans')
    return Scenario(name=raw['name'], description=raw.get('description', ''),
                    speed_kmh=float(raw['speed_kmh']), duration=float(raw['duration']),
                    initial=raw['initial'], actuator=dict(raw['actuator']),
                    wire_collector_height=float(raw['wire_collector_height']),
                    metrics=raw['metrics'], pulse=raw.get('pulse'),
                    start_span=int(raw.get('start_span', 1)),
                    window_spans=tuple(ws) if ws else None, raw=raw)


@dataclass
class Setup:
    """Everything a host needs to run a scenario with the coupled stepper."""

    scenario: Scenario
    params: PantographParams
    model: Pantograph
    catenary: Catenary
    y0: tuple
    duration: float
    speed: float                      # [m/s]
    window: tuple[float, float]       # metrics window [s]
    temperature_c: float = 20.0


def _pulse(p: Mapping[str, Any]) -> Callable[[float], float]:
    amp, t0, width = float(p['amplitude']), float(p['t_start']), float(p['width'])

    def f(t: float) -> float:
        return amp if t0 <= t < t0 + width else 0.0
    return f


SPEED_RANGE_KMH = (0.0, 500.0)
"""Train speeds a run accepts [km/h]."""


def speed_and_duration(sc: Scenario, speed_kmh: float | None = None,
                       duration: float | None = None) -> tuple[float, float]:
    """The run's speed [km/h] and duration [s]: the given ones (checked) or the scenario's.

    Raises
    ------
    ScenarioError
        A speed outside :data:`SPEED_RANGE_KMH` or not finite; a duration that is not > 0.
    """
    v_kmh = sc.speed_kmh if speed_kmh is None else float(speed_kmh)
    lo, hi = SPEED_RANGE_KMH
    if not math.isfinite(v_kmh) or v_kmh < lo or v_kmh > hi:
        raise ScenarioError(f'speed {v_kmh!r} km/h outside {lo:g}..{hi:g}')
    T = sc.duration if duration is None else float(duration)
    if not math.isfinite(T) or T <= 0:
        raise ScenarioError(f'duration {T!r} s must be > 0')
    return v_kmh, T


def build(scenario: Scenario | str, params: PantographParams, *, speed_kmh: float | None = None,
          duration: float | None = None, table: Any = True) -> Setup:
    """Model, catenary and initial state for a scenario.

    The wire height y_c is chosen so that the collector rests at ``wire_collector_height`` with
    F_c = F_u where the run starts (static equilibrium, so operation starts without a jump).
    """
    sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
    v_kmh, T = speed_and_duration(sc, speed_kmh, duration)
    v = kmh_to_ms(v_kmh)
    x0 = (sc.start_span - 1) * params.catenary.L_c
    cat = Catenary(params.catenary, v=v, x0=x0)
    k_start = cat.k_c(0.0)
    y_c = sc.wire_collector_height - params.actuator.F_u / k_start
    a = sc.actuator
    command = ActuatorCommand(float(a.get('level0', 1.0)), float(a.get('level1', 1.0)),
                              float(a.get('t_switch', 0.0)))
    F_ext = dy_c = None
    if sc.pulse:
        if sc.pulse.get('kind') == 'force':
            F_ext = _pulse(sc.pulse)
        elif sc.pulse.get('kind') == 'displacement':
            dy_c = _pulse(sc.pulse)
        else:
            raise ScenarioError(f'pulse kind {sc.pulse.get("kind")!r}; valid: force, displacement')
    model = Pantograph(params, y_c=y_c, speed=v, command=command, F_ext=F_ext, dy_c=dy_c, table=table)
    if sc.initial == 'in_contact':
        y0 = model.equilibrium_in_contact(sc.wire_collector_height)
    else:
        y0 = model.equilibrium_on_stop()
    window = (0.0, T)
    if sc.window_spans and v > 0:
        w0 = (sc.window_spans[0] - sc.start_span) * params.catenary.L_c / v
        w1 = (sc.window_spans[1] - sc.start_span + 1) * params.catenary.L_c / v
        if w1 <= T:
            window = (max(0.0, w0), w1)
    return Setup(sc, params, model, cat, y0, T, v, window)
