"""Every relative import in the packages names a module that exists, including those inside functions.

lint-imports checks the imports it can resolve; an import of a module that does not exist (e.g. left
behind when a module moved) only fails when its function runs, possibly on a Dask worker.
"""
from __future__ import annotations

import ast
import importlib
import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PACKAGES = [ROOT / "cvt_sim" / "cvt_sim", ROOT / "cvt_msgs_py" / "cvt_msgs_py"]


def _module_name(path: Path, pkg_dir: Path) -> str:
    rel = path.relative_to(pkg_dir.parent).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _relative_imports():
    for pkg in PACKAGES:
        for f in sorted(pkg.rglob("*.py")):
            mod = _module_name(f, pkg)
            package = mod if f.name == "__init__.py" else mod.rpartition(".")[0]
            for node in ast.walk(ast.parse(f.read_text(), str(f))):
                if isinstance(node, ast.ImportFrom) and node.level:
                    yield f, node, package


@pytest.mark.parametrize("pkg", [p.name for p in PACKAGES])
def test_relative_imports_resolve(pkg):
    bad = []
    for f, node, package in _relative_imports():
        if f.parent.name != pkg and pkg not in f.parts:
            continue
        base = importlib.util.resolve_name("." * node.level + (node.module or ""), package)
        if importlib.util.find_spec(base) is None:
            bad.append(f"{f.relative_to(ROOT)}:{node.lineno}: {base}")
        elif not node.module:            # from .. import name: a submodule or a name of the package
            pkg_mod = importlib.import_module(base)
            for a in node.names:
                if importlib.util.find_spec(f"{base}.{a.name}") is None and not hasattr(pkg_mod, a.name):
                    bad.append(f"{f.relative_to(ROOT)}:{node.lineno}: {base}.{a.name}")
    assert not bad, "imports of modules that do not exist:\n  " + "\n  ".join(bad)
