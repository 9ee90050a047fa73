"""Ratio controller and clamping rule of control.py (pure: no ROS, no kernel)."""
from __future__ import annotations

import math

import pytest

from cvt_sim.control import (ClampRule, RatioController, RatioControllerParams, secondary_clamp_force_N,
                             steady_state_thrust_ratio)
from cvt_sim.params import load_config

MU, BETA, AREA = 0.2, math.radians(11), 60e-4
DT = 1e-3
SHIFT_GAIN = 0.06            # d(ratio)/dt per unit thrust-ratio excess [1/s]: the physical set at 40 rad/s
KAPPA_HOLD = 0.9             # thrust ratio that holds every ratio in the toy plant below
TRACK_TOL = 1e-3             # the toy plant has no noise: the PI settles to well within 0.1 %


def _rule(**kw) -> ClampRule:
    return ClampRule(mu=MU, half_angle_rad=BETA, piston_area_secondary_m2=AREA, piston_area_primary_m2=AREA, **kw)


class ToyShift:
    """d r / dt = -G (kappa - kappa_hold): the integrating shift dynamics of a chain CVT, idealised."""

    def __init__(self, r=1.0):
        self.r = r

    def step(self, cmd, dt=DT):
        kappa = cmd.primary_pressure_Pa / cmd.secondary_pressure_Pa
        self.r -= SHIFT_GAIN * (kappa - KAPPA_HOLD) * dt


def _run(ctl, plant, setpoint, seconds, torque=20.0, rp=0.058):
    cmd = None
    for _ in range(int(round(seconds / DT))):
        cmd = ctl.update(DT, setpoint, plant.r, torque, rp)
        plant.step(cmd)
    return cmd


def test_thrust_ratio_table_interpolates_and_holds_its_ends():
    xs, ys = (0.8, 1.0, 1.3), (0.97, 0.92, 0.85)
    assert steady_state_thrust_ratio(0.9, xs, ys) == pytest.approx(0.945)
    assert steady_state_thrust_ratio(0.5, xs, ys) == 0.97 and steady_state_thrust_ratio(2.0, xs, ys) == 0.85
    with pytest.raises(ValueError):
        steady_state_thrust_ratio(1.0, (1.0, 0.9), (1.0, 1.0))
    with pytest.raises(ValueError):
        RatioControllerParams(thrust_ratio_ratios=(1.0, 2.0), thrust_ratio_values=(1.0,))
    with pytest.raises(ValueError):
        RatioControllerParams(pressure_min_Pa=2e6, pressure_max_Pa=1e6)


def test_steps_are_followed_without_overshoot_and_the_feedforward_error_is_integrated_out():
    ctl = RatioController(_rule(), RatioControllerParams(thrust_ratio_values=(1.0,)))   # FF off by 0.1
    plant = ToyShift()
    for target in (1.3, 0.8, 1.0):
        peak = []
        for _ in range(int(20.0 / DT)):
            cmd = ctl.update(DT, target, plant.r, 20.0, 0.058)
            plant.step(cmd)
            peak.append(plant.r)
        assert abs(plant.r - target) < TRACK_TOL, (target, plant.r)
        start = peak[0]
        over = max(peak) - target if target > start else target - min(peak)
        assert over < 0.01                   # the integral zone keeps a wound-up integrator out of large steps
    # the feed-forward says 1.0, the plant holds at 0.9: the integrator carries the difference
    assert cmd.thrust_ratio_command == pytest.approx(KAPPA_HOLD, abs=1e-3)
    assert ctl.integrator > 0.09


def test_neither_pulley_is_clamped_below_the_slip_safe_force_and_limits_hold():
    rule = _rule()
    p = RatioControllerParams(pressure_rate_Pa_per_s=1e12)
    ctl = RatioController(rule, p)
    for err in (-0.5, -0.1, 0.0, 0.1, 0.5):
        for torque in (0.0, 20.0, 100.0):
            ctl.reset()
            cmd = ctl.update(DT, 1.0 + err, 1.0, torque, 0.05)
            f_min = rule.secondary_force_N(torque, 0.05)
            assert cmd.secondary_pressure_Pa * AREA >= min(f_min, p.pressure_max_Pa * AREA) * (1 - 1e-12)
            assert cmd.primary_pressure_Pa * AREA >= min(f_min, p.pressure_max_Pa * AREA) * (1 - 1e-12) \
                or cmd.saturated
            assert p.pressure_min_Pa <= cmd.primary_pressure_Pa <= p.pressure_max_Pa
            assert p.thrust_ratio_min - 1e-12 <= cmd.thrust_ratio_command <= p.thrust_ratio_max + 1e-12 \
                or cmd.saturated
    # a ratio far above the measurement opens the primary as far as allowed: thrust ratio at its minimum
    ctl.reset()
    cmd = ctl.update(DT, 2.0, 1.0, 20.0, 0.05)
    assert cmd.thrust_ratio_command == pytest.approx(p.thrust_ratio_min) and cmd.saturated


def test_pressure_rate_limit_and_anti_windup():
    p = RatioControllerParams(pressure_rate_Pa_per_s=1e6)     # 1 MPa/s: 1 kPa per 1 ms step
    ctl = RatioController(_rule(), p)
    ctl.reset(5e5, 5e5)
    cmd = ctl.update(DT, 0.5, 1.0, 20.0, 0.05)              # wants far more primary pressure
    assert abs(cmd.primary_pressure_Pa - 5e5) <= 1e6 * DT * (1 + 1e-12) and cmd.saturated
    # an error inside the integral zone asks for more primary thrust than the pressure limit allows:
    # the integrator must not wind up while the limit holds the command ...
    pinned = RatioController(_rule(), RatioControllerParams(pressure_max_Pa=4.0e5))
    free = RatioController(_rule())
    for _ in range(1000):
        c = pinned.update(DT, 0.99, 1.0, 20.0, 0.05)
        free.update(DT, 0.99, 1.0, 20.0, 0.05)
    assert c.saturated and c.primary_pressure_Pa == 4.0e5
    assert pinned.integrator == 0.0
    assert free.integrator < -1e-3                           # ... which it does when nothing limits it


def test_same_calls_give_bit_identical_commands():
    a, b = RatioController(_rule()), RatioController(_rule())
    for k in range(500):
        args = (DT, 1.0 + 0.2 * math.sin(k / 50), 1.0 + 0.1 * math.cos(k / 30), 20.0 + k % 7, 0.05 + 1e-4 * k)
        assert a.update(*args) == b.update(*args)


def test_non_finite_inputs_are_refused():
    ctl = RatioController(_rule())
    for bad in ({"ratio_setpoint": math.nan}, {"ratio_measured": math.inf}, {"torque_Nm": math.nan}):
        kw = {"ratio_setpoint": 1.0, "ratio_measured": 1.0, "torque_Nm": 10.0, "primary_radius_m": 0.05, **bad}
        with pytest.raises(ValueError):
            ctl.update(DT, **kw)
    with pytest.raises(ValueError):
        ctl.update(0.0, 1.0, 1.0, 10.0, 0.05)


def test_clamp_rule_bound_to_the_physical_set():
    cfg = load_config("physical_involute")
    rule = ClampRule.from_config(cfg)
    f = rule.secondary_force_N(20.0, 0.058)
    assert f == pytest.approx(max(1.3 * 20.0 * math.cos(cfg.pulleys.half_angle_rad)
                                  / (2 * cfg.friction.mu_dynamic * 0.058), 2000.0))
    assert secondary_clamp_force_N(100.0, 0.05, 0.2, BETA) == pytest.approx(1.3 * 100 * math.cos(BETA) / 0.02)


RAMP_RATE = -0.3            # /s: the TCU figures' upshift ramp
RAMP_TOL_REL = 0.01         # the toy plant with the matching feed-forward tracks the ramp to well within 1 %


def test_a_ramp_gets_its_rate_feedforward_scaled_with_primary_speed():
    """kappa = kappa* - g * dr/dt * (100 rad/s / omega_p): twice the primary speed, half the extra thrust ratio;
    a setpoint step (faster than RATE_FEEDFORWARD_MAX_PER_S) gets none."""
    from cvt_sim.control import RATE_FEEDFORWARD_SPEED_REF
    q = RatioControllerParams(kp=0.0, ki_per_s=0.0, rate_feedforward_s=8.0, pressure_rate_Pa_per_s=1e15)  # no slew
    extra = {}
    for omega in (100.0, 200.0):
        ctl = RatioController(_rule(), q)
        ctl.update(DT, 1.0, 1.0, 20.0, 0.058, omega)
        cmd = ctl.update(DT, 1.0 + RAMP_RATE * DT, 1.0 + RAMP_RATE * DT, 20.0, 0.058, omega)
        extra[omega] = cmd.thrust_ratio_command - 1.0
    assert extra[100.0] == pytest.approx(-8.0 * RAMP_RATE * RATE_FEEDFORWARD_SPEED_REF / 100.0, rel=1e-9)
    assert extra[200.0] == pytest.approx(0.5 * extra[100.0], rel=1e-9)
    ctl = RatioController(_rule(), q)
    ctl.update(DT, 1.0, 1.0, 20.0, 0.058, 100.0)
    step = ctl.update(DT, 1.5, 1.5, 20.0, 0.058, 100.0)            # 500 /s between two updates: a step
    assert step.thrust_ratio_command == pytest.approx(1.0, rel=1e-12)


def test_the_rate_feedforward_lets_the_pi_track_a_ramp():
    """On the toy plant dr/dt = -G (kappa - kappa_hold) a PI alone lags a ramp by rate / (G kp); with the rate
    feed-forward g = 1 / G at the reference speed it tracks it."""
    lag = {}
    for g in (0.0, 1.0 / SHIFT_GAIN):
        ctl = RatioController(_rule(), RatioControllerParams(kp=30.0, ki_per_s=0.0, thrust_ratio_values=(KAPPA_HOLD,),
                                                             rate_feedforward_s=g))
        plant = ToyShift()
        r_set = 1.0
        for _ in range(int(1.0 / DT)):
            r_set += RAMP_RATE * DT
            plant.step(ctl.update(DT, r_set, plant.r, 20.0, 0.058, 100.0))
        lag[g] = abs(plant.r / r_set - 1.0)
    assert lag[0.0] > 5 * RAMP_TOL_REL
    assert lag[1.0 / SHIFT_GAIN] < RAMP_TOL_REL


def test_a_clamp_change_keeps_the_thrust_ratio():
    """The slew limit moves both pressures by the same fraction of their way: through a torque step (both
    clamps up, the primary further) the commanded F_p / F_s stays at its value."""
    ctl = RatioController(_rule(), RatioControllerParams(kp=0.0, ki_per_s=0.0, thrust_ratio_values=(1.2,)))
    for _ in range(50):
        ctl.update(DT, 1.0, 1.0, 20.0, 0.058)
    kappas = [ctl.update(DT, 1.0, 1.0, 80.0, 0.058).thrust_ratio_command for _ in range(200)]
    assert max(abs(k - 1.2) for k in kappas) < 1e-9
