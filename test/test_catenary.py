"""Catenary stiffness (Eq. 23)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from panto_ros.errors import ParameterError
from panto_ros.model.catenary import Catenary
from panto_ros.model.params import load_params


@pytest.fixture(scope='module')
def cat():
    return Catenary(load_params().catenary, v=200 / 3.6)


def test_fast_form_equals_eq23_as_printed(cat):
    k = cat.k_c_function()
    for x in np.linspace(0.0, 400.0, 4001):
        assert cat.k_at(x) == pytest.approx(cat.k_eq23(x), rel=1e-13)
        assert k(x / cat.v) == cat.k_c(x / cat.v)


def test_support_and_midspan_values(cat):
    p = cat.p
    assert cat.k_at(0.0) == pytest.approx(p.k0 * (1 + p.a1 + p.a2 + p.a3 + p.a4 + p.a5))
    # periodic in the span (L_d divides L_c here)
    assert cat.k_at(3 * p.L_c) == pytest.approx(cat.k_at(0.0), rel=1e-6)   # L_d = L_c/6 to 4 decimals
    assert cat.k_c(p.L_c / cat.v) == pytest.approx(cat.k_at(p.L_c))


def test_span_and_dropper_frequencies(cat):
    f = cat.span_frequencies()
    assert f['span'] == pytest.approx(200 / 3.6 / 65.0)
    assert f['dropper'] == pytest.approx(6 * f['span'], rel=1e-4)


def test_negative_or_nan_speed_is_refused():
    p = load_params().catenary
    for v in (-1.0, math.nan):
        with pytest.raises(ParameterError, match='speed'):
            Catenary(p, v=v)
