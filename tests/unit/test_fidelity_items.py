"""Review items of the fidelity issue: RK4 bound per damping ratio, energy entries, accuracy bench document."""
from __future__ import annotations

import json
import math

import pytest

from cvt_sim.cli import main
from cvt_sim.integrators import RK4_IMAGINARY_AXIS_BOUND, rk4_stable_h_omega
from cvt_sim.model import ChainModel, Inputs
from cvt_sim.simulate import Simulator

RK4_BOUND_ABS_TOL = 1e-3     # the quoted boundary values are given to three digits
# RK4 at its limit over 2000 steps: the balance residual is the method's local error, far below the
# 1e-3 of the input work that semi-implicit Euler's modified-energy oscillation reaches
RK4_NUMERICAL_REL_TOL = 1e-4
BALANCE_STEPS = 2000
CHUNK_TEST_DT_S = 2.0e-5     # below both limits (2.36e-5 / 3.95e-5 s); no step-limit computation needed


def _rk4_amp(z: complex) -> float:
    return abs(1 + z + z * z / 2 + z ** 3 / 6 + z ** 4 / 24)


def test_rk4_bound_is_the_exact_stability_boundary():
    assert rk4_stable_h_omega(0.0) == RK4_IMAGINARY_AXIS_BOUND
    assert rk4_stable_h_omega(0.5) == pytest.approx(2.62, abs=5e-3)      # issue: 2.83 falls to 2.62
    assert rk4_stable_h_omega(1.0) == pytest.approx(2.7853, abs=RK4_BOUND_ABS_TOL)   # real axis
    for zeta in (0.05, 0.3, 0.5, 0.8):
        x = rk4_stable_h_omega(zeta)
        d = complex(-zeta, math.sqrt(1 - zeta * zeta))
        assert _rk4_amp((x - 1e-6) * d) <= 1.0 < _rk4_amp((x + 1e-6) * d)


@pytest.mark.parametrize("method", ["rk4", "linear_implicit"])
def test_power_balance_closes_with_the_numerical_entry(settled_physical, method):
    cfg, st = settled_physical
    sim = Simulator.from_config(cfg, settled=st, method=method)
    e0 = sim.outputs().energy_J
    sim.advance(BALANCE_STEPS)
    e = sim.outputs().energy_J
    work = (e["E_in"] + e["E_pressure"] - e["E_out"] - e["E_friction"] - e["E_damp_joint"]
            - e["E_damp_contact"] - e["E_bearing"] - e["E_sheave"])
    d_mech = e["E_kin"] + e["E_pot"] - e0["E_kin"] - e0["E_pot"]
    assert work - e["E_numerical"] == pytest.approx(d_mech, abs=1e-9 * e["E_in"] + 1e-12)
    assert e0["E_numerical"] == 0.0
    if method == "rk4":
        assert abs(e["E_numerical"]) < RK4_NUMERICAL_REL_TOL * e["E_in"]
    else:       # the implicit joints dissipate: a positive entry of its own
        assert e["E_numerical"] > RK4_NUMERICAL_REL_TOL * e["E_in"]
    assert "E_stick" in e and sim.outputs().power_W["stick"] == sim.outputs().power_W["stick"]


def test_bench_accuracy_json_reports_every_figure(capsys):
    rc = main(["bench", "--accuracy", "--json", "--method", "linear_implicit", "--burn-in", "0.002",
               "--window", "0.02"])
    assert rc == 0
    doc = json.loads(capsys.readouterr().out)
    figures = ["creep_rate_per_s", "span_tension_upper_N", "span_tension_lower_N", "slip_fraction",
               "friction_loss_W", "efficiency", "secondary_torque_Nm", "torque_ripple_rms_Nm"]
    ref = doc["reference"]
    assert ref["integrator"] == "rk4" and ref["fraction_of_limit"] == 0.5
    (run,) = doc["runs"]
    assert run["integrator"] == "linear_implicit"
    for k in figures:
        assert math.isfinite(run[k]) and math.isfinite(ref[k])
        assert k in run["errors"]
    assert set(run["span_force_order_amplitude_N"]) == {"1", "2", "3"}
    assert run["real_time_factor"] > 0 and run["real_time_factor_cpu"] > 0
    assert set(run["within_goal"]) == set(doc["goal"]["errors"])
    assert doc["settle"]["stationary"] and doc["machine"]["cpu"]


@pytest.mark.parametrize("method", ["linear_implicit_synced", "linear_implicit_stick", "linear_implicit_2",
                                    "linear_implicit_2d"])
def test_new_integrators_are_bit_identical_however_chunked(settled_physical, method):
    """The synced and second-order steps keep the previous rates in the workspace: chunking and reset must not
    matter."""
    cfg, st = settled_physical
    model = ChainModel.from_config(cfg)
    a = Simulator(model, st.copy(), Inputs.from_config(cfg), method, CHUNK_TEST_DT_S)
    a.advance(300)
    b = Simulator(model, st.copy(), Inputs.from_config(cfg), method, CHUNK_TEST_DT_S)
    for c in (1, 99, 200):
        b.advance(c)
    assert a.state.y.tobytes() == b.state.y.tobytes()
    b.reset(st)                     # drops the step history: same as a fresh simulator
    b.advance(300)
    assert a.state.y.tobytes() == b.state.y.tobytes()
