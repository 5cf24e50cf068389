"""JSON as this project writes it: numpy values as plain numbers, NaN and infinity as null."""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np


def json_safe(value: Any) -> Any:
    """The value with numpy arrays and scalars made plain, and non-finite floats as None."""
    if isinstance(value, np.ndarray):
        return json_safe(value.tolist())
    if isinstance(value, np.generic):
        return json_safe(value.item())
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    return value


def dumps(doc: Any, indent: int | None = 2) -> str:
    return json.dumps(json_safe(doc), indent=indent, allow_nan=False)
