"""``cvt-sim fmu bench``: the cost of the FMI layer against ``Simulator.advance`` on the same run.

Both sides run in this process, from the same settled state, with the same plant step and the same inputs,
one communication step at a time (default 1 ms, the ROS node's control period):

* direct: set the four inputs on ``sim.inputs``, ``sim.advance(n)``, ``sim.fill_record(buf)`` -- what a Python
  master calling the core does;
* FMU, driven by fmpy (an independent master): ``fmi3SetFloat64`` of the inputs, ``fmi3DoStep``,
  ``fmi3GetFloat64`` of every output.

The timed blocks alternate (direct, FMU, direct, ...) so that the load of a shared machine falls on both alike;
the overhead is the median over the pairs of the FMU block's time over the direct one's, minus one (wall time;
CPU time beside it), and the FMI layer's cost the median difference per communication step.
"""
from __future__ import annotations

import json
import math
import os
import shutil
import statistics
import time
from pathlib import Path

import numpy as np

BENCH_BLOCKS = 40           # timed blocks per side, in pairs (direct, FMU / FMU, direct alternately)
BENCH_BLOCK_SIM_S = 0.025   # simulated time per block (25 communication steps at 1 ms): short blocks, so that the
                            # two of a pair see the same load on a shared machine
WARM_STEPS = 20             # communication steps before timing (first-call costs, the plant-step choice)


def _direct_simulator(data: Path, dt: float, start_u):
    """The FMU's plant built with the core's API from the FMU's own data (configuration, overrides, state)."""
    from ..model import ChainModel, ChainState, Inputs
    from ..params import load_config
    from ..simulate import Simulator
    from .plant import CONFIG_FILE, META_FILE, STATE_FILE
    meta = json.loads((data / META_FILE).read_text(encoding="utf-8"))
    cfg = load_config(data / CONFIG_FILE, meta["overrides"])
    state = ChainState.load(data / STATE_FILE, ChainModel.from_config(cfg))
    sim = Simulator.from_config(cfg, settled=state, inputs=Inputs(np.asarray(start_u)))
    return Simulator(sim.model, sim.state, sim.inputs, sim.integrator, dt, sim.limit)


def measure_overhead(fmu_path: str | Path, *, step_s: float = 1e-3, blocks: int = BENCH_BLOCKS,
                     block_sim_s: float = BENCH_BLOCK_SIM_S) -> dict:
    """Wall and CPU time per communication step, direct and through the FMU; overhead = FMU / direct - 1."""
    from fmpy import extract, read_model_description
    from fmpy.fmi3 import FMU3Slave
    from .plant import DATA_DIR, PLANT_STEP_OUTPUT
    md = read_model_description(str(fmu_path))
    unzip = extract(str(fmu_path))
    try:
        mv = md.modelVariables
        ins = [v for v in mv if v.causality == "input"]
        outs = [v for v in mv if v.causality == "output"]
        in_vr, in_val = [v.valueReference for v in ins], [float(v.start) for v in ins]
        out_vr = [v.valueReference for v in outs]
        step_vr = next(v.valueReference for v in outs if v.name == PLANT_STEP_OUTPUT)
        fmu = FMU3Slave(guid=md.guid, unzipDirectory=unzip, modelIdentifier=md.coSimulation.modelIdentifier,
                        instanceName="bench")
        fmu.instantiate()
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        t = 0.0
        for _ in range(WARM_STEPS):
            fmu.setFloat64(in_vr, in_val)
            fmu.doStep(t, step_s)
            fmu.getFloat64(out_vr)
            t += step_s
        dt = fmu.getFloat64([step_vr])[0]
        n = round(step_s / dt)
        from ..simulate import SCALAR_RECORD_FIELDS
        sim = _direct_simulator(Path(unzip) / "resources" / DATA_DIR, dt, _start_u(Path(unzip), ins, in_val))
        names = [v.name for v in ins]
        buf = np.empty(len(SCALAR_RECORD_FIELDS))
        for _ in range(WARM_STEPS):
            sim.advance(n)
            sim.fill_record(buf)
        k = max(1, int(round(block_sim_s / step_s)))
        inp = sim.inputs

        def direct_block():
            for _ in range(k):
                for name, x in zip(names, in_val):
                    setattr(inp, name, x)
                sim.advance(n)
                sim.fill_record(buf)

        def fmu_block():
            nonlocal t
            for _ in range(k):
                fmu.setFloat64(in_vr, in_val)
                fmu.doStep(t, step_s)
                fmu.getFloat64(out_vr)
                t += step_s

        res = {"direct": {"wall": [], "cpu": []}, "fmu": {"wall": [], "cpu": []}}
        load0 = os.getloadavg()
        for b in range(blocks):
            # ABBA order: a drift of the machine's load within a pair falls on both sides alike
            for side, fn in ((("direct", direct_block), ("fmu", fmu_block)) if b % 2 == 0 else
                             (("fmu", fmu_block), ("direct", direct_block))):
                w0, c0 = time.perf_counter(), time.process_time()
                fn()
                res[side]["wall"].append((time.perf_counter() - w0) / k)
                res[side]["cpu"].append((time.process_time() - c0) / k)
        load1 = os.getloadavg()
        fmu.terminate()
        fmu.freeInstance()
    finally:
        shutil.rmtree(unzip, ignore_errors=True)
    med = {side: {m: statistics.median(v) for m, v in d.items()} for side, d in res.items()}
    ratio = {m: statistics.median(f / d for f, d in zip(res["fmu"][m], res["direct"][m])) - 1.0
             for m in ("wall", "cpu")}
    layer = {m: statistics.median(f - d for f, d in zip(res["fmu"][m], res["direct"][m])) for m in ("wall", "cpu")}
    # the least-disturbed block of each side: on a loaded machine the minimum is the steadier estimator
    best = {m: min(res["fmu"][m]) / min(res["direct"][m]) - 1.0 for m in ("wall", "cpu")}
    return {
        "fmu": str(fmu_path), "communication_step_s": step_s, "plant_step_s": dt, "plant_steps_per_step": n,
        "outputs": len(out_vr), "inputs": len(in_vr), "blocks": blocks, "steps_per_block": k,
        "direct_wall_s_per_step": med["direct"]["wall"], "fmu_wall_s_per_step": med["fmu"]["wall"],
        "direct_cpu_s_per_step": med["direct"]["cpu"], "fmu_cpu_s_per_step": med["fmu"]["cpu"],
        "overhead_wall": ratio["wall"], "overhead_cpu": ratio["cpu"],
        "overhead_wall_best": best["wall"], "overhead_cpu_best": best["cpu"],
        "direct_wall_s_per_step_best": min(res["direct"]["wall"]), "fmu_wall_s_per_step_best": min(res["fmu"]["wall"]),
        "fmi_layer_wall_s_per_step": layer["wall"], "fmi_layer_cpu_s_per_step": layer["cpu"],
        "blocks_s_per_step": res, "load_average": [load0, load1], "cpus": os.cpu_count(),
    }


def _start_u(unzip: Path, ins, in_val):
    """The settled inputs of the export with the FMU's input start values applied (as the FMU starts)."""
    from ..model import Inputs
    from .plant import DATA_DIR, META_FILE
    meta = json.loads((unzip / "resources" / DATA_DIR / META_FILE).read_text(encoding="utf-8"))
    x = Inputs(np.asarray(meta["settled_inputs"], dtype=float))
    for v, val in zip(ins, in_val):
        setattr(x, v.name, val)
    return x.u


def print_report(r: dict) -> None:
    ms = 1e3
    print(f"cvt-sim fmu bench: {r['fmu']}")
    print(f"  communication step {r['communication_step_s']:g} s = {r['plant_steps_per_step']} plant steps of "
          f"{r['plant_step_s']:.4g} s; {r['inputs']} inputs set and {r['outputs']} outputs read every step")
    print(f"  direct (Simulator.advance + fill_record): {r['direct_wall_s_per_step'] * ms:.4f} ms wall, "
          f"{r['direct_cpu_s_per_step'] * ms:.4f} ms CPU per step")
    print(f"  through the FMU (fmpy, FMI 3.0):          {r['fmu_wall_s_per_step'] * ms:.4f} ms wall, "
          f"{r['fmu_cpu_s_per_step'] * ms:.4f} ms CPU per step")
    print(f"  FMI layer: {r['fmi_layer_wall_s_per_step'] * 1e6:.1f} us wall ({r['fmi_layer_cpu_s_per_step'] * 1e6:.1f} "
          f"us CPU) per step, overhead "
          f"{100 * r['overhead_wall']:.1f} % wall ({100 * r['overhead_cpu']:.1f} % CPU); goal < 10 %: "
          f"{'met' if r['overhead_wall'] < 0.10 else 'NOT met'}")
    print(f"  fastest block of each side: {r['direct_wall_s_per_step_best'] * ms:.4f} ms direct, "
          f"{r['fmu_wall_s_per_step_best'] * ms:.4f} ms FMU: overhead {100 * r['overhead_wall_best']:.1f} % wall "
          f"({100 * r['overhead_cpu_best']:.1f} % CPU)")
    la = r["load_average"]
    print(f"  medians over {r['blocks']} pairs of blocks of {r['steps_per_block']} steps; load average "
          f"{la[0][0]:.2f} -> {la[1][0]:.2f} on {r['cpus']} CPUs")
    if not all(math.isfinite(v) for v in (r["overhead_wall"], r["overhead_cpu"])):
        print("  (a timing was zero: run longer blocks)")
