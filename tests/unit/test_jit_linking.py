"""A compiled function's bits do not depend on what the process compiled or loaded before it.

numba links a copy of each callee into its caller's library; the kernel makes those copies private to the
caller (``cvt_sim.kernel._bind_linked_code_locally``).  Before, the JIT bound a call to the first
definition of the callee's symbol in the process, and the copies differ in the last bits under the
fast-math flags: ``linear_implicit_stick`` stepped to other states on a first run after a fresh compile
than on every run from the cache.

* the mechanism, in-process: no code linked into a caller keeps the shared linkage (fast);
* end to end (slow, one cold compile): the states after ``N_STEPS`` steps of every integrator are the same
  bits from a fresh compile, from the cache it wrote, and in this test's own process.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from numba import njit

import cvt_sim.kernel  # noqa: F401  (installs the linkage fix before anything here is compiled)
from cvt_sim.integrators import INTEGRATORS

N_STEPS = 1000               # the old kernel's fresh and cached states differed from the first step on
COLD_COMPILE_TIMEOUT_S = 1200.0   # a cold compile of the kernel takes ~155 s on the 2-core development VM

# Settles physical_involute (no settled-state cache), runs every integrator N_STEPS from it, and prints
# one JSON object: the settled state's and each final state's bytes as hex digests.
_STEPPER = r"""
import hashlib, json, sys
from cvt_sim.params import load_config
from cvt_sim.simulate import Simulator, settle
from cvt_sim.integrators import INTEGRATORS

def digests(n_steps, state=None):
    cfg = load_config("physical_involute")
    if state is None:
        state = settle(cfg).state
    out = {"settled": hashlib.sha256(state.y.tobytes()).hexdigest()}
    for m in INTEGRATORS:
        sim = Simulator.from_config(cfg, method=m, settled=state)
        sim.advance(n_steps)
        out[m] = hashlib.sha256(sim.state.y.tobytes() + sim.state.mode.tobytes()).hexdigest()
    return out

if __name__ == "__main__":
    print(json.dumps(digests(int(sys.argv[1]))))
"""


@njit(fastmath={"reassoc", "contract"})
def _callee(x):
    return x[0] * x[1] + x[2]


@njit(fastmath={"reassoc", "contract"})
def _caller(x):
    return _callee(x) + 1.0


def test_linked_code_is_private_to_its_caller():
    """No function in a compiled library keeps the shared ``linkonce_odr`` linkage numba links callees with.

    (LLVM inlines this small callee; numba's reference-count helpers, linked into every library that
    touches an array, are the copies that stay.)"""
    from numba.core.codegen import ll
    assert _caller(np.array([1.0, 2.0, 3.0])) == 6.0
    library = _caller.overloads[_caller.signatures[0]].library
    defined = [fn for fn in library._final_module.functions if not fn.is_declaration]
    assert any(fn.name.startswith("NRT_") for fn in defined), [fn.name for fn in defined]
    shared = sorted(fn.name for fn in defined if fn.linkage == ll.Linkage.linkonce_odr)
    assert not shared, (f"functions linked into the caller with shared (linkonce_odr) linkage: {shared}; "
                        "cvt_sim.kernel._bind_linked_code_locally is not in effect for this numba")


def _run_stepper(cache_dir, tmp_path) -> dict:
    script = tmp_path / "stepper.py"
    script.write_text(_STEPPER)
    env = dict(os.environ, NUMBA_CACHE_DIR=str(cache_dir), CVT_SIM_CACHE_DIR="off")
    try:
        done = subprocess.run([sys.executable, str(script), str(N_STEPS)], env=env, capture_output=True,
                              text=True, timeout=COLD_COMPILE_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        pytest.fail(f"the stepper (numba cache {cache_dir}) did not finish in {COLD_COMPILE_TIMEOUT_S:.0f} s")
    assert done.returncode == 0, f"the stepper failed (numba cache {cache_dir}):\n{done.stderr[-3000:]}"
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.mark.slow
def test_fresh_compile_cached_load_and_this_process_give_the_same_bits(tmp_path, settled_physical):
    cache = tmp_path / "numba"
    fresh = _run_stepper(cache, tmp_path)       # compiles every kernel function, writes the cache
    cached = _run_stepper(cache, tmp_path)      # loads them all from it
    namespace: dict = {}
    exec(compile(_STEPPER, "stepper", "exec"), namespace)
    here = namespace["digests"](N_STEPS, settled_physical[1])
    assert set(fresh) == {"settled", *INTEGRATORS}
    differ = [k for k in fresh if not (fresh[k] == cached[k] == here[k])]
    assert not differ, ("bits differ between a fresh compile, the cache it wrote and this process for: "
                        + ", ".join(f"{k} ({fresh[k][:10]} / {cached[k][:10]} / {here[k][:10]})" for k in differ))
