"""One serialization policy: strict JSON (NaN and inf as null), TOML without null (NaN dropped, inf kept)."""

from __future__ import annotations

import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest
import tomli_w

from arcollide._serialize import json_ready, to_json, toml_ready

NESTED = {"a": np.float32(1.5), "b": [np.int64(3), np.nan, np.inf, -np.inf, None], "c": (np.bool_(True), Path("x/y")),
          "d": {"e": np.array([[1.0, np.nan], [2.0, 3.0]]), "f": None}, "g": "text"}


def test_json_is_strict_with_nan_and_inf_as_null():
    text = to_json(NESTED)
    doc = json.loads(text, parse_constant=lambda c: pytest.fail(f"non-JSON constant {c}"))
    assert doc == {"a": 1.5, "b": [3, None, None, None, None], "c": [True, "x/y"],
                   "d": {"e": [[1.0, None], [2.0, 3.0]], "f": None}, "g": "text"}
    assert json_ready(NESTED)["b"][0].__class__ is int


def test_toml_drops_none_and_nan_and_keeps_inf():
    doc = toml_ready(NESTED)
    assert doc["b"] == [3, math.inf, -math.inf]
    assert doc["d"] == {"e": [[1.0], [2.0, 3.0]]}
    back = tomllib.loads(tomli_w.dumps(doc))
    assert back["b"][1] == math.inf and back["c"] == [True, "x/y"]
    assert toml_ready({"x": 1.234567890123456}, digits=4) == {"x": 1.235}


def test_objects_that_are_not_data_raise_unless_dropped():
    with pytest.raises(TypeError, match="not plain data: object"):
        to_json({"a": object()})
    with pytest.raises(TypeError, match="not plain data"):
        toml_ready([object()])
    assert json_ready({"a": object(), "b": [1, object()]}, drop_unknown=True) == {"b": [1]}
