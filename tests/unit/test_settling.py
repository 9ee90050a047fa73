"""Settling ends at a stationary state by a stated criterion, and says how long it took."""
from __future__ import annotations

import numpy as np
import pytest

from cvt_sim.params import load_config
from cvt_sim.simulate import SPAN_TENSION_FLOOR_N, Simulator, _steady, settle, span_tensions

CONTINUE_S = 0.1             # run on after settling with the set's own integrator
# after settling the span tensions stay within this of the settled means: the criterion's 1 % on
# 100 ms block means, plus the open-loop ratio creep (0.015 /s) and the default integrator's own
# steady state (linear-implicit tensions differ from RK4's by a few %: see README, Speed)
SETTLED_TENSION_REL_TOL = 0.05
TRANSIENT_TENSION_RATIO = 0.75  # the wrapped chain starts with unloaded joints: its spans carry less than settled
                                # (first 50 ms window 0.61 of the settled tension since the pins start at p A exactly;
                                # below 0.5 with the former per-pin pre-travel)


@pytest.fixture(scope="module")
def physical():
    cfg = load_config("physical_involute")
    return cfg, settle(cfg)


def test_physical_set_settles_to_a_stationary_state(physical):
    cfg, (state, inputs, rep) = physical
    assert rep.stationary, rep.summary()
    assert [p["phase"] for p in rep.phases] == ["primary sheave held", "both sheaves free"]
    assert rep.time_s >= cfg.initial.settle_time_s
    held = rep.phases[0]
    # the balancing pressure is read at the held phase's stationary state
    assert rep.balanced_primary_pressure_Pa == pytest.approx(
        held["held_primary_force_N"] / cfg.sheaves.piston_area_primary_m2)
    assert inputs.primary_pressure_Pa == rep.balanced_primary_pressure_Pa
    # the tensions were still rising at the start (not read during the transient)
    first = held["window_means"][0]
    assert first[0] < TRANSIENT_TENSION_RATIO * held["span_tension_upper_N"]


def test_settled_state_stays_put(physical):
    cfg, (state, inputs, rep) = physical
    sim = Simulator.from_config(cfg, settled=state, inputs=inputs)
    n = int(round(CONTINUE_S / sim.dt))
    acc = []
    for _ in range(20):
        sim.advance(n // 20)
        acc.append(span_tensions(sim.model, sim.state, sim.element_table))
    up, lo = np.mean(acc, axis=0)
    last = rep.phases[-1]
    assert up == pytest.approx(last["span_tension_upper_N"], rel=SETTLED_TENSION_REL_TOL)
    assert lo == pytest.approx(last["span_tension_lower_N"], rel=SETTLED_TENSION_REL_TOL)


def test_not_stationary_is_reported():
    cfg = load_config("thesis_involute").with_overrides({"initial.settle_time_s": 0.005,
                                                         "initial.settle_max_time_s": 0.005,
                                                         "initial.settle_window_s": 0.001})
    _, _, rep = settle(cfg)
    assert not rep.stationary
    assert "NOT stationary" in rep.summary()


def test_criterion_separates_drift_from_scatter():
    floors = np.full(3, SPAN_TENSION_FLOOR_N)
    rng = np.random.default_rng(1)
    scatter = [np.array([1000.0, 1200.0, 9000.0]) * (1 + 0.003 * rng.standard_normal(3)) for _ in range(4)]
    assert _steady(scatter, 0.01, floors)          # 0.3 % rms scatter, no drift: block means agree
    drift = [np.array([1000.0, 1200.0, 9000.0]) * (1 + 0.02 * k) for k in range(4)]
    assert not _steady(drift, 0.01, floors)        # 2 % per window drift
    assert _steady([np.array([3.0, -2.0, 0.0]), np.array([-4.0, 5.0, 0.0])] * 2, 0.01, floors)  # unloaded: floor


def test_settle_damping_key_is_optional_and_explicit():
    cfg = load_config("physical_involute")
    assert cfg.initial.settle_damping_Ns_per_m == 0.0     # dropped from the shipped sets
    c2 = cfg.with_overrides({"initial.settle_damping_Ns_per_m": 50.0})
    assert c2.initial.settle_damping_Ns_per_m == 50.0     # still accepted: extra joint damping while settling
