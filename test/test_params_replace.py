"""PantographParams.replace validates only the groups a change touches (issue 16: a sweep
builds one parameter set per case); its result is the one of the full validation."""
from __future__ import annotations

import dataclasses
import math

import pytest

from panto_ros.errors import ParameterError
from panto_ros.model.params import _set_dotted, from_raw, load_params, to_raw

CHANGES = [{'damper.cases.2.C0': 9500.0, 'damper.cases.2.F_const': 480.0},
           {'damper.case': 3}, {'head.k_h': 9000.0}, {'base_stop.k_stop': 2e5, 'actuator.F_u': 90.0},
           {'geometry.l1': 'x1.0005'}, {'mounting.gamma': 'x1.01'}]


def _close(a, b, path=''):
    """Equal, floats within 1e-14 relative (the full path's degree/radian round trip)."""
    if dataclasses.is_dataclass(a):
        assert type(a) is type(b), path
        for f in dataclasses.fields(a):
            if f.compare:
                _close(getattr(a, f.name), getattr(b, f.name), f'{path}.{f.name}')
    elif isinstance(a, dict):
        assert a.keys() == b.keys(), path
        for k in a:
            _close(a[k], b[k], f'{path}.{k}')
    elif isinstance(a, float):
        assert math.isclose(a, b, rel_tol=1e-14, abs_tol=0.0), (path, a, b)
    else:
        assert a == b, path


def _get(p, key):
    group, name = key.split('.')
    v = getattr(getattr(p, group), name)
    return math.degrees(v) if (group, name) in (('mounting', 'gamma'),) else v


@pytest.mark.parametrize('changes', CHANGES)
def test_replace_equals_the_full_validation(changes):
    p = load_params()
    changes = {k: (float(v[1:]) * _get(p, k) if isinstance(v, str) else v) for k, v in changes.items()}
    fast = p.replace(**changes)
    raw = to_raw(p)
    for k, v in changes.items():                      # the reference: set, then validate all
        _set_dotted(raw, k, v)
    full = from_raw(raw)
    _close(fast, full)
    assert fast == full                               # to the bit (the angles' round trip too)
    assert fast.sources == full.sources


def test_replace_still_refuses_a_bad_value():
    p = load_params()
    with pytest.raises(ParameterError, match='head.k_h'):
        p.replace(**{'head.k_h': -1.0})
    with pytest.raises(ParameterError, match='C0'):
        p.replace(**{'damper.cases.2.C0': -5.0})
    with pytest.raises(ParameterError, match='geometry'):
        p.replace(**{'geometry.l1': 0.01})            # the four-bar cannot close
