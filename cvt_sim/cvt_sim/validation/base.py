"""Common result type and registry of the validation cases (``../shared/validation-targets.md``).

A case is a module-level :class:`Case`: a dictionary of default set-up
parameters in SI units (the names accepted by ``cvt-sim validate --set``) and a
function ``run(params) -> list[Check]`` that builds the case from the project's
own kernels, runs it and compares with the closed form recomputed from
``params``.  Tests and the CLI share these objects.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Callable

from ..jsonsafe import json_safe


@dataclass(frozen=True)
class Check:
    """One checked quantity of a case."""

    quantity: str
    measured: float
    expected: float
    tolerance: float
    relative: bool = True          # relative error |m - e| / |e|, else absolute |m - e|
    note: str = ""

    @property
    def error(self) -> float:
        d = abs(self.measured - self.expected)
        if not self.relative:
            return d
        return d / abs(self.expected) if self.expected != 0 else math.inf if d else 0.0

    @property
    def passed(self) -> bool:
        return bool(math.isfinite(self.measured) and self.error <= self.tolerance)


@dataclass(frozen=True)
class Case:
    id: str
    title: str
    defaults: dict[str, float]
    run: Callable[[dict[str, float]], list[Check]]
    description: str = ""


@dataclass
class CaseResult:
    id: str
    title: str
    params: dict[str, Any]
    checks: list[Check] = field(default_factory=list)

    @property
    def passed(self) -> bool:
        return bool(self.checks) and all(c.passed for c in self.checks)

    def to_json(self) -> dict[str, Any]:
        """The ``cvt-sim validate --json`` record of this case (validation-targets.md, last section).

        Ready for standard JSON by :mod:`cvt_sim.jsonsafe`'s convention: a non-finite number is
        ``null`` (NaN) or the string ``"inf"`` / ``"-inf"``, never the non-standard tokens.
        Quantity keys are fixed names; the set-up parameters are in ``params``.
        """
        q = [c.quantity for c in self.checks]
        return json_safe({
            "id": self.id,
            "title": self.title,
            "status": "run",
            "params": self.params,
            "measured": {c.quantity: c.measured for c in self.checks},
            "expected": {c.quantity: c.expected for c in self.checks},
            "error": {c.quantity: c.error for c in self.checks},
            "error_kind": {c.quantity: ("relative" if c.relative else "absolute") for c in self.checks},
            "tolerance": {c.quantity: c.tolerance for c in self.checks},
            "passed": self.passed,
            "passed_by_quantity": {c.quantity: c.passed for c in self.checks},
            "notes": {c.quantity: c.note for c in self.checks},
            "quantities": q,
        })


def not_implemented_json(case_id: str, title: str) -> dict[str, Any]:
    """The ``--json`` record of a specified case that the project does not implement yet: ``passed`` is null."""
    return {"id": case_id, "title": title, "status": "not_implemented", "params": {}, "measured": {},
            "expected": {}, "error": {}, "error_kind": {}, "tolerance": {}, "passed": None,
            "passed_by_quantity": {}, "notes": {}, "quantities": []}


class CaseParamError(ValueError):
    """A ``--set`` name that the case does not have, or a value that is not a number."""


def run_case(case: Case, overrides: dict[str, Any] | None = None) -> CaseResult:
    params = dict(case.defaults)
    for key, value in (overrides or {}).items():
        if key not in params:
            raise CaseParamError(f"{case.id}: unknown parameter {key!r}; known: {', '.join(params)}")
        try:
            params[key] = float(value)
        except (TypeError, ValueError):
            raise CaseParamError(f"{case.id}: parameter {key}={value!r} is not a number") from None
        if not math.isfinite(params[key]):
            raise CaseParamError(f"{case.id}: parameter {key}={value!r} is not finite")
    return CaseResult(case.id, case.title, params, case.run(params))
