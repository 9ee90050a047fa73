"""JSON of numeric results: one convention for every document cvt_sim writes.

The output is standard JSON (RFC 8259), readable by any parser; Python's ``json`` would otherwise write
the non-standard tokens ``NaN`` and ``Infinity``.  The convention:

======================================  =========================
value                                   written as
======================================  =========================
NaN (undefined, not measured)           ``null``
+inf / -inf (e.g. an unbounded limit)   the strings ``"inf"`` / ``"-inf"``
numpy scalars, numpy arrays             plain numbers, nested lists
tuples, sets                            lists (sets sorted)
``pathlib.Path``                        its string
======================================  =========================

:func:`loads` reads such a document back with ``"inf"`` / ``"-inf"`` as floats again (``null`` stays
``None``: a reader cannot tell a NaN from an absent value, and should not need to).

Examples
--------
>>> from cvt_sim import jsonsafe
>>> jsonsafe.dumps({"a": float("nan"), "b": float("inf"), "c": [1.5, -float("inf")]})
'{"a": null, "b": "inf", "c": [1.5, "-inf"]}'
>>> jsonsafe.loads('{"b": "inf", "c": [1.5, "-inf"]}')
{'b': inf, 'c': [1.5, -inf]}
"""
from __future__ import annotations

import json
import math
from pathlib import Path, PurePath
from typing import Any, Callable

import numpy as np

__all__ = ["INF", "NEG_INF", "json_safe", "dumps", "write", "loads", "read"]

INF = "inf"
"""How +inf is written."""
NEG_INF = "-inf"
"""How -inf is written."""


def _float(v: float) -> Any:
    if math.isnan(v):
        return None
    if math.isinf(v):
        return INF if v > 0 else NEG_INF
    return v


def json_safe(obj: Any, default: Callable[[Any], Any] | None = None) -> Any:
    """``obj`` as plain JSON-ready Python: NaN -> ``None``, +-inf -> ``"inf"`` / ``"-inf"``.

    Parameters
    ----------
    obj
        Any nesting of dicts, lists, tuples, sets, numpy arrays and scalars, floats, ints, bools,
        strings, ``None`` and paths.
    default
        Called with an object of any other type; its result is converted in turn (e.g. ``repr``,
        or ``float`` for number-like objects).  Without it such an object raises.

    Returns
    -------
    Any
        The same structure with dict keys as strings, sequences as lists and every float finite or
        replaced by the convention above.

    Raises
    ------
    TypeError
        For an object of another type and no ``default`` (never silently ``repr``-ed).
    """
    if obj is None or isinstance(obj, (bool, str)):
        return obj
    if isinstance(obj, np.bool_):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return _float(float(obj))
    if isinstance(obj, np.ndarray):
        return json_safe(obj.tolist(), default)
    if isinstance(obj, dict):
        return {str(k): json_safe(v, default) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v, default) for v in obj]
    if isinstance(obj, (set, frozenset)):
        return [json_safe(v, default) for v in sorted(obj)]
    if isinstance(obj, PurePath):
        return str(obj)
    if default is not None:
        return json_safe(default(obj))
    raise TypeError(f"cannot write {type(obj).__name__} as JSON: {obj!r:.80}")


def dumps(obj: Any, default: Callable[[Any], Any] | None = None, **kw: Any) -> str:
    """Standard JSON text of ``obj`` (``json.dumps`` keywords pass through; ``allow_nan`` is always False)."""
    kw["allow_nan"] = False
    return json.dumps(json_safe(obj, default), **kw)


def write(path: str | Path, obj: Any, **kw: Any) -> Path:
    """Write ``dumps(obj, indent=2)`` and a final newline to ``path``; returns the path."""
    kw.setdefault("indent", 2)
    p = Path(path)
    p.write_text(dumps(obj, **kw) + "\n")
    return p


def _restore(obj: Any) -> Any:
    if obj == INF:
        return math.inf
    if obj == NEG_INF:
        return -math.inf
    if isinstance(obj, dict):
        return {k: _restore(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_restore(v) for v in obj]
    return obj


def loads(text: str) -> Any:
    """Parse a document written by :func:`dumps`: ``"inf"`` / ``"-inf"`` become floats again."""
    return _restore(json.loads(text))


def read(path: str | Path) -> Any:
    """:func:`loads` of a file's text."""
    return loads(Path(path).read_text())
