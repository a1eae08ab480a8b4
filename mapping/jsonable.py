"""``json_safe``: numpy values, paths and non-finite floats to JSON types, the one converter every
JSON document of the project goes through (``path.json``, reports, the service's bodies and
problem details). It lives in the lowest layer so that mapping, planner, flight, service and the
CLI all import it from one place."""
from __future__ import annotations

import math
from pathlib import PurePath
from typing import Any

import numpy as np


def json_safe(o: Any) -> Any:  # a JSON value of the input's own shape
    """numpy scalars/arrays -> JSON types, paths -> str, non-finite floats -> None (JSON has no
    NaN): the one converter every JSON document of the project goes through."""
    if isinstance(o, dict):
        return {str(k): json_safe(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [json_safe(v) for v in o]
    if isinstance(o, np.ndarray):
        return json_safe(o.tolist())
    if isinstance(o, (bool, np.bool_)):
        return bool(o)
    if isinstance(o, (int, np.integer)):
        return int(o)
    if isinstance(o, (float, np.floating)):
        return float(o) if math.isfinite(o) else None
    if isinstance(o, PurePath):
        return str(o)
    return o
