"""``cvt-sim rrd repair IN.rrd [OUT.rrd]``: make a recording that lost its footer verify again.

A writer killed without a chance to close its recording (``kill -9``, a crash, power loss of
the process) leaves an ``.rrd`` without its footer: ``rerun rrd verify`` fails on it, and the
viewer warns.  Everything flushed before the kill is in the file (``rerun_logger`` flushes at
least every second of simulated time).  Rerun's own ``rerun rrd merge --continue-on-error``
reads every complete message of such a stream (stopping at the torn one) and writes a new,
complete file with its footer: data and blueprint alike.  This command runs it, checks the
result with ``rerun rrd verify``, and puts it in place:

* ``cvt-sim rrd repair run.rrd`` rewrites ``run.rrd`` and keeps the original as
  ``run.backup.rrd`` (as ``rerun rrd migrate`` does);
* ``cvt-sim rrd repair run.rrd fixed.rrd`` leaves the original as it is.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

RERUN_TIMEOUT_S = 600.0        # a merge of a large recording (hundreds of MB) on a slow machine


class RepairError(ValueError):
    """The recording could not be repaired (one line for the CLI)."""


def rerun_executable() -> str:
    """The ``rerun`` CLI of the installed rerun-sdk: beside this Python (a venv's bin/), else on PATH."""
    here = Path(sys.executable).with_name("rerun")
    if here.exists():
        return str(here)
    found = shutil.which("rerun")
    if found is None:
        raise RepairError("the 'rerun' command of rerun-sdk is not installed (pip install rerun-sdk)")
    return found


def _run(args: list[str]) -> subprocess.CompletedProcess:
    try:
        return subprocess.run([rerun_executable(), *args], capture_output=True, text=True,
                              timeout=RERUN_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        raise RepairError(f"'rerun {' '.join(args[:2])}' did not finish in {RERUN_TIMEOUT_S:g} s") from None


def _last_line(p: subprocess.CompletedProcess) -> str:
    lines = [ln for ln in (p.stderr + p.stdout).splitlines() if ln.strip()]
    return lines[-1].strip() if lines else f"exit code {p.returncode}"


def verify(path: str | os.PathLike) -> tuple[bool, str]:
    """``rerun rrd verify``: (passed, its last line)."""
    p = _run(["rrd", "verify", str(path)])
    return p.returncode == 0, _last_line(p)


@dataclass
class Repaired:
    path: Path
    backup: Path | None
    was_valid: bool
    bytes_in: int
    bytes_out: int


def repair(src: str | os.PathLike, dst: str | os.PathLike | None = None) -> Repaired:
    """Rewrite ``src`` with what it holds so that it verifies; in place (backup kept) when ``dst`` is None."""
    src = Path(src)
    if not src.is_file():
        raise RepairError(f"{src}: no such file")
    if src.suffix != ".rrd":
        raise RepairError(f"{src}: not a Rerun recording (.rrd)")
    out = Path(dst) if dst is not None else src
    if out.suffix != ".rrd":
        raise RepairError(f"{out}: the repaired recording must end in .rrd")
    was_valid, _ = verify(src)
    tmp = out.with_name(f".{out.name}.repair.tmp.rrd")
    try:
        p = _run(["rrd", "merge", "--continue-on-error", str(src), "-o", str(tmp)])
        if p.returncode != 0 or not tmp.exists():
            raise RepairError(f"{src}: rerun rrd merge failed: {_last_line(p)}")
        ok, line = verify(tmp)
        if not ok:
            raise RepairError(f"{src}: the rewritten recording does not verify: {line}")
        backup = None
        if dst is None:
            backup = src.with_name(f"{src.stem}.backup.rrd")
            os.replace(src, backup)
        os.replace(tmp, out)
    finally:
        tmp.unlink(missing_ok=True)
    return Repaired(out, backup, was_valid, (backup or src).stat().st_size, out.stat().st_size)


def cmd_repair(a) -> int:
    try:
        r = repair(a.input, a.output)
    except RepairError as exc:
        print(f"cvt-sim: error: {exc}", file=sys.stderr)
        return 2
    state = "verified already; rewritten" if r.was_valid else "had no valid footer; repaired"
    kept = f", original kept as {r.backup}" if r.backup else ""
    print(f"{r.path}: {state} ({r.bytes_in} -> {r.bytes_out} bytes){kept}; rerun rrd verify passes")
    return 0


def add_parser(sub) -> None:
    """``cvt-sim rrd repair`` (registered by cli.build_parser)."""
    r = sub.add_parser("rrd", help="Rerun recordings: repair one that lost its footer (a killed writer)")
    rs = r.add_subparsers(dest="rrd_command", required=True, metavar="RRD_COMMAND")
    p = rs.add_parser("repair", help="rewrite what a recording holds so that 'rerun rrd verify' passes",
                      description=__doc__.split("\n\n")[0])
    p.add_argument("input", help="the recording (.rrd)")
    p.add_argument("output", nargs="?", help="repaired copy (default: in place, the original kept as "
                                             "NAME.backup.rrd)")
    p.set_defaults(func=cmd_repair)
