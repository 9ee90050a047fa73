"""Clamping rules of a controlled transmission, shared by the mock TCU (``tcu_node``) and the
efficiency maps (``cvt-sim map``): one implementation, so the two cannot drift.

Pure functions of plain numbers: no ROS, no kernel. Everything drive-positive and SI.

The secondary clamp force is the usual torque-proportional rule of belt/chain CVT controllers:
the chain must transmit ``T_in / R_p`` of tangential force through ``2 μ`` faces of a V-groove
whose normal force per unit of axial clamp is ``1 / cos β``, so the least clamp that transmits
``T_in`` without gross slip is ``T_in cos β / (2 μ R_p)``, and the controller applies a safety
factor ``SF`` above it (typically 1.2–1.5).
"""
from __future__ import annotations

from bisect import bisect_left

import math
from dataclasses import dataclass

from .params import Config

DEFAULT_SAFETY_FACTOR = 1.3        # common production value for chain CVTs (1.2-1.5)
DEFAULT_MIN_CLAMP_FORCE_N = 2.0e3  # assumption: keeps the chain clamped at zero torque
TORQUE_COORDINATION_SF = 1.1       # the torque the TCU lets through while the clamps rise: what the acting clamp
                                   # carries with 10 % margin (steady state at SF 1.3 leaves 18 % headroom, so the
                                   # limit binds only while the hydraulics catch up with a torque step)


def secondary_clamp_force_N(input_torque_Nm: float, primary_radius_m: float, mu: float,
                            half_angle_rad: float, safety_factor: float = DEFAULT_SAFETY_FACTOR,
                            min_force_N: float = DEFAULT_MIN_CLAMP_FORCE_N) -> float:
    """Secondary axial clamp force ``F_s = SF · |T_in| cos β / (2 μ R_p)``, floored at ``min_force_N``.

    Parameters
    ----------
    input_torque_Nm : torque on the primary pulley [N m] (sign ignored: clamping is symmetric)
    primary_radius_m : primary running radius R_p [m], > 0
    mu : friction coefficient used for the rule (the dynamic one: the conservative choice), > 0
    half_angle_rad : sheave half-angle β [rad]
    safety_factor : SF >= 1
    min_force_N : floor [N] >= 0
    """
    if not (primary_radius_m > 0 and mu > 0 and safety_factor >= 1.0 and min_force_N >= 0):
        raise ValueError(f"clamp rule needs R_p > 0, mu > 0, SF >= 1, floor >= 0; got R_p={primary_radius_m}, "
                         f"mu={mu}, SF={safety_factor}, floor={min_force_N}")
    f = safety_factor * abs(float(input_torque_Nm)) * math.cos(half_angle_rad) / (2.0 * mu * primary_radius_m)
    return max(f, float(min_force_N))


def pressure_for_force_Pa(force_N: float, piston_area_m2: float) -> float:
    """Clamp pressure [Pa] that gives an axial force ``force_N`` on a piston of ``piston_area_m2``."""
    if not piston_area_m2 > 0:
        raise ValueError(f"piston area must be > 0, got {piston_area_m2}")
    return float(force_N) / float(piston_area_m2)


@dataclass(frozen=True)
class ClampRule:
    """The secondary clamping rule bound to one configuration's geometry and friction."""

    mu: float
    half_angle_rad: float
    piston_area_secondary_m2: float
    piston_area_primary_m2: float
    safety_factor: float = DEFAULT_SAFETY_FACTOR
    min_force_N: float = DEFAULT_MIN_CLAMP_FORCE_N

    @classmethod
    def from_config(cls, cfg: Config, *, safety_factor: float = DEFAULT_SAFETY_FACTOR,
                    min_force_N: float = DEFAULT_MIN_CLAMP_FORCE_N) -> "ClampRule":
        return cls(mu=cfg.friction.mu_dynamic, half_angle_rad=cfg.pulleys.half_angle_rad,
                   piston_area_secondary_m2=cfg.sheaves.piston_area_secondary_m2,
                   piston_area_primary_m2=cfg.sheaves.piston_area_primary_m2,
                   safety_factor=safety_factor, min_force_N=min_force_N)

    def torque_capacity_Nm(self, force_N: float, primary_radius_m: float,
                           safety_factor: float = TORQUE_COORDINATION_SF) -> float:
        """The input torque a clamp force ``force_N`` transmits with ``safety_factor`` against gross slip
        (the rule solved for the torque, without its floor)."""
        return max(0.0, float(force_N)) * 2.0 * self.mu * primary_radius_m / (
            safety_factor * math.cos(self.half_angle_rad))

    def secondary_force_N(self, input_torque_Nm: float, primary_radius_m: float) -> float:
        return secondary_clamp_force_N(input_torque_Nm, primary_radius_m, self.mu, self.half_angle_rad,
                                       self.safety_factor, self.min_force_N)

    def secondary_pressure_Pa(self, input_torque_Nm: float, primary_radius_m: float) -> float:
        return pressure_for_force_Pa(self.secondary_force_N(input_torque_Nm, primary_radius_m),
                                     self.piston_area_secondary_m2)


# ---- ratio controller (primary pressure) -----------------------------------------------------
# The ratio of a chain CVT is set by the thrust ratio kappa = F_p / F_s of the two clamp forces:
# at the steady-state thrust ratio kappa*(r) the ratio holds, a lower kappa opens the primary
# (ratio R_s / R_p rises), a higher one closes it.  The shift speed grows with |kappa - kappa*|
# and with the pulley speed, so the controller commands kappa: feed-forward kappa*(r_set) plus a
# PI on the ratio error, then F_p = kappa F_s and p_p = F_p / A_p, within pressure and rate limits.
DEFAULT_RATIO_KP = 40.0            # thrust ratio per unit ratio error: a 1 % error moves kappa by 0.4. Tuned offline
                                   # (cvt-sim run --scenario kickdown / default) on the lubricated, valve-actuated
                                   # physical set to the four TCU figures (docs "Shifting"): kp 30 lagged the default
                                   # scenario's ramp by 3.3 %, kp 70 made the hold at 2:1 (primary near 350 rad/s,
                                   # where the plant shifts fastest) oscillate
DEFAULT_RATIO_KI = 20.0            # 1/s: integral time kp/ki = 5 s; only trims the feed-forward's error
DEFAULT_INTEGRAL_ZONE = 0.03       # integrate only within this ratio error: the plant integrates itself, so an
                                   # integrator wound up during a large step would only make it overshoot
DEFAULT_THRUST_RATIO_RANGE = (0.1, 10.0)      # kappa command limits: the shift speed grows with |kappa - kappa*|;
                                              # a kickdown needs kappa near 0.1, and the valves' flow and the pressure
                                              # limit cap it (docs "Shifting"); 0.3-3 made a kickdown take 6 s
DEFAULT_RATE_FEEDFORWARD_S = 8.0              # kappa per unit setpoint rate at 100 rad/s: the 0.3 /s ramps tracked
                                              # within 3 % (a PI alone lagged by 20 %)
DEFAULT_PRESSURE_RANGE_PA = (1.0e5, 6.0e6)    # 1-60 bar, typical of CVT clamp hydraulics
DEFAULT_PRESSURE_RATE_PA_PER_S = 50.0e6       # 50 MPa/s = 25 bar in 50 ms: a fast proportional valve
RATE_FEEDFORWARD_SPEED_REF = 100.0  # rad/s: rate_feedforward is stated at this primary speed; the shift rate grows
RATE_FEEDFORWARD_SPEED_MIN = 25.0   # with the primary speed (Ide), so the feed-forward scales with ref / omega_p,
                                    # the speed floored here (a stopped primary does not shift at all)
RATE_FEEDFORWARD_MAX_PER_S = 2.0    # a setpoint moving faster than this between updates is a step, not a ramp:
                                    # no rate feed-forward (one period of a step would slam kappa to a limit)


def steady_state_thrust_ratio(ratio: float, ratios: tuple[float, ...], values: tuple[float, ...]) -> float:
    """kappa*(r) = F_p / F_s that holds ``ratio``: linear in the table, constant beyond its ends."""
    if len(ratios) != len(values) or not ratios:
        raise ValueError("thrust-ratio table needs as many ratios as values, at least one")
    if any(b <= a for a, b in zip(ratios, ratios[1:])):
        raise ValueError(f"thrust-ratio table ratios must increase, got {ratios}")
    return float(_interp(ratio, ratios, values))


def _interp(x: float, xs, ys) -> float:
    if x <= xs[0]:
        return ys[0]
    if x >= xs[-1]:
        return ys[-1]
    i = bisect_left(xs, x)               # the first node at or above x (xs[0] < x < xs[-1] here)
    w = (x - xs[i - 1]) / (xs[i] - xs[i - 1])
    return ys[i - 1] + w * (ys[i] - ys[i - 1])


@dataclass(frozen=True)
class RatioControllerParams:
    """Gains and limits of :class:`RatioController` (SI; kappa = F_p / F_s is dimensionless)."""

    kp: float = DEFAULT_RATIO_KP
    ki_per_s: float = DEFAULT_RATIO_KI
    integral_zone: float = DEFAULT_INTEGRAL_ZONE
    thrust_ratio_ratios: tuple[float, ...] = (1.0,)
    thrust_ratio_values: tuple[float, ...] = (1.0,)
    thrust_ratio_min: float = DEFAULT_THRUST_RATIO_RANGE[0]
    thrust_ratio_max: float = DEFAULT_THRUST_RATIO_RANGE[1]
    pressure_min_Pa: float = DEFAULT_PRESSURE_RANGE_PA[0]
    pressure_max_Pa: float = DEFAULT_PRESSURE_RANGE_PA[1]
    pressure_rate_Pa_per_s: float = DEFAULT_PRESSURE_RATE_PA_PER_S
    rate_feedforward_s: float = DEFAULT_RATE_FEEDFORWARD_S      # kappa per unit setpoint rate [s] at RATE_FEEDFORWARD_SPEED_REF: a ramp dr/dt
                                         # adds -value * dr/dt * ref / omega_p
    # kappa*(ratio, torque) map (cvt_sim.kappa_map.KappaMap, an object with ``at(ratio, torque)``): the
    # feed-forward when given; None = the 1-D table above
    thrust_ratio_map: object | None = None

    def __post_init__(self) -> None:
        steady_state_thrust_ratio(1.0, self.thrust_ratio_ratios, self.thrust_ratio_values)
        checks = [(self.kp >= 0, "kp >= 0"), (self.ki_per_s >= 0, "ki >= 0"), (self.integral_zone > 0, "integral_zone > 0"),
                  (0 < self.thrust_ratio_min < self.thrust_ratio_max, "0 < thrust_ratio_min < thrust_ratio_max"),
                  (0 <= self.pressure_min_Pa < self.pressure_max_Pa, "0 <= pressure_min < pressure_max"),
                  (self.pressure_rate_Pa_per_s > 0, "pressure rate limit > 0"),
                  (self.rate_feedforward_s >= 0, "rate_feedforward >= 0"),
                  (all(v > 0 for v in self.thrust_ratio_values), "thrust ratios > 0")]
        for ok, what in checks:
            if not ok:
                raise ValueError(f"ratio controller needs {what}")


@dataclass(frozen=True)
class RatioCommand:
    """One update of :class:`RatioController`: the pressures to command and how they came about."""

    primary_pressure_Pa: float
    secondary_pressure_Pa: float
    thrust_ratio_feedforward: float
    thrust_ratio_command: float
    integrator: float
    clamp_torque_Nm: float
    saturated: bool


class RatioController:
    """Clamp pressures of a ratio-controlled chain CVT: the commanded thrust ratio kappa = F_p / F_s
    comes from a PI on the ratio error (setpoint - measured) with feed-forward from the steady-state
    thrust ratio (the 1-D table kappa*(r), or the map kappa*(r, |T|) of :mod:`cvt_sim.kappa_map`, bilinear and
    clamped at its edges); the secondary gets the clamping rule's force (:class:`ClampRule`) and the primary
    kappa times that -- or, when kappa < 1, the primary gets the rule's force and the secondary 1/kappa
    times it, so neither pulley is ever clamped below the slip-safe force.

    ``update`` is a pure function of its arguments and the controller state (integrator, last
    pressures): the same sequence of calls gives bit-identical commands.  Anti-windup: the integrator
    stops while the thrust-ratio or primary-pressure limit holds the command, and outside
    ``integral_zone`` of ratio error (the shift itself is an integrator: a PI wound up during a large
    step only overshoots).
    """

    def __init__(self, rule: ClampRule, params: RatioControllerParams | None = None):
        self.rule = rule
        self.params = params or RatioControllerParams()
        self.integrator = 0.0
        self.last: tuple[float, float] | None = None
        self.last_setpoint: float | None = None

    def reset(self, primary_pressure_Pa: float | None = None, secondary_pressure_Pa: float | None = None) -> None:
        """Clear the integrator; the next update's rate limit starts from these pressures (if given)."""
        self.integrator = 0.0
        self.last_setpoint = None
        self.last = None if primary_pressure_Pa is None else (float(primary_pressure_Pa), float(secondary_pressure_Pa))

    def _limit(self, p: float, last: float | None, dt: float) -> tuple[float, bool]:
        q = self.params
        lo, hi = q.pressure_min_Pa, q.pressure_max_Pa
        if last is not None:
            step = q.pressure_rate_Pa_per_s * dt
            lo, hi = max(lo, last - step), min(hi, last + step)
            if lo > hi:              # last value outside the range: move towards it at the rate limit
                lo = hi = min(max(p, last - step), last + step)
        out = min(max(p, lo), hi)
        return out, out != p

    def update(self, dt: float, ratio_setpoint: float, ratio_measured: float, torque_Nm: float,
               primary_radius_m: float, primary_speed_rad_per_s: float | None = None) -> RatioCommand:
        """Advance by ``dt`` [s] and return the pressures.

        Parameters
        ----------
        ratio_setpoint, ratio_measured : R_secondary / R_primary [-]
        torque_Nm : input torque the clamps must transmit [N m] (sign ignored)
        primary_radius_m : primary running radius R_p [m] for the clamp rule
        primary_speed_rad_per_s : scales the setpoint-rate feed-forward (None: as at the reference speed)
        """
        q = self.params
        if not (dt > 0 and math.isfinite(dt)):
            raise ValueError(f"dt must be > 0, got {dt}")
        for name, v in (("ratio_setpoint", ratio_setpoint), ("ratio_measured", ratio_measured),
                        ("torque_Nm", torque_Nm), ("primary_radius_m", primary_radius_m)):
            if not math.isfinite(v):
                raise ValueError(f"{name} must be finite, got {v}")
        last_p, last_s = self.last if self.last is not None else (None, None)
        kff = (q.thrust_ratio_map.at(ratio_setpoint, torque_Nm) if q.thrust_ratio_map is not None
               else steady_state_thrust_ratio(ratio_setpoint, q.thrust_ratio_ratios, q.thrust_ratio_values))
        err = ratio_setpoint - ratio_measured
        # a higher ratio needs a lower primary thrust: the PI acts with a negative sign
        trial_i = self.integrator + (q.ki_per_s * err * dt if abs(err) <= q.integral_zone else 0.0)
        # setpoint-rate feed-forward: the shift is an integrator (dr/dt grows with |kappa - kappa*|), so a ramp
        # needs kappa off kappa* by its rate's worth; a PI alone would track it with a lag
        rate = 0.0 if self.last_setpoint is None else (ratio_setpoint - self.last_setpoint) / dt
        self.last_setpoint = ratio_setpoint
        speed = RATE_FEEDFORWARD_SPEED_REF if primary_speed_rad_per_s is None or not math.isfinite(primary_speed_rad_per_s) \
            else max(abs(primary_speed_rad_per_s), RATE_FEEDFORWARD_SPEED_MIN)
        ramp = (-q.rate_feedforward_s * rate * RATE_FEEDFORWARD_SPEED_REF / speed
                if abs(rate) <= RATE_FEEDFORWARD_MAX_PER_S else 0.0)
        k_raw = kff + ramp - q.kp * err - trial_i
        k_cmd = min(max(k_raw, q.thrust_ratio_min), q.thrust_ratio_max)
        # the clamping rule's force transmits the torque on either pulley (the secondary carries T r at
        # R_s = r R_p): the weaker pulley gets it, the other one kappa times more (or 1/kappa times)
        f_min = self.rule.secondary_force_N(torque_Nm, primary_radius_m)
        f_s_want = f_min if k_cmd >= 1.0 else f_min / k_cmd
        p_s_want = f_s_want / self.rule.piston_area_secondary_m2
        if last_s is not None:
            # the rate limit moves both pressures by the same fraction of their way, so the thrust ratio holds
            # through a clamp change (limiting each alone let the primary, with further to go, lag: kappa dipped
            # and the ratio shifted by 1 % on a 20 -> 80 N m step)
            p_p_want = k_cmd * f_s_want / self.rule.piston_area_primary_m2
            step = q.pressure_rate_Pa_per_s * dt
            frac = min(1.0, step / max(abs(p_s_want - last_s), 1e-300), step / max(abs(p_p_want - last_p), 1e-300))
            p_s_want = last_s + frac * (p_s_want - last_s)
        p_s, sat_s = self._limit(p_s_want, last_s, dt)
        f_s = p_s * self.rule.piston_area_secondary_m2
        want_p = k_cmd * f_s / self.rule.piston_area_primary_m2
        p_p, sat_p = self._limit(want_p, last_p, dt)
        too_high = k_raw > q.thrust_ratio_max or (sat_p and p_p < want_p)
        too_low = k_raw < q.thrust_ratio_min or (sat_p and p_p > want_p)
        d_i = trial_i - self.integrator            # > 0 lowers the commanded thrust ratio
        # conditional integration (anti-windup): only while free, or if it moves the command off the limit
        if not (too_high or too_low) or (too_high and d_i > 0) or (too_low and d_i < 0):
            self.integrator = trial_i
        held = too_high or too_low
        self.last = (p_p, p_s)
        return RatioCommand(p_p, p_s, kff, p_p * self.rule.piston_area_primary_m2 / f_s if f_s > 0 else k_cmd,
                            self.integrator, abs(float(torque_Nm)), bool(held or sat_s))
