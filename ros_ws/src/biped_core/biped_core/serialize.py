"""numpy values as plain Python data, for JSON output and for the YAML library file."""
from __future__ import annotations

import math
from enum import Enum
from typing import Any


def plain(value: Any, nonfinite_as_none: bool = True) -> Any:
    """numpy arrays, scalars and enums -> lists, floats, ints, bools and strings.

    With ``nonfinite_as_none`` (JSON) NaN and infinities become None; without (YAML, which
    writes .nan and .inf) they are kept. Floats keep their full precision."""
    if isinstance(value, dict):
        return {str(k): plain(v, nonfinite_as_none) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v, nonfinite_as_none) for v in value]
    if hasattr(value, "tolist") and not isinstance(value, (str, bytes)):   # numpy
        return plain(value.tolist(), nonfinite_as_none)
    if isinstance(value, Enum):
        return value.value
    if isinstance(value, bool) or value is None or isinstance(value, (str, int)):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) or not nonfinite_as_none else None
    return value
