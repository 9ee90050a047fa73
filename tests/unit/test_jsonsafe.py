"""One JSON convention for every document cvt_sim writes (cvt_sim.jsonsafe)."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from cvt_sim import jsonsafe


def _strict_loads(text: str):
    """A parser that refuses the non-standard NaN / Infinity tokens, as JavaScript's JSON.parse does."""
    def refuse(tok):
        raise ValueError(f"non-standard JSON token {tok}")
    return json.loads(text, parse_constant=refuse)


def test_non_finite_numbers_follow_the_convention():
    doc = {"nan": math.nan, "inf": math.inf, "ninf": -math.inf, "x": 1.5, "n": [np.float64("nan"), np.inf]}
    text = jsonsafe.dumps(doc)
    assert _strict_loads(text) == {"nan": None, "inf": "inf", "ninf": "-inf", "x": 1.5, "n": [None, "inf"]}


def test_numpy_values_become_plain_json():
    doc = {"b": np.True_, "i": np.int64(3), "f": np.float32(0.5), "a": np.array([[1.0, np.nan], [2.0, -np.inf]]),
           "t": (1, 2), "s": {3, 1}, "p": Path("a/b"), 7: "key"}
    assert _strict_loads(jsonsafe.dumps(doc)) == {"b": True, "i": 3, "f": 0.5, "a": [[1.0, None], [2.0, "-inf"]],
                                                  "t": [1, 2], "s": [1, 3], "p": "a/b", "7": "key"}


def test_unknown_types_raise_unless_a_default_is_given():
    class Thing:
        def __float__(self):
            return math.inf
    with pytest.raises(TypeError, match="Thing"):
        jsonsafe.dumps({"x": Thing()})
    assert jsonsafe.dumps({"x": Thing()}, default=float) == '{"x": "inf"}'


def test_loads_restores_infinities(tmp_path):
    doc = {"tol": math.inf, "low": -math.inf, "v": [1.0, math.nan], "name": "V3"}
    p = jsonsafe.write(tmp_path / "d.json", doc)
    back = jsonsafe.read(p)
    assert back["tol"] == math.inf and back["low"] == -math.inf and back["v"] == [1.0, None]
    assert back["name"] == "V3"
    assert p.read_text().endswith("\n")


def test_validation_records_use_the_same_convention():
    from cvt_sim import validation
    assert validation.json_safe is jsonsafe.json_safe
