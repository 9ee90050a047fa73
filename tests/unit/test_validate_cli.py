"""``cvt-sim validate``: standard JSON, stable quantity keys, every specified case accounted for."""
from __future__ import annotations

import json
import math

import pytest

from cvt_sim import validation
from cvt_sim.cli import main
from cvt_sim.validation import v3, v6


def _strict_json(text: str):
    """Parse as standard JSON: the non-standard tokens NaN, Infinity, -Infinity are refused."""
    def refuse(token):
        raise ValueError(f"non-standard JSON token {token}")
    return json.loads(text, parse_constant=refuse)


def test_every_specified_case_is_implemented_or_listed_missing():
    have, missing = set(validation.all_cases()), set(validation.missing_cases())
    assert have | missing == set(validation.SPECIFIED_CASES) and not have & missing
    assert "conservation" in have                       # validation-targets.md requires it


def test_non_finite_numbers_are_standard_json(capsys):
    """V6 run too short for a breakaway: the measured position is NaN -> null, and the case fails (exit 1)."""
    rc = main(["validate", "--case", "V6", "--set", "duration_s=0.05", "--json"])
    out = capsys.readouterr().out
    doc = _strict_json(out)
    assert rc == 1
    case = doc[0]
    assert case["measured"]["breakaway_position_m"] is None
    assert case["error"]["breakaway_position_m"] is None
    assert case["passed"] is False and case["passed_by_quantity"]["breakaway_position_m"] is False


def test_json_safe_maps_infinities_to_strings():
    assert validation.json_safe({"a": [math.inf, -math.inf, math.nan, 1.5, 2, True, None]}) == \
        {"a": ["inf", "-inf", None, 1.5, 2, True, None]}


def test_quantity_keys_do_not_change_with_set(capsys):
    assert main(["validate", "--case", "V3", "--json"]) == 0
    base = _strict_json(capsys.readouterr().out)[0]
    assert main(["validate", "--case", "V3", "--set", "mass_kg=0.031", "--set", "v0_m_per_s=0.3", "--json"]) == 0
    moved = _strict_json(capsys.readouterr().out)[0]
    assert moved["quantities"] == base["quantities"] and set(moved["measured"]) == set(base["measured"])
    assert moved["params"]["mass_kg"] == 0.031 and base["params"]["mass_kg"] == v3.CASE.defaults["mass_kg"]
    assert moved["expected"] != base["expected"]        # the closed forms follow the parameters


def test_default_run_lists_the_missing_cases(monkeypatch, capsys):
    """Without --case every specified case appears: run ones with results, missing ones as not implemented."""
    monkeypatch.setattr(validation, "all_cases", lambda: {"V6": v6.CASE})
    assert main(["validate", "--json"]) == 0
    doc = _strict_json(capsys.readouterr().out)
    assert [c["id"] for c in doc] == ["V6"] + [k for k in validation.SPECIFIED_CASES if k != "V6"]
    assert doc[0]["passed"] is True and doc[0]["status"] == "run"
    for c in doc[1:]:
        assert c["status"] == "not_implemented" and c["passed"] is None
    assert main(["validate"]) == 0
    text = capsys.readouterr().out
    assert "V8" in text and "NOT IMPLEMENTED" in text and "not implemented: V1" in text


def test_asking_for_a_missing_case_is_an_error(monkeypatch, capsys):
    monkeypatch.setattr(validation, "all_cases", lambda: {"V6": v6.CASE})
    assert main(["validate", "--case", "V8"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("cvt-sim: error:") and "not implemented" in err


def test_json_safe_keeps_numpy_types_standard():
    import numpy as np
    out = validation.json_safe({"b": np.True_, "i": np.int64(3), "f": np.float64("nan"), "g": np.float32(0.5)})
    assert out == {"b": True, "i": 3, "f": None, "g": 0.5} and type(out["b"]) is bool and type(out["i"]) is int
    json.dumps(out, allow_nan=False)
