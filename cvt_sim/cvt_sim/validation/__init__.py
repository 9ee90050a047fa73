"""Validation cases V1-V8 and conservation of the validation targets (docs: Validation), shared by the tests and ``cvt-sim validate``.

``SPECIFIED_CASES`` lists every case the targets document asks for; ``CASE_MODULES`` the ones
implemented here.  A specified case without a module is reported as not implemented (never
silently left out of "all cases").
"""
from __future__ import annotations

import importlib

from .base import Case, CaseParamError, CaseResult, Check, json_safe, not_implemented_json, run_case

CASE_MODULES = ("v1", "v2", "v3", "v4", "v5", "v6", "v7", "v8", "conservation")
# every case of validation-targets.md, in its order, with its title
SPECIFIED_CASES = {
    "V1": "Element natural period", "V2": "Span first mode", "V3": "Central Hertz impact",
    "V4": "Eccentric frictionless impact", "V5": "Slide to a stop", "V6": "Slip-stick oscillator",
    "V7": "Discrete static model", "V8": "Dynamic involute vs pinned (thesis Figs. 30-34)",
    "conservation": "Energy conservation of the undamped, frictionless chain",
}


def all_cases() -> dict[str, Case]:
    """Every case by id, in order (imported lazily: V7 pulls in the static models)."""
    out: dict[str, Case] = {}
    for mod in CASE_MODULES:
        case = importlib.import_module(f"{__name__}.{mod}").CASE
        out[case.id] = case
    return out


def missing_cases() -> dict[str, str]:
    """Specified cases (id -> title) that have no implementation yet."""
    have = set(all_cases())
    return {cid: title for cid, title in SPECIFIED_CASES.items() if cid not in have}


__all__ = ["Case", "CaseParamError", "CaseResult", "Check", "run_case", "all_cases", "missing_cases", "json_safe",
           "not_implemented_json", "CASE_MODULES", "SPECIFIED_CASES"]
