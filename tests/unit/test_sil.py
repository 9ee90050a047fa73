"""Software in the loop without ROS (``cvt-sim run --scenario``): the mock TCU's law on the plant, one process.

* the law is the code ``tcu_node`` runs (``cvt_sim.tcu.TcuLaw``, imported there);
* deterministic: two runs give bit-identical traces;
* on the shipped parameters, the ``ratio_step`` scenario is tracked (the figures of the ROS
  lockstep test, ``tests/ros/test_tcu.py``, offline).
"""
from __future__ import annotations

import numpy as np
import pytest

from cvt_sim.model import ChainState, Inputs
from cvt_sim.params import load_config
from cvt_sim.scenario import load_scenario
from cvt_sim.sil import run_scenario, tcu_parameters
from cvt_sim.simulate import Simulator

pytestmark = pytest.mark.slow

RATIO_TOL = 0.02            # as the ROS lockstep test: steady-state tracking within 2 %
GROSS_SLIP_TOL = 0.05       # speed ratio within 5 % of the geometric ratio
# hold windows of configs/scenarios/ratio_step.yaml (tests/ros/test_tcu.py uses the same)
WINDOWS = ((4.5, 6.5, 1.3), (16.5, 18.5, 0.8))


@pytest.fixture(scope="module")
def settled():
    cfg = load_config("physical_involute")
    sim = Simulator.from_config(cfg)
    return cfg, sim


def _fresh(sim):
    return Simulator(sim.model, ChainState(sim.model.n, sim.state.y, sim.state.mode), Inputs(sim.inputs.u),
                     sim.integrator, sim.dt, sim.limit)


def test_tcu_node_runs_the_same_law():
    import inspect

    from cvt_sim.ros import tcu_node
    from cvt_sim.tcu import TcuLaw
    src = inspect.getsource(tcu_node)
    assert "from ..tcu import TcuLaw" in src and "self.law.update(" in src
    assert "RatioController(" not in src           # no second copy of the control law in the node
    assert TcuLaw.update.__module__ == "cvt_sim.tcu"


def test_sil_is_deterministic(settled, bit_equal):
    cfg, sim = settled
    sc = load_scenario("ratio_step")
    a = run_scenario(cfg, sc, tcu_parameters(), duration_s=0.3, sim=_fresh(sim))
    b = run_scenario(cfg, sc, tcu_parameters(), duration_s=0.3, sim=_fresh(sim))
    assert set(a.series) == set(b.series)
    for k in a.series:
        assert bit_equal(a.series[k], b.series[k]), k


def test_ratio_step_is_followed_and_held_offline(settled):
    cfg, sim = settled
    res = run_scenario(cfg, load_scenario("ratio_step"), tcu_parameters(), sim=_fresh(sim))
    s = res.series
    for t0, t1, target in WINDOWS:
        w = (s["t"] >= t0) & (s["t"] < t1)
        err = np.abs(s["ratio_geometric"][w] / target - 1.0)
        assert np.max(err) <= RATIO_TOL, f"{t0}-{t1} s: ratio {s['ratio_geometric'][w].min():.4f}-" \
                                         f"{s['ratio_geometric'][w].max():.4f} against {target}"
    late = s["t"] >= 1.0
    slip = np.abs(s["ratio_speed"][late] / s["ratio_geometric"][late] - 1.0)
    assert np.max(slip) <= GROSS_SLIP_TOL



def test_shift_figures_judge_only_the_events_a_run_reached():
    """A run shortened (``--duration``) or interrupted before the kickdown lists no kickdown: an event after the
    run's end has no samples, which read as settled in 0 s."""
    from cvt_sim.sil import shift_figures
    sc = load_scenario("kickdown")
    t = np.arange(0.0, 2.5, 1e-3)
    r = np.interp(t, sc.times_s, [row[sc.channels.index("ratio")] for row in sc.values])
    fig = shift_figures({"t": t, "ratio_setpoint": r, "ratio_measured": r, "ratio_geometric": r, "ratio_speed": r}, sc)
    assert fig.ratio_steps == () and fig.torque_steps == (), fig
    assert all(ramp["t_s"] < t[-1] for ramp in fig.ramps), fig.ramps
