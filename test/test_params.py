"""Parameter files are validated: every refusal names the key and the value."""
from __future__ import annotations

import math

import pytest
import yaml

from panto_ros.errors import ParameterError
from panto_ros.model.params import find_config, from_raw, load_params


@pytest.fixture()
def raw():
    with open(find_config('pantograph.yaml'), encoding='utf-8') as fh:
        return yaml.safe_load(fh)


def test_packaged_parameters_load_with_a_source_for_every_value():
    p = load_params()
    assert p.sources, 'no sources recorded'
    for key, src in p.sources.items():
        assert src.strip(), key
    assert p.damper.cases[1].C0 == 15570.0 and p.damper.cases[3].F_const == 31.0
    assert math.isclose(p.geometry.beta, math.radians(138.27))


def test_missing_key_is_refused_by_name(raw):
    del raw['head']['k_h']
    with pytest.raises(ParameterError, match=r'head\.k_h'):
        from_raw(raw)


def test_unknown_key_is_refused_by_name(raw):
    raw['masses']['m5'] = {'value': 1.0, 'source': 'x'}
    with pytest.raises(ParameterError, match=r'masses\.m5.*unknown'):
        from_raw(raw)


def test_nan_is_refused_by_name(raw):
    raw['catenary']['k0']['value'] = float('nan')
    with pytest.raises(ParameterError, match=r'catenary\.k0.*finite'):
        from_raw(raw)


def test_negative_mass_is_refused_with_its_value(raw):
    raw['masses']['m3']['value'] = -12.0
    with pytest.raises(ParameterError, match=r'masses\.m3 = -12\.0'):
        from_raw(raw)


def test_value_without_source_is_refused(raw):
    raw['head']['c_h'] = {'value': 10.0}
    with pytest.raises(ParameterError, match=r'head\.c_h.*source'):
        from_raw(raw)


def test_geometry_that_cannot_close_is_refused(raw):
    raw['geometry']['l1']['value'] = 0.9  # pull rod far too short to reach the lever
    with pytest.raises(ParameterError, match=r'four-bar does not close'):
        from_raw(raw)


def test_unknown_case_is_refused(raw):
    raw['damper']['case']['value'] = 4
    with pytest.raises(ParameterError, match=r'damper\.case'):
        from_raw(raw)


def test_overrides_are_validated_like_the_file():
    p = load_params(overrides={'damper.cases.2.C0': 9000.0})
    assert p.damper.cases[2].C0 == 9000.0
    with pytest.raises(ParameterError, match=r'damper\.cases\.2\.C0'):
        load_params(overrides={'damper.cases.2.C0': -1.0})
    with pytest.raises(ParameterError, match='unknown key'):
        load_params(overrides={'damper.cases.2.nope': 1.0})


def test_replace_returns_validated_copy():
    p = load_params()
    q = p.replace(**{'actuator.tau': 0.7})
    assert q.actuator.tau == 0.7 and p.actuator.tau == 0.0
    with pytest.raises(ParameterError):
        p.replace(**{'head.m_h': 0.0})
