"""``cvt-sim ros up``: the launch file's processes for the pip set-up (no ``launch`` package on PyPI).

It reads the same XML launch file that ``ros2 launch cvt_sim cvt.launch.xml`` runs
(``cvt_sim/launch/cvt.launch.xml``) and so the same parameter file: the two start-up
paths cannot drift.  The supported subset is the one the shipped file uses: ``<arg>``,
``<node pkg exec name namespace output if unless>`` with ``<param from>`` and
``<param name value>`` children, and the substitutions ``$(var NAME)`` and
``$(find-pkg-share PKG)``; anything else is refused with a message naming it.

Every node runs in its own process group; Ctrl-C / SIGTERM stops them all (SIGTERM,
then SIGKILL after a grace period), and when one node exits the others are stopped
too -- the launch file's ``on_exit="shutdown"`` (``tcu_node`` with ``exit_after_scenario``
ends a scenario run that way).  The exit status is that of the first node that ended
(non-zero when a node failed), else the first non-zero status of the others.

The ``cvt-sim ros ...`` command line is :mod:`cvt_sim.ros.cli`.
"""
from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

from .runtime import ExecutableNotFound, find_executable

LAUNCH_FILE = "cvt.launch.xml"
STOP_GRACE_S = 10.0          # SIGTERM, then SIGKILL after this long
_SUBST = re.compile(r"\$\(([a-z-]+)\s+([^)\s]+)\)")


class BringupError(Exception):
    """A launch file we cannot run, or an executable that is not installed."""


@dataclass
class NodeSpec:
    pkg: str
    executable: str
    name: str
    namespace: str
    param_files: list[str] = field(default_factory=list)
    params: dict[str, str] = field(default_factory=dict)

    def ros_args(self) -> list[str]:
        out = ["--ros-args", "-r", f"__node:={self.name}", "-r", f"__ns:=/{self.namespace.strip('/')}"]
        for f in self.param_files:
            out += ["--params-file", f]
        for k, v in self.params.items():
            out += ["-p", f"{k}:={_yaml_scalar(v)}"]
        return out


def _yaml_scalar(v: str) -> str:
    """``-p name:=value`` parses the value as YAML, as launch does: keep strings strings."""
    if v == "":
        return '""'
    return v


def package_share(pkg: str) -> Path:
    """The share directory of ``pkg``: from the ament index (a colcon or pip-installed prefix), else
    the source tree of an editable install (launch/ beside the package, configs/ inside it)."""
    try:
        from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
        try:
            return Path(get_package_share_directory(pkg))
        except (PackageNotFoundError, ValueError, KeyError, LookupError, OSError):   # OSError: no AMENT_PREFIX_PATH
            pass
    except ImportError:
        pass
    if pkg == "cvt_sim":
        return _SourceShare.root()
    raise BringupError(f"package {pkg!r} not found (AMENT_PREFIX_PATH={os.environ.get('AMENT_PREFIX_PATH', '')!r})")


class _SourceShare:
    """Maps share-relative paths of cvt_sim onto an editable source tree."""

    @staticmethod
    def root() -> Path:
        return Path(__file__).resolve().parents[2]          # the ament package dir (package.xml, launch/)

    @staticmethod
    def resolve(path: str) -> str:
        root = str(_SourceShare.root())
        if path.startswith(root + "/configs/"):
            return str(Path(__file__).resolve().parents[1] / path[len(root) + 1:])
        return path


def launch_file_path() -> Path:
    share = package_share("cvt_sim")
    p = share / "launch" / LAUNCH_FILE
    if p.exists():
        return p
    p = _SourceShare.root() / "launch" / LAUNCH_FILE
    if p.exists():
        return p
    raise BringupError(f"launch file {LAUNCH_FILE} not found in {share / 'launch'}")


def _substitute(text: str, args: dict[str, str], where: str) -> str:
    def rep(m: re.Match) -> str:
        kind, val = m.group(1), m.group(2)
        if kind == "var":
            if val not in args:
                raise BringupError(f"{where}: $(var {val}): no such launch argument")
            return args[val]
        if kind == "find-pkg-share":
            return str(package_share(val))
        raise BringupError(f"{where}: substitution $({kind} ...) is not supported by cvt-sim ros up")
    out = _SUBST.sub(rep, text)
    if "$(" in out:
        raise BringupError(f"{where}: cannot evaluate {text!r}")
    return out


def _truth(v: str, where: str) -> bool:
    if v.lower() in ("true", "1"):
        return True
    if v.lower() in ("false", "0"):
        return False
    raise BringupError(f"{where}: {v!r} is not true or false")


def read_launch(path: str | Path, overrides: dict[str, str] | None = None) -> tuple[dict[str, str], list[NodeSpec]]:
    """Launch arguments (defaults + overrides) and the nodes the file starts with them."""
    path = Path(path)
    w = str(path)
    try:
        root = ET.parse(path).getroot()
    except (ET.ParseError, OSError) as exc:
        raise BringupError(f"{w}: {exc}") from None
    if root.tag != "launch":
        raise BringupError(f"{w}: root element must be <launch>")
    args: dict[str, str] = {}
    declared = []
    nodes: list[NodeSpec] = []
    overrides = dict(overrides or {})
    for el in root:
        if el.tag == "arg":
            name = el.get("name")
            declared.append(name)
            if name in overrides:
                args[name] = overrides.pop(name)
            elif "default" in el.attrib:
                args[name] = _substitute(el.get("default"), args, f"{w}: arg {name}")
            else:
                raise BringupError(f"launch argument {name!r} has no default: pass it")
        elif el.tag == "node":
            if overrides:
                raise BringupError(f"unknown launch argument(s) {', '.join(sorted(overrides))}; known: "
                                   f"{', '.join(declared)}")
            where = f"{w}: node {el.get('exec')}"
            unknown = set(el.attrib) - {"pkg", "exec", "name", "namespace", "output", "if", "unless", "on_exit"}
            if unknown:
                raise BringupError(f"{where}: attribute(s) {sorted(unknown)} not supported by cvt-sim ros up")
            if el.get("on_exit", "shutdown") != "shutdown":
                raise BringupError(f"{where}: on_exit={el.get('on_exit')!r}: cvt-sim ros up supports 'shutdown' "
                                   "only (every node's end stops the others)")
            if "if" in el.attrib and not _truth(_substitute(el.get("if"), args, where), where):
                continue
            if "unless" in el.attrib and _truth(_substitute(el.get("unless"), args, where), where):
                continue
            spec = NodeSpec(pkg=el.get("pkg"), executable=el.get("exec"), name=el.get("name") or el.get("exec"),
                            namespace=_substitute(el.get("namespace", ""), args, where))
            for child in el:
                if child.tag != "param":
                    raise BringupError(f"{where}: <{child.tag}> not supported by cvt-sim ros up")
                if "from" in child.attrib:
                    f = _SourceShare.resolve(_substitute(child.get("from"), args, where))
                    if not Path(f).exists():
                        raise BringupError(f"{where}: parameter file {f} does not exist")
                    spec.param_files.append(f)
                else:
                    # (a file of the share, e.g. params_file, maps onto an editable source tree like <param from>)
                    spec.params[child.get("name")] = _SourceShare.resolve(_substitute(child.get("value", ""), args,
                                                                                      where))
            nodes.append(spec)
        else:
            raise BringupError(f"{w}: <{el.tag}> not supported by cvt-sim ros up")
    if overrides:
        raise BringupError(f"unknown launch argument(s) {', '.join(sorted(overrides))}; known: {', '.join(declared)}")
    return args, nodes


def plan(launch: str | Path | None = None, overrides: dict[str, str] | None = None) -> list[list[str]]:
    """The command line of every process the launch file starts (executables resolved)."""
    _, nodes = read_launch(launch or launch_file_path(), overrides)
    try:
        return [[find_executable(n.pkg, n.executable), *n.ros_args()] for n in nodes]
    except ExecutableNotFound as exc:
        raise BringupError(str(exc)) from None


def run(cmds: list[list[str]], out=sys.stderr) -> int:
    """Start every command in its own process group; stop them all on a signal or when one ends."""
    stop = {"sig": None}

    def handler(signum, frame):
        stop["sig"] = signum

    old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
    procs: list[subprocess.Popen] = []
    rc = 0
    try:
        for c in cmds:
            procs.append(subprocess.Popen(c, start_new_session=True))
            print(f"cvt-sim ros up: started {Path(c[0]).name} (pid {procs[-1].pid})", file=out, flush=True)
        while stop["sig"] is None:
            ended = [p for p in procs if p.poll() is not None]
            if ended:
                p = ended[0]
                rc = p.returncode
                print(f"cvt-sim ros up: {Path(p.args[0]).name} exited with status {rc}; stopping the others",
                      file=out, flush=True)
                break
            time.sleep(0.1)
    finally:
        # the node that ended first decides the status: stopping the others may end one with a signal (a node
        # SIGTERMed in its interpreter's start-up, before its handler exists), which must not hide the failure
        stop_rc = _stop_all(procs, out)
        rc = rc or stop_rc
        for s, h in old.items():
            signal.signal(s, h)
    return rc


def _stop_all(procs: list[subprocess.Popen], out) -> int:
    for p in procs:
        if p.poll() is None:
            try:
                os.killpg(p.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
    deadline = time.monotonic() + STOP_GRACE_S
    rc = 0
    for p in procs:
        try:
            p.wait(max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            print(f"cvt-sim ros up: {Path(p.args[0]).name} did not stop in {STOP_GRACE_S:g} s: killed", file=out)
            try:
                os.killpg(p.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            p.wait()
        if p.returncode not in (0, None):
            rc = rc or p.returncode
    return rc
