"""One sweep point: configuration, controlled clamping, run protocol, metrics and status.

:func:`simulate_point` is the module-level (picklable) point function that the engine ships
to Dask workers.  It never raises for a physics outcome: the row's ``status`` says

* ``ok`` -- settled, warmed up, analysed, steady over the window;
* ``not steady`` -- the metrics are there but the output speed or torque still drifted by
  more than ``protocol.steady_tolerance`` between the two window halves;
* ``diverged`` -- :class:`SimulationDiverged` while settling or running (``message`` says when);
* ``step refused`` -- the requested ``protocol.dt`` exceeds the stability limit;
* ``error`` -- the chain cannot be wrapped at the ratio, or another error (``message``).

Controlled clamping (``clamp.strategy: rule``): the secondary clamp pressure comes from
:class:`cvt_sim.control.ClampRule` (the rule ``tcu_node`` uses) on the nominal input torque and
the primary pin radius of the wrapped chain; the primary pressure is the ratio-holding
balance that settling finds against it (``Simulator.from_config``).
"""
from __future__ import annotations

import math
import time
from typing import Any, Mapping

from threadpoolctl import threadpool_limits

from ..control import ClampRule
from ..initial import WrapError, wrap_chain
from ..model import ChainModel, Inputs
from ..params import ConfigError, load_config
from ..simulate import SimulationDiverged, Simulator, simulate
from ..steplimit import StepTooLargeError
from .metrics import steadiness, window_metrics

STATUS_OK = "ok"
STATUS_NOT_STEADY = "not steady"
STATUS_DIVERGED = "diverged"
STATUS_STEP_REFUSED = "step refused"
STATUS_ERROR = "error"
STATUSES = (STATUS_OK, STATUS_NOT_STEADY, STATUS_DIVERGED, STATUS_STEP_REFUSED, STATUS_ERROR)
BLAS_THREADS = 1
ELEMENT_GROUPS = ("slip", "tensions", "polygonal")    # metric groups that need the element records


def point_config(point: Mapping[str, Any]):
    """The point's validated configuration and what the protocol derived for it.

    Returns ``(cfg, info)``; ``info`` has the nominal input torque, the load torque, the
    primary pin radius of the wrap and, with the clamp rule, the rule's secondary force.
    """
    over = dict(point["set"])
    proto = point["protocol"]
    if proto.get("settle_time_s") is not None:
        over["initial.settle_time_s"] = proto["settle_time_s"]
    cfg = load_config(point["config"], over)
    ratio = float(point["ratio"])
    omega_in = float(point["primary_speed_rad_per_s"])
    if point.get("input_torque_Nm") is not None:
        t_in = float(point["input_torque_Nm"])
        t_load = t_in * ratio                     # lossless nominal: the measured torques are reported too
    else:
        t_load = float(point["load_torque_Nm"]) if point.get("load_torque_Nm") is not None else cfg.drive.load_torque_Nm
        t_in = t_load / ratio
    derived: dict[str, Any] = {"drive.load_torque_Nm": t_load, "drive.primary_speed_rad_per_s": omega_in}
    wrap = wrap_chain(ChainModel.from_config(cfg), ratio, cfg.initial.chain_speed_m_per_s)
    r_joint = wrap.joint_radius_m[0]
    r_pin = r_joint + (cfg.chain.pulley_contact_m[1] - cfg.chain.rear_contact_m[1])
    if "initial.chain_speed_m_per_s" not in point["set"] and cfg.drive.primary_mode == "speed":
        derived["initial.chain_speed_m_per_s"] = omega_in * r_joint    # start at the speed the loop holds
    info = {"input_torque_nominal_Nm": t_in, "load_torque_set_Nm": t_load, "primary_pin_radius_m": r_pin}
    clamp = point["clamp"]
    if clamp["strategy"] == "rule":
        rule = ClampRule.from_config(cfg, safety_factor=clamp["safety_factor"], min_force_N=clamp["min_force_N"])
        derived["drive.secondary_pressure_Pa"] = rule.secondary_pressure_Pa(t_in, r_pin)
        info["clamp_rule_force_secondary_N"] = rule.secondary_force_N(t_in, r_pin)
    return cfg.with_overrides(derived), info


def simulate_point(point: Mapping[str, Any]) -> dict[str, Any]:
    """Run one point; a plain dict row (status, message, walls, protocol figures, metrics).

    Runs with one BLAS thread: the step limit (eigenvalues) and the wrap (least squares) go
    through LAPACK, whose last bits depend on the thread count, and the step sets every
    later bit.  So a point is bit-identical alone, in a serial sweep or on any worker
    (Dask's nanny also starts its workers with one BLAS thread).
    """
    with threadpool_limits(limits=BLAS_THREADS, user_api="blas"):
        return _simulate_point(point)


def _simulate_point(point: Mapping[str, Any]) -> dict[str, Any]:
    t0 = time.perf_counter()
    proto = point["protocol"]
    row: dict[str, Any] = {"point_id": point["point_id"], "status": STATUS_ERROR, "message": ""}
    stage = "configuration"
    try:
        cfg, info = point_config(point)
        row.update(info)
        stage = "settling"
        sim = Simulator.from_config(cfg, ratio=float(point["ratio"]),
                                    dt=None if proto["dt"] == "auto" else float(proto["dt"]), method=proto["method"])
        row.update({"method": sim.integrator.name, "dt_s": sim.dt,
                    "dt_limit_s": sim.limit.dt_limit_s[sim.integrator.name] if sim.limit else math.nan,
                    "primary_pressure_Pa": sim.inputs.primary_pressure_Pa,
                    "secondary_pressure_Pa": sim.inputs.secondary_pressure_Pa,
                    "setup_s": time.perf_counter() - t0})
        stage = "warm-up"
        sim.advance_time(proto["warmup_s"])
        sim.reset_accumulators()
        stage = "analysis window"
        every = max(1, int(round(proto["record_dt_s"] / sim.dt)))
        res = simulate(sim, proto["window_s"], record_every=every,
                       elements=any(g in point["metrics"] for g in ELEMENT_GROUPS))
        row.update(window_metrics(res, list(point["metrics"]), cfg.chain.pitch_m))
        row["steadiness"] = steadiness(res)
        row["record_dt_s"] = every * sim.dt
        steady = row["steadiness"] <= proto["steady_tolerance"]
        row["status"] = STATUS_OK if steady else STATUS_NOT_STEADY
        if not steady:
            row["message"] = (f"output speed/torque changed by {row['steadiness']:.3g} between the window halves "
                              f"(tolerance {proto['steady_tolerance']:g}): lengthen warmup_s")
    except SimulationDiverged as exc:
        row.update(status=STATUS_DIVERGED, message=f"{stage}: {exc}")
    except StepTooLargeError as exc:
        row.update(status=STATUS_STEP_REFUSED, message=str(exc))
    except (WrapError, ConfigError, ValueError) as exc:
        row.update(status=STATUS_ERROR, message=f"{stage}: {exc}")
    row["wall_s"] = time.perf_counter() - t0
    return row


def warm_kernel() -> None:
    """Load the compiled kernel from the numba cache in this process (once per Dask worker).

    Builds a small wrapped model and takes one step with each integrator, so every compiled
    entry point a point uses is loaded before the first point's clock starts.
    """
    from ..initial import wrapped_state
    from ..integrators import INTEGRATORS
    cfg = load_config("physical_involute")
    model = ChainModel.from_config(cfg)
    state = wrapped_state(model)
    for name in INTEGRATORS:
        sim = Simulator(model, state.copy(), Inputs.from_config(cfg), name, 1e-7)
        sim.advance(1)
