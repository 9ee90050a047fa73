#!/usr/bin/env python3
"""Compare the compiled step of git revisions side by side, in one process, in alternation.

    .venv/bin/python tools/kernel_ab.py d68a271 HEAD            # 60 rounds, linear_implicit_2d, physical_involute
    .venv/bin/python tools/kernel_ab.py BASE WORKTREE --rounds 80 --method linear_implicit --config physical_pinned

On the development VM one `cvt-sim bench` run moves by a third between minutes (the VM's phases), far more
than most kernel changes.  This tool measures a change instead of a machine: each revision's package is
exported (``git archive``; ``WORKTREE`` is the working tree) into a scratch folder under a name of its own,
and one process imports every revision's package, builds and settles each one's simulator and steps it 500
steps; then it runs them in turn, ``--steps`` steps each from that state (``Simulator.reset``), ``--rounds``
times (the order reversed every other round).  Printed: each revision's CPU time per step (minimum and
median) and the median over the rounds of its ratio to the first revision's time in the same round: two runs
a fraction of a second apart see the same phase of the VM.

Each revision compiles its kernel once (about two minutes; numba's cache is kept in the scratch folder, so
a second comparison of the same revisions starts at once).  Only the time per step is compared; the bits of
two revisions are checked by the tests and the accuracy by ``cvt-sim bench --accuracy``.
"""
from __future__ import annotations

import argparse
import importlib
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
PACKAGE = "cvt_sim/cvt_sim"          # the package's folder in the repository


def _export(rev: str, dest: Path) -> None:
    """The package of revision ``rev`` (``WORKTREE``: the working tree) into ``dest``."""
    if dest.exists():
        shutil.rmtree(dest)
    if rev == "WORKTREE":
        shutil.copytree(ROOT / PACKAGE, dest, ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
        return
    with tempfile.TemporaryDirectory() as tmp:
        archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev, PACKAGE], check=True,
                                 capture_output=True).stdout
        subprocess.run(["tar", "-x", "-C", tmp], input=archive, check=True)
        shutil.move(str(Path(tmp) / PACKAGE), dest)


def _label(rev: str, k: int) -> str:
    return f"rev{k}_" + "".join(c if c.isalnum() else "_" for c in rev)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("revisions", nargs="+", help="git revisions (WORKTREE: the working tree); the first is the base")
    ap.add_argument("--rounds", type=int, default=60)
    ap.add_argument("--steps", type=int, default=20000, help="steps per run")
    ap.add_argument("--config", default="physical_involute")
    ap.add_argument("--method", default="linear_implicit_2d")
    ap.add_argument("--scratch", type=Path, default=Path(tempfile.gettempdir()) / "cvt_sim_kernel_ab")
    a = ap.parse_args()
    a.scratch.mkdir(parents=True, exist_ok=True)
    os.environ["NUMBA_CACHE_DIR"] = str(a.scratch / "numba")     # read when a package's kernel is imported
    sys.path.insert(0, str(a.scratch))
    runs = []
    for k, rev in enumerate(a.revisions):
        label = _label(rev, k)
        _export(rev, a.scratch / label)
        print(f"{rev}: building and settling in {a.scratch / label} ...", flush=True)
        t0 = time.perf_counter()
        load_config = importlib.import_module(f"{label}.params").load_config
        simulator = importlib.import_module(f"{label}.simulate").Simulator
        sim = simulator.from_config(load_config(a.config), method=a.method)
        sim.advance(500)
        runs.append((rev, sim, sim.state.copy()))
        print(f"{rev}: ready in {time.perf_counter() - t0:.0f} s", flush=True)

    def run(sim, start, n):
        sim.reset(start)
        t0 = time.thread_time()
        sim.advance(n)
        return (time.thread_time() - t0) / n

    times = {rev: [] for rev, _, _ in runs}
    for r in range(a.rounds):
        for rev, sim, start in (runs if r % 2 == 0 else runs[::-1]):
            times[rev].append(run(sim, start, a.steps))
    base = np.array(times[a.revisions[0]])
    print(f"{a.config}, {a.method}: {a.rounds} rounds of {a.steps} steps, CPU time of the stepping thread, "
          f"load average {', '.join(f'{v:.2f}' for v in os.getloadavg())}")
    for rev, _, _ in runs:
        t = np.array(times[rev]) * 1e6
        print(f"  {rev:>14s}  min {t.min():.3f}  median {np.median(t):.3f} us/step   "
              f"ratio to {a.revisions[0]} (median of rounds) {np.median(t / (base * 1e6)):.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
