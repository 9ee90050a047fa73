"""A cache of settled initial states, so that a plant starts in about a second the second time.

Wrapping and settling a chain takes seconds; the result depends only on the configuration (with its
overrides), the requested ratio and the code; so does its step limit (an eigenvalue solve of seconds), kept
beside it.  :func:`settled_key` digests exactly those -- every field
of the validated :class:`~cvt_sim.params.Config` (not its file name), the ratio, and the source of the
core modules that settling runs (so any change of the model's code invalidates every entry) -- and
:func:`load_settled` / :func:`store_settled` keep one small ``.npz`` per key.

Where: ``$CVT_SIM_CACHE_DIR`` if set, else ``$XDG_CACHE_HOME/cvt_sim``, else ``~/.cache/cvt_sim`` (never
the working directory).  ``CVT_SIM_CACHE_DIR=off`` disables it.  A damaged or foreign entry is a miss.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import tempfile
import zipfile
from pathlib import Path

import numpy as np

FORMAT = 2                     # bump when the entry layout changes
# the modules whose code decides a settled state (kernel/ is hashed whole)
CODE_MODULES = ("model.py", "initial.py", "integrators.py", "simulate.py", "steplimit.py", "geometry.py",
                "params.py")
_code_digest: str | None = None


def cache_dir() -> Path | None:
    env = os.environ.get("CVT_SIM_CACHE_DIR")
    if env == "off":
        return None
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "cvt_sim"


def code_digest() -> str:
    """SHA-256 of the core's settling code (computed once per process)."""
    global _code_digest
    if _code_digest is None:
        from .kernel import sources_digest
        root = Path(__file__).resolve().parent
        _code_digest = sources_digest([root / m for m in CODE_MODULES] + sorted((root / "kernel").glob("*.py")))
    return _code_digest


def _canonical(obj):
    if dataclasses.is_dataclass(obj):
        return {f.name: _canonical(getattr(obj, f.name)) for f in dataclasses.fields(obj)
                if f.name not in ("source_file", "description")}
    if isinstance(obj, (list, tuple)):
        return [_canonical(x) for x in obj]
    if isinstance(obj, dict):
        return {str(k): _canonical(v) for k, v in sorted(obj.items())}
    if isinstance(obj, float):
        return repr(obj)                 # exact: two configurations that differ in the last bit differ here
    if isinstance(obj, np.ndarray):
        return _canonical(obj.tolist())
    return obj


def settled_key(cfg, ratio: float | None = None) -> str:
    """The digest naming the settled state of ``cfg`` (overrides applied) at ``ratio``."""
    doc = {"format": FORMAT, "code": code_digest(), "config": _canonical(cfg),
           "ratio": None if ratio is None else repr(float(ratio))}
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()[:32]


def _path(key: str) -> Path | None:
    d = cache_dir()
    return None if d is None else d / f"settled_{key}.npz"


def load_settled(key: str):
    """``(ChainState, Inputs, StepLimit)`` cached under ``key``, or None (a miss, a damaged entry, no cache)."""
    from .model import ChainState, Inputs
    from .steplimit import StepLimit
    p = _path(key)
    if p is None or not p.is_file():
        return None
    try:
        with open(p, "rb") as f, np.load(f, allow_pickle=False) as z:
            if int(z["format"]) != FORMAT or str(z["key"]) != key:
                return None
            state = ChainState(int(z["n"]), z["y"], z["mode"], float(z["t"]), int(z["steps"]))
            limit = StepLimit(**json.loads(str(z["limit"])))
            return state, Inputs(z["u"]), limit
    except (OSError, KeyError, ValueError, EOFError, TypeError, zipfile.BadZipFile):
        return None


def store_settled(key: str, state, inputs, limit) -> Path | None:
    """Write the entry atomically (a concurrent reader sees the old file or the new one); None if not possible."""
    p = _path(key)
    if p is None:
        return None
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=p.parent, prefix=".settled_", suffix=".npz")
        with os.fdopen(fd, "wb") as f:
            np.savez(f, format=FORMAT, key=key, n=state.n, y=state.y, mode=state.mode, t=state.t,
                     steps=state.steps, u=inputs.u, limit=json.dumps(limit.as_dict()))
        os.replace(tmp, p)
        return p
    except OSError:
        return None


def settled_simulator(cfg, *, ratio: float | None = None, method: str | None = None, progress=None,
                      log=None):
    """``(Simulator, from_cache)``: the settled plant of ``cfg`` at ``ratio`` from the cache, else wrapped,
    settled (``progress(frac)``; ``log(text)`` says so first) and stored, the pulley angles from 0 (bookkeeping:
    no force depends on them, so joint positions read from 0 after a reset too).

    Either way the simulator is built by the same constructor from the settled state, with no workspace
    carried over from settling, so a first start and the later ones give the same bits (the ROS node, the
    FMU and the ROS-free software-in-the-loop run all start here)."""
    from .simulate import Simulator
    key = settled_key(cfg, ratio=ratio)
    hit = load_settled(key)
    if hit is not None:
        state, inputs, limit = hit
        return Simulator.from_config(cfg, method=method, settled=state, inputs=inputs, limit=limit), True
    if log is not None:
        log(f"{cfg.name}: wrapping and settling the chain (first start of this configuration: the settled "
            "state is cached for the next starts)")
    sim = Simulator.from_config(cfg, ratio=ratio, method=method, progress=progress)
    sim.state.pulley_angle_rad[:] = 0.0
    store_settled(key, sim.state, sim.inputs, sim.limit)
    fresh = Simulator.from_config(cfg, method=method, settled=sim.state.copy(), inputs=sim.inputs, limit=sim.limit)
    fresh.settle_report = sim.settle_report      # how the settling went (stationary or not) stays known
    return fresh, False
