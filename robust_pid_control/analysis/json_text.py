"""Strict JSON for every ``--json`` and report.json: a value that is not a finite number (a metric
of an empty window, a ratio to zero) is ``null``, because NaN and Infinity are not JSON and a
reader such as ``jq`` or JavaScript's ``JSON.parse`` rejects them."""

import json
import math

import numpy as np


def json_ready(value):
    """``value`` with numpy scalars and arrays made Python values and non-finite floats None."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    elif isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {key: json_ready(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [json_ready(item) for item in value]
    return value


def json_text(value, indent=2):
    """``value`` as strict JSON (``allow_nan=False`` proves nothing non-finite is left)."""
    return json.dumps(json_ready(value), indent=indent, allow_nan=False)
