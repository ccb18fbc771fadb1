"""Plain-JSON form of analysis results: what json.dump then writes, read back with json.loads."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from panto_ros.analysis.jsonable import jsonable


def test_numpy_values_nested_in_dicts_and_lists_become_plain_json() -> None:
    obj = {1: [np.float64(0.5), np.int64(3)], 'a': (np.bool_(True), np.arange(3))}
    back = json.loads(json.dumps(jsonable(obj)))
    assert back == {'1': [0.5, 3], 'a': [True, [0, 1, 2]]}


@pytest.mark.parametrize('value', [math.nan, np.float64(np.inf), np.array([np.nan])])
def test_non_finite_values_are_kept_or_become_null_on_request(value) -> None:
    kept = json.loads(json.dumps(jsonable({'v': value})))['v']
    strict = json.dumps(jsonable({'v': value}, nonfinite_as_null=True), allow_nan=False)
    assert not math.isfinite(kept[0] if isinstance(kept, list) else kept)
    assert json.loads(strict)['v'] in (None, [None])
