"""Turn numpy-laden results into plain Python for JSON (study storage, report and evaluation files)."""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np


def to_jsonable(obj: Any, *, nonfinite_to_none: bool = False) -> Any:
    """Plain Python (dicts with str keys, lists, bool, int, float) for ``obj``.

    numpy arrays become lists and numpy scalars Python scalars. With ``nonfinite_to_none`` NaN and
    infinities become ``None`` (strict JSON for files a browser or another tool reads); otherwise they
    stay floats (the study's storage writes them as JSON's NaN/Infinity tokens).
    """
    if isinstance(obj, Mapping):
        return {str(k): to_jsonable(v, nonfinite_to_none=nonfinite_to_none) for k, v in obj.items()}
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist(), nonfinite_to_none=nonfinite_to_none)
    if isinstance(obj, list | tuple):
        return [to_jsonable(v, nonfinite_to_none=nonfinite_to_none) for v in obj]
    if isinstance(obj, np.bool_ | bool):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, float | np.floating):
        f = float(obj)
        return None if nonfinite_to_none and not math.isfinite(f) else f
    return obj
