"""The stepping loop of ``sim_node``: it owns the simulator and runs the timing modes.

The ROS executor (another thread) only records commands and requests here (:class:`CommandBook`,
:meth:`Plant.request_reset`, ``paused``, ``ready_ns``); this loop applies them between periods, so a
command flood or a slow subscriber never touches the model mid-step.  What leaves the loop goes
through an :class:`Outlet` the node provides (messages, diagnostics), so the loop is ROS-free and
tested with a stand-in (``tests/unit/test_plant_stepper.py``).

Modes: ``realtime`` (simulated time follows the wall clock, :class:`~.pacing.Pacer`), ``fast`` (as fast as
possible), ``lockstep`` (period k is published, then the loop waits for ``cmd/ready`` stamped t_k).
"""
from __future__ import annotations

import math
import threading
import time
from typing import Callable, Protocol

from .commands import apply_to_inputs, CommandBook, stale_text
from .pacing import Pacer
from .settings import LIMIT_PARAMS, steps_per_period

REPUBLISH_FRACTION = 0.5      # lockstep: re-publish the waiting period's outputs after half the ready timeout
WAIT_SLICE_S = 0.05            # lockstep / pause waits in slices this long (stop, services, diagnostics)
SERVICE_WAIT_S = 30.0          # a reset request is answered within this (the loop handles it between periods)
STEP_LIMIT_RECHECK_MIN_WALL_S = 1.0   # at most one step-limit recheck per wall second (an eigenvalue solve)
PRESSURE_FLOOR_PA = 1e4        # relative-change reference floor for the step-limit recheck
NS_PER_S = 1_000_000_000
PROGRESS_LOG_S = 3.0           # start-up: a progress line at most this often while building the simulator


def stamp_ns(t: float) -> int:
    """Simulated time to integer nanoseconds, rounded (the contract's stamp rule, cvt_msgs_py.convert.stamp_ns)."""
    return int(round(t * NS_PER_S))


class Outlet(Protocol):
    def publish(self) -> None: ...                         # every output due at the loop's current tick

    def diagnostics(self, force: bool) -> None: ...        # a /diagnostics record when due (or now)

    def handoff(self) -> None: ...                         # give what is built to the writer (before a wait)


class Plant:
    """The simulator, its commands and the timing loop.  ``p``: the node's parameter values (live)."""

    def __init__(self, built, p: dict, stop, log):
        self.cfg, self.sim, self.steps_per_period = built.cfg, built.sim, built.steps_per_period
        self.period = built.period
        self.settled, self.initial_inputs = built.settled, built.initial_inputs
        self.p, self.stop, self.log = p, stop, log
        self.commands = CommandBook(log)
        self.pacer = Pacer(self.period)
        self.k = 0
        self.fault: str | None = None
        self.paused = False
        self.ready_ns: int | None = None
        self.ready_event = threading.Event()
        self.mode_changed = False
        self.ready_timeouts = 0
        self.step_limit_violations = 0
        self.step_limit_rechecks = 0
        # run first in a worker thread the loop starts (the node sets its scheduling's release_worker)
        self.release_worker: Callable[[], None] = lambda: None
        self.step_limit_s = float(self.sim.limit.dt_limit_s[self.sim.integrator.name]) if self.sim.limit else math.nan
        self.waiting_since: float | None = None
        self.stepping_wall_s = 0.0         # wall time spent in the core's advance (the rest: ROS, waits)
        self.stepping_cpu_s = 0.0          # CPU time of this thread in advance (a loaded machine preempts)
        self.window_start: tuple[float, float, int] = (time.monotonic(), self.sim.state.t, 0)
        self._reset_req: threading.Event | None = None
        self._lock = threading.Lock()
        self._checked_pressures = (self.sim.inputs.primary_pressure_Pa, self.sim.inputs.secondary_pressure_Pa)
        self._last_recheck_wall = -math.inf
        self._recheck: dict | None = None      # the step-limit recheck running on its worker thread
        self._published_k: int | None = None
        self._timeout_counted = False
        self._next_republish = 0.0
        # the wiring's: offers every command sample received so far (in arrival order) and returns how many;
        # the loop calls it at each period's start and while it waits (sim_node: its polled subscriptions)
        self.take_commands: Callable[[], int] = lambda: 0

    # ---- requests (executor thread; the commands from whichever thread takes them) ----------
    def offer(self, name: str, value: float) -> bool:
        return self.commands.offer(name, value, self.sim.state.t, tuple(self.p[LIMIT_PARAMS[name]]),
                                   LIMIT_PARAMS[name])

    def offer_actuators(self, values) -> int:
        return self.commands.offer_all(values, self.sim.state.t, {n: tuple(self.p[q]) for n, q in LIMIT_PARAMS.items()},
                                       LIMIT_PARAMS)

    def on_ready(self, ns: int) -> None:
        self.ready_ns = ns
        self.ready_event.set()

    def set_paused(self, paused: bool) -> None:
        self.paused = paused
        self.ready_event.set()          # wake a lockstep wait so the loop sees it

    def on_mode_changed(self) -> None:
        self.mode_changed = True
        self.ready_event.set()

    def request_reset(self, wait_s: float = SERVICE_WAIT_S) -> bool:
        ev = threading.Event()
        with self._lock:
            self._reset_req = ev
        return ev.wait(wait_s)

    # ---- the loop's parts ----------------------------------------------------------------
    def set_fault(self, cause: str, out: Outlet) -> None:
        if self.fault is None:
            self.fault = cause
            self.log.error(f"stepping stopped: {cause}; the node keeps serving, call ~/reset to recover")
            out.diagnostics(True)

    def _anchor(self) -> None:
        self.pacer.anchor(self.sim.state.t)

    def restart_window(self) -> None:
        """The real-time factor of diagnostics counts from here (after a pause, reset or mode change)."""
        self.window_start = (time.monotonic(), self.sim.state.t, self.pacer.late.reanchors)

    def _handle_requests(self) -> bool:
        """Reset if requested; True when the loop must restart the period (state replaced)."""
        with self._lock:
            ev, self._reset_req = self._reset_req, None
        if ev is None:
            return False
        self.sim.inputs = self.initial_inputs.copy()
        self.sim.reset(self.settled)
        self.commands.clear()
        self.k = 0
        self.fault = None
        self._published_k = None
        self.ready_ns = None
        self._anchor()
        self.restart_window()
        self.log.info("reset to the settled initial state")
        ev.set()
        return True

    def apply_commands(self) -> None:
        self.take_commands()
        p = self.p
        a = self.commands.take(self.sim.state.t, p["command_timeout"], p["safe_action"])
        if a.became_stale:
            self.log.warning(stale_text(a.age_s, p["command_timeout"], p["safe_action"]))
        elif a.became_fresh:
            self.log.info("fresh commands: leaving the safe state")
        apply_to_inputs(self.sim.inputs, a.values, p["primary_mode"], p["primary_speed"])
        self._maybe_recheck_step_limit()

    def _maybe_recheck_step_limit(self) -> None:
        """After a large pressure change, the step limit at the new inputs: an eigenvalue problem of seconds on a
        loaded machine, so it runs on a worker thread from a copy of the state (the loop neither waits for it
        nor is delayed in stopping); its result is taken at a later period."""
        self._take_recheck()
        frac = self.p["step_limit_recheck"]
        if frac <= 0 or self._recheck is not None:
            return
        inp = self.sim.inputs
        now_p = (inp.primary_pressure_Pa, inp.secondary_pressure_Pa)
        change = max(abs(a - b) / max(abs(b), PRESSURE_FLOOR_PA) for a, b in zip(now_p, self._checked_pressures))
        if change <= frac or time.monotonic() - self._last_recheck_wall < STEP_LIMIT_RECHECK_MIN_WALL_S:
            return
        self._last_recheck_wall = time.monotonic()
        self._checked_pressures = now_p
        from ...steplimit import step_limit
        sim, state, inputs, method = self.sim, self.sim.state.copy(), inp.copy(), self.sim.integrator.name
        job: dict = {"pressures": now_p}
        release = self.release_worker

        def work() -> None:
            release()          # not at the stepping thread's CPU and priority, which it inherits
            try:               # (step_limit's eigenvalue solve runs on one BLAS thread)
                job["limit"] = float(step_limit(sim.model, state, inputs, methods=(method,)).dt_limit_s[method])
            except Exception as exc:          # the check must never take the plant down
                job["error"] = exc
        job["thread"] = threading.Thread(target=work, name="step-limit-recheck", daemon=True)
        self._recheck = job
        job["thread"].start()

    def _take_recheck(self) -> None:
        job = self._recheck
        if job is None or job["thread"].is_alive():
            return
        self._recheck = None
        if "error" in job:
            self.log.warning(f"step-limit recheck failed: {job['error']}")
            return
        self.step_limit_s = job["limit"]
        self.step_limit_rechecks += 1
        if self.sim.dt > self.step_limit_s:
            p0, p1 = job["pressures"]
            self.step_limit_violations += 1
            self.log.warning(f"step limit violated after a command change: dt = {self.sim.dt:.4g} s is above the "
                             f"limit {self.step_limit_s:.4g} s at the inputs p = {p0:.4g}, {p1:.4g} Pa; the run may "
                             "diverge - lower the pressures or restart with a smaller dt")

    def _wait(self, seconds: float, out: Outlet) -> None:
        out.handoff()
        self.stop.event.wait(seconds)

    def waiting_s(self) -> float | None:
        if self.p["mode"] != "lockstep" or self.waiting_since is None:
            return None
        return time.monotonic() - self.waiting_since

    def _wait_ready(self, out: Outlet) -> bool:
        """Lockstep: wait for cmd/ready stamped with this period's time; False to re-run the loop."""
        want = stamp_ns(self.sim.state.t)
        if self.waiting_since is None:
            self.waiting_since = time.monotonic()
            self._timeout_counted = False
            self._next_republish = REPUBLISH_FRACTION * self.p["ready_timeout"]
        while not self.stop:
            if self.ready_ns == want:
                self.waiting_since = None
                return True
            if self._handle_requests() or self.mode_changed or self.paused:
                return False
            waited = time.monotonic() - self.waiting_since
            if waited > self._next_republish:
                # a controller that joined late (or lost a sample) gets this period's outputs again, same
                # stamp and content; controllers answer each stamp once
                self._next_republish += self.p["ready_timeout"]
                out.publish()
            if waited > self.p["ready_timeout"] and not self._timeout_counted:
                self._timeout_counted = True
                self.ready_timeouts += 1
                self.log.warning(f"lockstep: no cmd/ready for t = {self.sim.state.t:.6f} s within "
                                 f"{self.p['ready_timeout']:g} s; the plant stays paused")
                out.diagnostics(True)
            out.diagnostics(False)
            out.handoff()
            self.take_commands()
            self.ready_event.wait(WAIT_SLICE_S)
            self.ready_event.clear()
        return False

    def _publish_now(self, out: Outlet) -> None:
        out.publish()
        self._published_k = self.k

    def run(self, out: Outlet, on_start=None) -> None:
        """The loop, until the stop flag is set.  ``on_start()`` runs after the first publication and after a mode
        change (scheduling), before the realtime clock is anchored."""
        from ...simulate import SimulationDiverged
        self._publish_now(out)
        if on_start is not None:
            on_start()
        # the clock starts after the start-up actions (gc freeze, pinning, mlockall: up to a few hundred ms), which
        # are no lateness of the plant
        self._anchor()
        self.restart_window()
        while not self.stop:
            if self._handle_requests():
                self._publish_now(out)
                continue
            if self.mode_changed:
                self.mode_changed = False
                if on_start is not None:
                    on_start()
                self._anchor()
                self.restart_window()
            out.diagnostics(False)
            if self.fault or self.paused:
                self.waiting_since = None
                self.take_commands()
                self._wait(WAIT_SLICE_S, out)
                self._anchor()
                self.restart_window()
                continue
            mode = self.p["mode"]
            if mode == "lockstep":
                if self._published_k != self.k:
                    self._publish_now(out)
                if not self._wait_ready(out):
                    continue
            self.apply_commands()
            out.handoff()
            w, c = time.perf_counter(), time.thread_time()
            try:
                self.sim.advance(self.steps_per_period)
            except SimulationDiverged as exc:
                self.set_fault(" ".join(str(exc).split()), out)
                continue
            except Exception as exc:          # never die with the model: report and keep serving
                self.set_fault(f"{type(exc).__name__}: {exc}", out)
                continue
            self.stepping_wall_s += time.perf_counter() - w
            self.stepping_cpu_s += time.thread_time() - c
            self.k += 1
            if mode != "lockstep":
                self._publish_now(out)
            if mode == "realtime":
                sleep = self.pacer.after_period(self.sim.state.t)
                if sleep > 0:
                    self._wait(sleep, out)


class StartupProgress:
    """A progress line at most every ``PROGRESS_LOG_S`` while the simulator is built (a first start compiles
    and settles for a while; the user sees that it does)."""

    def __init__(self, log):
        self.log, self.frac, self.next = log, None, PROGRESS_LOG_S

    def settling(self, frac: float) -> None:       # the core's settle progress (0..1), from the build thread
        self.frac = frac

    def waited(self, elapsed: float) -> None:      # from the waiting main thread
        if elapsed >= self.next:
            self.next += PROGRESS_LOG_S
            what = "compiling or loading the kernel, step limit" if self.frac is None else \
                f"settling {100 * self.frac:.0f} %"
            self.log.info(f"starting: {elapsed:.0f} s ({what})")


class Built:
    """A simulator ready for the loop: configuration, simulator, settled state, initial inputs, period."""

    def __init__(self, cfg, sim, steps: int, settled, initial_inputs, from_cache: bool):
        self.cfg, self.sim, self.steps_per_period = cfg, sim, steps
        self.period = steps * sim.dt
        self.settled, self.initial_inputs, self.from_cache = settled, initial_inputs, from_cache


def build(p: dict, log, progress=None) -> Built:
    """The simulator of the node's parameters: the settled state from the cache when it holds this
    configuration's (:mod:`cvt_sim.cache`), else wrapped and settled (and cached).  The pulley angles start
    at 0 (they are bookkeeping: no force depends on them), so joint positions read from 0 after a reset too.
    Raises ``StartupError`` naming the problem."""
    from ... import cache
    from ...initial import WrapError
    from ...params import ConfigError, load_config, parse_set_args
    from ...simulate import SimulationDiverged, Simulator
    from ...steplimit import StepTooLargeError
    from .paramspec import StartupError
    try:
        cfg = load_config(p["config"], parse_set_args(list(p["overrides"])))
        ratio, method = p["ratio"] or None, p["method"] or None
        sim, from_cache = cache.settled_simulator(cfg, ratio=ratio, method=method, progress=progress,
                                                  log=log.info)
        period = p["control_period"]
        n = steps_per_period(period, sim.dt, p["dt"])
        # same model, state and inputs; a step that divides the period exactly, checked against the limit
        sim = Simulator(sim.model, sim.state, sim.inputs, sim.integrator, period / n, sim.limit)
    except (ConfigError, WrapError, StepTooLargeError, SimulationDiverged, ValueError) as exc:
        raise StartupError(" ".join(str(exc).split())) from None
    settled = sim.state.copy()
    inputs = sim.inputs.copy()
    inputs.primary_mode = p["primary_mode"]
    if p["primary_speed"] > 0:
        inputs.primary_speed_rad_per_s = p["primary_speed"]
    inputs.primary_torque_Nm = 0.0      # no torque until commanded (also the safe action)
    inputs.load_torque_Nm = 0.0
    # the way ~/reset starts (Plant._handle_requests): the outputs of the first status are those of the inputs in
    # effect, not of the settling's (its applied torques and powers had shown a load the plant did not have)
    sim.inputs = inputs.copy()
    sim.reset(settled)
    sim.load_compiled()                 # not in the first period (realtime: it was 80-90 ms late by it)
    return Built(cfg, sim, n, settled, inputs, from_cache)
