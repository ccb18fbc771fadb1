"""Damper model extensions ("effects") and the model files that carry them.

An extended damper is a base model (:data:`panto_ros.model.damper.DAMPERS`) plus an ordered
list of effects, each with its own parameters.  ``panto diagnose`` writes the winning extension
as a model file (YAML or JSON)::

    kind: panto_ros/damper_model
    base: simplified
    case: 2
    overrides: {C0: 9310.0, F_const: 470.0, bcd_level: 1.0}   # refitted baseline (optional)
    effects:
      - {name: coulomb_friction, F_fric: 48.0, v_eps: 0.002}

and ``panto run --damper FILE``, ``damper_node`` (parameter ``damper_model``) and ``sim_node``
load it through :func:`panto_ros.model.damper.make_damper`, so the extended model is a
first-class model.

Effect contract (:class:`DamperEffect`): ``PARAMS`` names the parameters (SI units) with their
bounds for fitting; ``wrap(base, params)`` returns a :class:`~panto_ros.model.damper.DamperModel`.
"""
from __future__ import annotations

import dataclasses
import json
import os
from typing import Any, Callable, Mapping

from panto_ros.errors import ParameterError, ScenarioError

MODEL_FILE_KIND = 'panto_ros/damper_model'

EFFECTS: dict[str, Any] = {}
"""Registry of damper effects by name (filled by :func:`register_effect`)."""


def register_effect(cls: Any) -> Any:
    """Class decorator: add an effect class to :data:`EFFECTS` under ``cls.name``."""
    EFFECTS[cls.name] = cls
    return cls


def load_model_file(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Read a damper model file (YAML or JSON) and check its kind."""
    import yaml
    path = os.fspath(path)
    try:
        with open(path, encoding='utf-8') as fh:
            spec = json.load(fh) if path.endswith('.json') else yaml.safe_load(fh)
    except OSError as err:
        raise ScenarioError(f'damper model file {path!r}: {err.strerror}') from err
    if not isinstance(spec, Mapping) or spec.get('kind') != MODEL_FILE_KIND:
        raise ScenarioError(f'damper model file {path!r}: expected kind: {MODEL_FILE_KIND}')
    return dict(spec)


def build_extended(spec: Mapping[str, Any], params: Any) -> Any:
    """Build the damper described by a model-file mapping (see the module docstring)."""
    from panto_ros.model.damper import DAMPERS, make_damper
    base_name = spec.get('base', 'simplified')
    if base_name not in DAMPERS:
        raise ScenarioError(f'unknown base damper {base_name!r}; valid: {", ".join(DAMPERS)}')
    case = spec.get('case', params.damper.case)
    overrides = dict(spec.get('overrides') or {})
    if overrides:
        allowed = {'C0', 'F_const', 'bcd_level', 'C_lin'}
        for key in overrides:
            if key not in allowed:
                raise ParameterError(f'overrides.{key}', overrides[key],
                                     f'only {sorted(allowed)} can be overridden')
        c_over = {k: v for k, v in overrides.items() if k != 'C_lin'}
        if c_over:
            params = params.replace(**{f'damper.cases.{case}.{k}': v for k, v in c_over.items()})
        if 'C_lin' in overrides:
            params = params.replace(**{'damper.C_lin': overrides['C_lin']})
    model = make_damper(base_name, params, case=case)
    for eff in spec.get('effects') or []:
        eff = dict(eff)
        name = eff.pop('name', None)
        if name not in EFFECTS:
            raise ScenarioError(f'unknown damper effect {name!r}; valid: {", ".join(sorted(EFFECTS))}')
        model = EFFECTS[name].wrap(model, eff)
    return model
