"""Every third-party import of the installed package is declared: package.xml (rosdep keys) and setup.py.

The imports are found with ``ast`` in every module of ``cvt_sim`` (the nodes and the CLI); an import
inside ``try: ... except ImportError`` is optional and not required.  Each import must map to a
declared rosdep key (a ROS package by its own name, a Python distribution by the key rosdistro's
``rosdep/python.yaml`` gives it, or a ``-pip`` key this package defines in ``rosdep.yaml``) and,
unless ROS provides it, to a distribution in ``setup.py``'s ``install_requires``.
"""
from __future__ import annotations

import ast
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import yaml

PKG = Path(__file__).resolve().parents[2] / "cvt_sim"
SRC = PKG / "cvt_sim"
# import name -> (rosdep key, PyPI distribution); the keys without "-pip" are rosdistro's (rosdep/python.yaml)
PYTHON_DEPS = {
    "numpy": ("python3-numpy", "numpy"), "scipy": ("python3-scipy", "scipy"), "yaml": ("python3-yaml", "pyyaml"),
    "numba": ("python3-numba", "numba"), "matplotlib": ("python3-matplotlib", "matplotlib"),
    "tqdm": ("python3-tqdm", "tqdm"), "pandas": ("python3-pandas", "pandas"),
    "rerun": ("python3-rerun-sdk-pip", "rerun-sdk"), "pyarrow": ("python3-pyarrow-pip", "pyarrow"),
    "dask": ("python3-dask-pip", "dask"), "distributed": ("python3-distributed-pip", "distributed"),
    "threadpoolctl": ("python3-threadpoolctl-pip", "threadpoolctl"), "mcap": ("python3-mcap-pip", "mcap"),
    "pythonfmu3": ("python3-pythonfmu3-pip", "pythonfmu3"), "fmpy": ("python3-fmpy-pip", "fmpy"),
}
# imports that come with ROS 2 (a ROS installation, or the ros-jazzy-* wheels): declared by package name
ROS_PACKAGES = {"rclpy", "ament_index_python", "builtin_interfaces", "rcl_interfaces", "std_msgs", "sensor_msgs",
                "geometry_msgs", "diagnostic_msgs", "rosgraph_msgs", "std_srvs", "cvt_msgs_py"}


def _optional(node: ast.AST, parents: dict) -> bool:
    """Inside ``try:`` whose handlers catch ImportError (or ModuleNotFoundError)."""
    p = parents.get(node)
    while p is not None:
        if isinstance(p, ast.Try):
            for h in p.handlers:
                names = [h.type] if not isinstance(h.type, ast.Tuple) else list(h.type.elts)
                if any(isinstance(n, ast.Name) and n.id in ("ImportError", "ModuleNotFoundError") for n in names):
                    return True
        p = parents.get(p)
    return False


def third_party_imports() -> dict[str, set[str]]:
    found: dict[str, set[str]] = {}
    std = set(sys.stdlib_module_names)
    for f in sorted(SRC.rglob("*.py")):
        tree = ast.parse(f.read_text(), filename=str(f))
        parents = {c: n for n in ast.walk(tree) for c in ast.iter_child_nodes(n)}
        for n in ast.walk(tree):
            if isinstance(n, ast.Import):
                names = [a.name for a in n.names]
            elif isinstance(n, ast.ImportFrom) and n.level == 0 and n.module:
                names = [n.module]
            else:
                continue
            for name in names:
                top = name.split(".")[0]
                if top in std or top == "cvt_sim" or _optional(n, parents):
                    continue
                found.setdefault(top, set()).add(str(f.relative_to(PKG)))
    return found


def _declared_keys() -> set[str]:
    root = ET.parse(PKG / "package.xml").getroot()
    return {e.text.strip() for tag in ("depend", "exec_depend") for e in root.iter(tag)}


def _install_requires() -> set[str]:
    tree = ast.parse((PKG / "setup.py").read_text())
    for n in ast.walk(tree):
        if isinstance(n, ast.keyword) and n.arg == "install_requires":
            return {ast.literal_eval(e).split("[")[0].split("=")[0].split(">")[0].split("<")[0].strip().lower()
                    for e in n.value.elts}
    raise AssertionError("setup.py has no install_requires")


def test_every_third_party_import_is_declared():
    imports = third_party_imports()
    assert {"numpy", "rerun", "rclpy", "mcap"} <= set(imports)           # the scan sees the package
    unknown = {m: sorted(f) for m, f in imports.items() if m not in PYTHON_DEPS and m not in ROS_PACKAGES}
    assert not unknown, f"imports with no declaration rule here (add one): {unknown}"
    keys, reqs = _declared_keys(), _install_requires()
    missing_key = {m: PYTHON_DEPS[m][0] if m in PYTHON_DEPS else m for m in imports
                   if (PYTHON_DEPS[m][0] if m in PYTHON_DEPS else m) not in keys}
    assert not missing_key, f"package.xml lacks <exec_depend> for: {missing_key} (imported in " \
                            f"{ {m: sorted(imports[m])[:2] for m in missing_key} })"
    missing_req = {m: PYTHON_DEPS[m][1] for m in imports if m in PYTHON_DEPS and PYTHON_DEPS[m][1] not in reqs}
    assert not missing_req, f"setup.py install_requires lacks: {missing_req}"


def test_pip_keys_are_defined_in_the_packages_rosdep_file():
    rules = yaml.safe_load((PKG / "rosdep.yaml").read_text())
    pip_keys = {k for k in _declared_keys() if k.endswith("-pip")}
    assert pip_keys == set(rules), "every -pip key of package.xml has a rule in rosdep.yaml and no other"
    for key, (rkey, dist) in ((k, v) for k, v in ((m, PYTHON_DEPS[m]) for m in PYTHON_DEPS)):
        if rkey in rules:
            for os_name in ("debian", "ubuntu"):
                assert rules[rkey][os_name]["pip"]["packages"] == [dist], (rkey, os_name)


def test_pinned_versions_cover_install_requires():
    pinned = {ln.split("==")[0].split("[")[0].strip().lower() for ln in
              (PKG.parent / "requirements.txt").read_text().splitlines() if "==" in ln and not ln.startswith("#")}
    assert _install_requires() <= pinned, _install_requires() - pinned
