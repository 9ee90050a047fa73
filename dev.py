#!/usr/bin/env python3
"""One-command set-up for cvt_sim: creates/reuses ``.venv`` and runs the main job or the tests.

Usage::

    python3 dev.py run      # set-up + the main job: plant + mock controller + Rerun logger on the default
                            # scenario, a summary from the recording (options: cvt-sim session --help)
    python3 dev.py test     # set-up + the checks (import contracts, strict docs build) + the whole test suite
    python3 dev.py test ARGS  # set-up + pytest ARGS only (e.g. tests/unit -k scenario)
    python3 dev.py check    # set-up + the checks alone
    python3 dev.py bench    # set-up + the speed benchmark

Everything comes from PyPI at the versions pinned in ``requirements.txt``.  The
virtual environment is rebuilt only when ``requirements.txt`` or ``cvt_sim/setup.py``
change, or ``cvt_msgs_py/setup.py`` (a stamp file records their hash).
"""
from __future__ import annotations

import hashlib
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent
VENV = ROOT / ".venv"
PY = VENV / "bin" / "python"
STAMP = VENV / ".cvt_sim_installed"
INPUTS = [ROOT / "requirements.txt", ROOT / "cvt_sim" / "setup.py", ROOT / "cvt_msgs_py" / "setup.py"]


def _sh(cmd: list[str], **kw) -> None:
    print("+", " ".join(str(c) for c in cmd), flush=True)
    subprocess.run([str(c) for c in cmd], check=True, **kw)


def _digest() -> str:
    h = hashlib.sha256()
    for p in INPUTS:
        h.update(p.read_bytes())
    return h.hexdigest()


def ensure_venv() -> None:
    if sys.version_info < (3, 10):
        sys.exit("cvt_sim needs Python 3.10 or newer")
    want = _digest()
    if STAMP.exists() and STAMP.read_text() == want and PY.exists():
        return
    if not PY.exists():
        try:
            _sh([sys.executable, "-m", "venv", VENV])
        except subprocess.CalledProcessError:
            sys.exit("could not create .venv: on Debian/Ubuntu install the python3-venv package")
    _sh([PY, "-m", "pip", "install", "--quiet", "--upgrade", "pip==25.3"])
    _sh([PY, "-m", "pip", "install", "--quiet", "-r", ROOT / "requirements.txt"])
    # compat mode puts cvt_sim/ on sys.path as a plain path entry, so the package dir of the
    # same name at the repository root can never shadow it as a namespace package
    _sh([PY, "-m", "pip", "install", "--quiet", "--no-deps", "--config-settings", "editable_mode=compat",
         "-e", ROOT / "cvt_sim"])
    _sh([PY, "-m", "pip", "install", "--quiet", "--no-deps", "--config-settings", "editable_mode=compat",
         "-e", ROOT / "cvt_msgs_py"])
    STAMP.write_text(want)
    analytics_off()


def analytics_off() -> None:
    """No usage data from the Rerun viewer/CLI: ``rerun analytics disable`` (under XDG_CONFIG_HOME if set)."""
    rerun = VENV / "bin" / "rerun"
    if rerun.exists():
        r = subprocess.run([str(rerun), "analytics", "disable"], capture_output=True, text=True)
        if r.returncode != 0:
            print(f"note: 'rerun analytics disable' failed: {r.stderr.strip()[-200:]}", file=sys.stderr)


def _call(cmd: list, **kw) -> int:
    """Run ``cmd``; a Ctrl-C reaches it too (same terminal), so wait for it to stop cleanly."""
    p = subprocess.Popen([str(c) for c in cmd], **kw)
    while True:
        try:
            return p.wait()
        except KeyboardInterrupt:
            continue


def env() -> dict[str, str]:
    e = dict(os.environ)
    e.setdefault("AMENT_PREFIX_PATH", str(VENV))
    e.setdefault("NUMBA_CACHE_DIR", str(VENV / "numba_cache"))
    e["MPLBACKEND"] = "Agg"
    return e


def checks() -> int:
    """The layer contracts (``lint-imports``, contracts in pyproject.toml) and the docs site built with
    warnings as errors (``mkdocs build --strict``, into a temporary directory); 0 if both pass."""
    import tempfile
    e = env()
    e["NO_MKDOCS_2_WARNING"] = "1"
    rc = _call([VENV / "bin" / "lint-imports", "--no-cache"], cwd=ROOT, env=e)
    if rc != 0:
        print("dev.py: lint-imports failed: an import breaks a layer contract (pyproject.toml)", file=sys.stderr)
        return rc
    with tempfile.TemporaryDirectory(prefix="cvt-sim-site-") as site:
        rc = _call([VENV / "bin" / "mkdocs", "build", "--strict", "--quiet", "--site-dir", site], cwd=ROOT, env=e)
    if rc != 0:
        print("dev.py: mkdocs build --strict failed: fix the docs warnings above", file=sys.stderr)
    return rc


def main(argv: list[str]) -> int:
    if not argv or argv[0] not in {"run", "test", "check", "bench"}:
        print(__doc__)
        return 2
    ensure_venv()
    cmd, rest = argv[0], argv[1:]
    cli = VENV / "bin" / "cvt-sim"
    if cmd == "run":
        out = ROOT / "out"
        out.mkdir(exist_ok=True)
        args = rest if any(a.startswith("--rrd") for a in rest) else [*rest, "--rrd", str(out / "session.rrd")]
        return _call([cli, "session", *args], env=env())
    if cmd == "bench":
        return _call([cli, "bench", *rest], env=env())
    if cmd == "check" or not rest:             # the whole suite (what CI runs) starts with the checks
        rc = checks()
        if rc != 0 or cmd == "check":
            return rc
    rc = _call([PY, "-m", "pytest", *rest], cwd=ROOT, env=env())
    if rc == 5:
        print("pytest collected no tests: treating as failure", file=sys.stderr)
        return 1
    return rc


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
