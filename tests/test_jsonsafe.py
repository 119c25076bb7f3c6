import json
import math

import numpy as np

from mfgait.jsonsafe import to_jsonable


def test_numpy_values_become_plain_python():
    obj = {1: np.arange(3), "b": (np.float64(0.5), np.int32(2), np.bool_(True)), "c": [np.array([[1.0]])]}
    out = to_jsonable(obj)
    assert out == {"1": [0, 1, 2], "b": [0.5, 2, True], "c": [[[1.0]]]}
    assert type(out["b"][1]) is int and type(out["b"][2]) is bool and type(out["b"][0]) is float
    json.dumps(out)  # serializable


def test_nonfinite_kept_for_storage_or_nulled_for_strict_json():
    obj = {"x": [np.nan, np.inf, 1.0]}
    kept = to_jsonable(obj)["x"]
    assert math.isnan(kept[0]) and kept[1] == math.inf and kept[2] == 1.0
    assert to_jsonable(obj, nonfinite_to_none=True) == {"x": [None, None, 1.0]}
    json.dumps(to_jsonable(obj, nonfinite_to_none=True), allow_nan=False)
