"""``cvt-sim ros bench``'s paced core: the node's pacing rule applied to the core alone (the plant's floor)."""
from __future__ import annotations

from cvt_sim.model import ChainModel, Inputs
from cvt_sim.ros.bench import paced_core
from cvt_sim.ros.plant.pacing import OVERRUN_JITTER
from cvt_sim.simulate import Simulator

PERIOD = 1e-3
STEPS = 40                  # 40 x 25 us: well inside the linear-implicit limit of the settled physical set
SECONDS = 0.3               # a few hundred periods: enough to fill every quantile
MIN_PERIOD_FRACTION = 0.5   # at least this share of the periods real time allows (a loaded CI machine runs late)


def test_paced_core_runs_the_core_to_real_time_deadlines_and_counts_like_the_node(settled_physical):
    cfg, st = settled_physical
    sim = Simulator(ChainModel.from_config(cfg), st.copy(), Inputs.from_config(cfg), "linear_implicit_2d",
                    PERIOD / STEPS)
    t0 = sim.state.t
    r = paced_core(sim, STEPS, SECONDS)
    assert r["period_s"] == STEPS * sim.dt
    # paced, not free-running: never more periods than the wall clock allows (one warm-up period on top)
    periods_run = round((sim.state.t - t0) / r["period_s"])
    assert periods_run == r["periods"] + 1
    assert MIN_PERIOD_FRACTION * SECONDS / PERIOD <= r["periods"] <= SECONDS / PERIOD + 1
    assert 0 < r["work_p50_s"] <= r["work_p99_s"] <= r["work_p999_s"] <= r["work_max_s"]
    assert 0 <= r["work_over_period"] <= r["periods"]
    assert 0 <= r["overrun_episodes"] <= r["overruns"] <= r["periods"]
    if r["overruns"] == 0:
        assert r["max_lateness_s"] <= OVERRUN_JITTER * PERIOD
    assert (r["cpu"], r["priority"]) == (-1, 0) and "warning" not in r


def test_cpu_budget_splits_the_window_and_scales_the_rest_with_the_rate():
    from cvt_sim.ros.bench import cpu_budget
    run = {"real_time_factor": 0.9, "cpu_real_time_factor": 1.8, "process_cpu_per_wall": 0.8,
           "peer_cores": {"tcu_node": 0.3, "rerun_logger": 0.4}, "reader_cores": 0.3}
    b = cpu_budget(run, target_rtf=1.8, cores=2)
    assert b["stepping"] == 0.5                      # ran half the wall time: it shared its CPU
    assert abs(b["used"] - 1.8) < 1e-12
    assert abs(b["others"] - 1.3) < 1e-12            # everything but the stepping thread
    assert abs(b["needed"] - (1.0 + 1.3 * 2.0)) < 1e-12   # twice the rate: the rest needs twice the cores
    missing = cpu_budget({"real_time_factor": 0.9}, 1.8, 2)
    assert missing["stepping"] != missing["stepping"] and missing["needed"] != missing["needed"]   # NaN, not 0
