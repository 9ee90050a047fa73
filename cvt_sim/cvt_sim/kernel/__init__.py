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

Each compiled entry point (``advance``, ``deriv``, ...) runs only its own code: see
:func:`_bind_linked_code_locally`.  Without it, a process's bits depended on what it had compiled or loaded
before (a first run after a fresh compile gave other bits than the runs from the cache).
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


def _bind_linked_code_locally() -> None:
    """Make the copies of callees that numba links into a compiled function private to it (``internal``).

    numba compiles each ``@njit`` function into its own library and links a copy of every callee's code
    into its caller's, with ``linkonce_odr`` linkage: LLVM takes any two definitions of that symbol to be
    equivalent.  They are not bit for bit: each copy is optimised again inside its caller, where the
    fast-math flags (``reassoc``, ``contract``) regroup sums differently.  And the JIT binds a call to
    the first definition of the symbol loaded in the process, so a caller ran either its own copies or
    the standalone libraries compiled (or loaded) before it.  Measured: ``linear_implicit_stick`` gave
    other bits after 3000 steps on the first run after a fresh compile than on every later run from the
    cache, and a third result when ``advance`` alone was recompiled.  ``internal`` linkage binds every
    call to the caller's own copy: a compiled function's bits are a function of its source alone, fresh
    or cached, whatever else the process has loaded (``tests/unit/test_jit_linking.py``).  It changes no
    speed measured (10.2-10.8 us per step against 10.3-10.6) nor the cold compile time (155 s).

    It patches a private method of numba's CPU code library (numba is pinned); if a numba release
    lacks it, a warning says the guarantee is gone and the test fails.
    """
    import warnings

    from numba.core import codegen
    ll = codegen.ll                    # numba's own llvmlite binding (llvmlite comes with numba)

    original = getattr(codegen.CPUCodeLibrary, "_optimize_final_module", None)
    if original is None:
        warnings.warn("cvt_sim.kernel: this numba has no CPUCodeLibrary._optimize_final_module; compiled "
                      "functions may bind to other libraries' copies of their callees, and their bits may "
                      "then depend on what the process compiled before", RuntimeWarning, stacklevel=2)
        return
    if getattr(original, "cvt_sim_local_linkage", False):
        return

    def _optimize_final_module(self):
        # after the callees are linked in (CPUCodeLibrary.finalize), before the module is optimised
        for fn in self._final_module.functions:
            if not fn.is_declaration and fn.linkage == ll.Linkage.linkonce_odr:
                fn.linkage = ll.Linkage.internal
        original(self)

    _optimize_final_module.cvt_sim_local_linkage = True
    codegen.CPUCodeLibrary._optimize_final_module = _optimize_final_module


_bind_linked_code_locally()
