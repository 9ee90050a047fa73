"""Validation cases V1-V8 of ``../shared/validation-targets.md``, shared by the tests and ``cvt-sim validate``."""
from __future__ import annotations

import importlib

from .base import Case, CaseParamError, CaseResult, Check, run_case

CASE_MODULES = ("v1", "v2", "v3", "v4", "v5", "v6", "v7", "v8")


def all_cases() -> dict[str, Case]:
    """Every case by id, in order (imported lazily: V7 pulls in the static models)."""
    out: dict[str, Case] = {}
    for mod in CASE_MODULES:
        case = importlib.import_module(f"{__name__}.{mod}").CASE
        out[case.id] = case
    return out


__all__ = ["Case", "CaseParamError", "CaseResult", "Check", "run_case", "all_cases", "CASE_MODULES"]
