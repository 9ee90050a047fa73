"""Compiled stages of the chain model (numba): joints, contact, friction, assembly, integrators.

Nothing here imports rclpy, rerun, yaml or logging: physics is a pure function of
(model arrays, state arrays, inputs).

numba's on-disk cache checks only the source file of the function it loads, not the files of the
functions compiled into it: after an edit of ``stages.py`` (or a ``git pull`` that changes it), ``deriv``
in the unchanged ``assembly.py`` would load the old stages from the cache.  So the cache directory is
made specific to the compiled code: ``$NUMBA_CACHE_DIR/cvt_sim-<digest>`` (or, with ``NUMBA_CACHE_DIR``
unset, ``$XDG_CACHE_HOME/cvt_sim/numba-<digest>``, else ``~/.cache/...``), the digest covering every
source file with compiled functions (``kernel/*.py`` and ``geometry.py``).  It is set here, before any
compiled function of the package is defined (``geometry`` imports from ``kernel`` first).  Directories of
other digests unused for ``JIT_CACHE_KEEP_DAYS`` are removed (another checkout's stay while it is used).
"""
from __future__ import annotations

import hashlib
import os
import shutil
import time
from pathlib import Path

JIT_CACHE_KEEP_DAYS = 14     # a digest's compiled kernels (~10 MB) are kept this long after their last use

_PACKAGE = Path(__file__).resolve().parent.parent
# every module of the package with @njit(cache=True) functions: they may call each other
JIT_SOURCES = (_PACKAGE / "geometry.py", *sorted((_PACKAGE / "kernel").glob("*.py")))


def sources_digest(files) -> str:
    """SHA-256 (hex) of source files, each by its name and bytes; a missing file is left out."""
    h = hashlib.sha256()
    for f in files:
        if f.exists():
            h.update(f.name.encode())
            h.update(f.read_bytes())
    return h.hexdigest()


def jit_source_digest() -> str:
    """The compiled modules' :func:`sources_digest` (16 hex digits): names the numba cache directory."""
    return sources_digest(JIT_SOURCES)[:16]


def _configure_numba_cache() -> None:
    from numba.core import config
    base = os.environ.get("NUMBA_CACHE_DIR", "")
    if base:
        root, prefix = Path(base), "cvt_sim-"
    else:
        try:
            root, prefix = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "cvt_sim", "numba-"
        except RuntimeError:   # no home directory to be found: numba's own default location
            return
    here = root / f"{prefix}{jit_source_digest()}"
    config.CACHE_DIR = str(here)
    try:                       # best effort: a read-only or missing cache is numba's business
        here.mkdir(parents=True, exist_ok=True)
        os.utime(here)
        old = time.time() - JIT_CACHE_KEEP_DAYS * 86400.0
        for d in root.glob(f"{prefix}*"):
            if d != here and d.is_dir() and d.stat().st_mtime < old:
                shutil.rmtree(d, ignore_errors=True)
    except OSError:
        pass


_configure_numba_cache()
