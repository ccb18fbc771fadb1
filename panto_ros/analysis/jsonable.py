"""Plain-JSON form of analysis results (numpy scalars and arrays, nested dicts and lists)."""
from __future__ import annotations

import math
from typing import Any, Mapping

import numpy as np


def jsonable(obj: Any, nonfinite_as_null: bool = False) -> Any:
    """Convert ``obj`` for :func:`json.dump`: numpy scalars to Python numbers, arrays to lists,
    mapping keys to str; with ``nonfinite_as_null`` NaN/inf become ``null`` (strict JSON, for
    files other tools read), else they are kept (``allow_nan``)."""
    if isinstance(obj, Mapping):
        return {str(k): jsonable(v, nonfinite_as_null) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v, nonfinite_as_null) for v in obj]
    if isinstance(obj, np.ndarray):
        return jsonable(obj.tolist(), nonfinite_as_null)
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, (np.floating, float)):
        f = float(obj)
        return None if nonfinite_as_null and not math.isfinite(f) else f
    return obj
