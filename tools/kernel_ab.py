#!/usr/bin/env python3
"""Compare the compiled step of git revisions side by side, in one process, in alternation.

    .venv/bin/python tools/kernel_ab.py d68a271 HEAD            # 60 rounds, linear_implicit_2d, physical_involute
    .venv/bin/python tools/kernel_ab.py BASE WORKTREE --rounds 80 --method linear_implicit --config physical_pinned

On the development VM one `cvt-sim bench` run moves by a third between minutes (the VM's phases), far more
than most kernel changes.  This tool measures a change instead of a machine: each revision's package is
exported (``git archive``; ``WORKTREE`` is the working tree) into a scratch folder under a name of its own,
each builds and settles its own simulator there (a subprocess) and saves its state after 500 steps; then one
process imports every revision's ``kernel.step.advance`` and runs them in turn, ``--steps`` steps each from
its own saved state, ``--rounds`` times (the order reversed every other round).  Printed: each revision's CPU
time per step (minimum and median) and the median over the rounds of its ratio to the first revision's time
in the same round: two runs a fraction of a second apart see the same phase of the VM.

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
ARRAYS = "p ip free ext y mode u code dt el gl ws wy el_s gl_s wb wr wk".split()

_DUMP = """
import sys, numpy as np
from {pkg}.params import load_config
from {pkg}.simulate import Simulator
sim = Simulator.from_config(load_config(sys.argv[1]), method=sys.argv[2])
sim.advance(500)
st = sim.state
np.savez(sys.argv[3], p=sim.model.p, ip=sim.model.ip, free=sim.model.free, ext=sim.model.ext, y=st.y,
         mode=st.mode, u=sim.inputs.u, code=sim.integrator.code, dt=sim.dt, el=sim._el, gl=sim._gl, ws=sim._ws,
         wy=sim._wy, el_s=sim._el_s, gl_s=sim._gl_s, wb=sim._wb, wr=sim._wr, wk=sim._wk)
"""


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
    env = dict(os.environ, NUMBA_CACHE_DIR=str(a.scratch / "numba"), PYTHONPATH=str(a.scratch))
    labels = [_label(r, k) for k, r in enumerate(a.revisions)]
    procs = []
    for rev, lab in zip(a.revisions, labels):
        _export(rev, a.scratch / lab)
        state = a.scratch / f"{lab}-{a.config}-{a.method}.npz"
        procs.append(subprocess.Popen([sys.executable, "-c", _DUMP.format(pkg=lab), a.config, a.method, str(state)],
                                      env=env))
        print(f"{rev}: building and settling in {a.scratch / lab} ...", flush=True)
    if any(p.wait() != 0 for p in procs):
        print("kernel_ab: a revision failed to build its simulator (its error is above)", file=sys.stderr)
        return 1
    os.environ["NUMBA_CACHE_DIR"] = env["NUMBA_CACHE_DIR"]
    sys.path.insert(0, str(a.scratch))
    runs = []
    for rev, lab in zip(a.revisions, labels):
        adv = importlib.import_module(f"{lab}.kernel.step").advance
        saved = dict(np.load(a.scratch / f"{lab}-{a.config}-{a.method}.npz"))
        runs.append((rev, adv, saved))

    def run(adv, saved, n):
        x = {k: saved[k].copy() for k in ARRAYS}
        for k in ("p", "ip", "free", "ext"):      # read-only, as a simulator's model: the compiled signature
            x[k].setflags(write=False)
        t0 = time.thread_time()
        adv(x["p"], x["ip"], x["free"], x["ext"], x["y"], x["mode"], x["u"], int(x["code"]), float(x["dt"]), n,
            x["el"], x["gl"], x["ws"], x["wy"], x["el_s"], x["gl_s"], x["wb"], x["wr"], x["wk"])
        return (time.thread_time() - t0) / n

    for rev, adv, saved in runs:
        t0 = time.perf_counter()
        run(adv, saved, 2000)
        print(f"{rev}: compiled or loaded in {time.perf_counter() - t0:.0f} s", flush=True)
    times = {rev: [] for rev, _, _ in runs}
    for r in range(a.rounds):
        for rev, adv, saved in (runs if r % 2 == 0 else runs[::-1]):
            times[rev].append(run(adv, saved, a.steps))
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
