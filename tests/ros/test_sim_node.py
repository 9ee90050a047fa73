"""sim_node over real DDS in its own process (fast mode), driven by a client in this process.

Assertions are on simulated time and physics; wall-clock timeouts only bound the waits.
"""
from __future__ import annotations

import math
import signal
import time

import numpy as np
import pytest

from rosutil import require_ros  # noqa: E402

require_ros()

from rosutil import WALL_TIMEOUT_S, Client, NodeProcess  # noqa: E402

pytestmark = pytest.mark.ros

N_ELEMENTS = 75
PERIOD_NS = 1_000_000               # control period 1 ms: every stamp lies on this grid
SPIN_TORQUE_NM = 10.0
SPIN_SIM_S = 0.3                    # simulated time of the spin-up check
SPIN_MIN_GAIN_RAD_S = 5.0           # 10 N m on ~0.06 kg m^2 of pulleys gains ~50 rad/s in 0.3 s; 5 is unambiguous
SHIFT_SIM_S = 1.0                   # simulated time of each pressure-shift run
SHIFT_MIN_RATIO_CHANGE = 0.02       # thrust ratio 1/3 or 3 shifts ~0.05-0.1 per second at 40 rad/s (README)
HOLD_TORQUE_NM = 3.0                # keeps the chain near its settled speed during the shift runs
TIMEOUT_SIM_S = 0.5                 # command_timeout of the node under test
ARRIVAL_LAG_PERIODS = 2             # a command is stamped with the simulated time it arrived at (the start of the
                                    # period being stepped), applied at the next tick and first shown in the status
                                    # after that period: the first status showing it is up to two periods later
DIAG_PERIOD_S = 0.2
# A Python client spinning one callback at a time reads a few thousand messages per wall second on a
# loaded machine: at the default rates (3 x 1 kHz + 2 x 200 Hz) it would fall behind a fast-mode plant.
# The tests lower the rates (the benchmark measures the defaults) and do not subscribe to the 1 kHz
# /clock (test_lockstep checks it, where the plant waits for its reader).
# (rate_joint_states is given as an integer on purpose: a double parameter takes one, as a user means it)
TEST_RATES = {"rate_status": 200.0, "rate_joint_states": 200, "rate_ratio": 100.0, "rate_chain": 50.0}
DIAG_PRINT_REL = 1e-5               # diagnostics print 6 significant digits
JOINT_POSITION_AT_RESET_RAD = 0.0   # the settled state's pulley angles start at 0 (bookkeeping, no force uses them)


class Collector:
    def __init__(self, client: Client):
        from diagnostic_msgs.msg import DiagnosticArray
        from sensor_msgs.msg import JointState, PointCloud2
        from std_msgs.msg import Float64
        from cvt_msgs_py import convert as C
        from cvt_msgs_py import topics as T
        from rclpy.qos import QoSProfile, ReliabilityPolicy
        # a deep reader history: the writers keep the last 10 (contract), a slow test process must not drop any
        q = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.C, self.T = C, T
        self.clock: list[int] = []
        self.joints: list = []
        self.status: list = []
        self.elements: list = []
        self.elements_raw = None
        self.ratio: list[float] = []
        self.diag: dict | None = None
        self.diag_count = 0
        self.last_ns: dict[str, int] = {}
        self.skipping: dict[str, bool] = {}
        n = client.node
        n.create_subscription(JointState, T.PULLEY_JOINT_STATES, self._keep(
            "joints", lambda m: C.stamp_to_ns(m.header.stamp), lambda m: self.joints.append(C.joint_states_from_msg(m))), q)
        n.create_subscription(PointCloud2, T.STATUS, self._keep(
            "status", lambda m: C.stamp_to_ns(m.header.stamp), lambda m: self.status.append(C.status_from_msg(m))), q)
        n.create_subscription(PointCloud2, T.CHAIN_ELEMENTS, self._keep(
            "elements", lambda m: C.stamp_to_ns(m.header.stamp), self._on_el), q)
        n.create_subscription(Float64, T.RATIO, lambda m: self.ratio.append(m.data), q)
        n.create_subscription(DiagnosticArray, T.DIAGNOSTICS, self._on_diag, T.DIAGNOSTICS_QOS)

    def _keep(self, topic, stamp_of, sink):
        """Per-topic filter: after a reset, drop the backlog of pre-reset messages (time jumps back once)."""
        def cb(m):
            ns = stamp_of(m)
            if self.skipping.get(topic):
                if ns < self.last_ns.get(topic, 0) or ns == 0:
                    self.skipping[topic] = False
                else:
                    self.last_ns[topic] = ns
                    return
            self.last_ns[topic] = ns
            sink(m)
        return cb

    def expect_reset(self):
        self.clear()
        for k in ("joints", "status", "elements"):
            self.skipping[k] = True

    def _on_el(self, m):
        self.elements_raw = m
        self.elements.append(self.C.elements_from_msg(m))

    def _on_diag(self, m):
        d = self.C.diagnostic_values(m)
        if d is not None:
            self.diag = d
            self.diag_count += 1

    def clear(self):
        self.clock.clear()
        self.joints.clear()
        self.status.clear()
        self.elements.clear()
        self.ratio.clear()

    @property
    def t(self) -> float:
        """Simulated time of the latest status received."""
        return self.status[-1].t if self.status else -1.0


class Plant:
    def __init__(self, client, proc, col):
        from sensor_msgs.msg import FluidPressure  # noqa: F401
        from std_msgs.msg import Float64
        from cvt_msgs_py import topics as T
        self.client, self.proc, self.col, self.T = client, proc, col, T
        n = client.node
        self.pub = {name: n.create_publisher(typ, name, T.COMMAND_QOS) for name, typ in (
            (T.CMD_PRIMARY_TORQUE, Float64), (T.CMD_LOAD_TORQUE, Float64),
            (T.CMD_PRIMARY_PRESSURE, FluidPressure), (T.CMD_SECONDARY_PRESSURE, FluidPressure))}

    def send(self, primary_torque=None, load_torque=None, p_primary=None, p_secondary=None):
        C, T = self.col.C, self.T
        for name, v, f in ((T.CMD_PRIMARY_TORQUE, primary_torque, C.float64_msg),
                           (T.CMD_LOAD_TORQUE, load_torque, C.float64_msg),
                           (T.CMD_PRIMARY_PRESSURE, p_primary, C.pressure_msg),
                           (T.CMD_SECONDARY_PRESSURE, p_secondary, C.pressure_msg)):
            if v is not None:
                self.pub[name].publish(f(v))

    def reset(self):
        from std_srvs.srv import Trigger
        self.col.expect_reset()
        r = self.client.call(Trigger, "/cvt/sim_node/reset", Trigger.Request())
        assert r.success, r.message
        self.client.spin_until(lambda: len(self.col.status) > 2 and len(self.col.joints) > 2,
                               what="status after reset", proc=self.proc)

    def run_sim(self, seconds: float, keep_sending=None):
        """Spin until the plant has advanced ``seconds`` of simulated time (re-sending commands)."""
        t0 = self.col.t
        end = t0 + seconds
        keep_sending = _throttled(keep_sending)

        def done():
            if keep_sending:
                keep_sending()
            return self.col.t >= end
        self.client.spin_until(done, what=f"{seconds} s of simulated time", proc=self.proc)

    def wait_status(self, pred, what, keep_sending=None):
        """Wait for a status record that satisfies ``pred`` (commands take effect one period after arrival).

        Fails at once, naming the cause, when the plant rejects the commands sent meanwhile (they are valid:
        a rejection here is a bug of the range check, not a slow machine)."""
        keep_sending = _throttled(keep_sending)
        r0 = int(self.col.diag["rejected_commands"]) if self.col.diag else None

        def done():
            if keep_sending:
                keep_sending()
            d = self.col.diag
            if keep_sending and r0 is not None and d is not None and int(d["rejected_commands"]) > r0:
                raise AssertionError(f"waiting for {what}: the plant rejected valid commands (rejected_commands "
                                     f"{r0} -> {d['rejected_commands']}); its output ends:\n"
                                     f"{self.proc.log_text()[-3000:]}")
            return bool(self.col.status) and pred(self.col.status[-1])
        self.client.spin_until(done, what=what, proc=self.proc)
        return self.col.status[-1]

    def status_after(self, t: float):
        """The first status at or after simulated time ``t`` (this client may read behind the plant)."""
        self.client.spin_until(lambda: self.col.t >= t, what=f"status at t >= {t}", proc=self.proc)
        return next(s for s in self.col.status if s.t >= t)

    def diag_after(self, pred, what, keep_sending=None):
        """Wait for a diagnostics record that satisfies ``pred`` (``keep_sending``: re-send commands meanwhile)."""
        keep_sending = _throttled(keep_sending)

        def done():
            if keep_sending:
                keep_sending()
            return self.col.diag is not None and pred(self.col.diag)
        self.client.spin_until(done, what=what, proc=self.proc)
        return self.col.diag


RESEND_WALL_S = 0.05     # re-send commands this often while waiting (a flood would queue up behind a busy node)


def _throttled(fn):
    if fn is None:
        return None
    last = [-1e9]

    def f():
        now = time.monotonic()
        if now - last[0] >= RESEND_WALL_S:
            last[0] = now
            fn()
    return f


@pytest.fixture(scope="module")
def plant(tmp_path_factory):
    log = tmp_path_factory.mktemp("sim_node") / "sim_node.log"
    proc = NodeProcess("sim_node", {"mode": "fast", "command_timeout": TIMEOUT_SIM_S,
                                    "diagnostics_period": DIAG_PERIOD_S, **TEST_RATES}, log=log)
    client = Client()
    col = Collector(client)
    p = Plant(client, proc, col)
    try:
        client.spin_until(lambda: len(col.status) > 2 and col.diag is not None, what="sim_node start-up", proc=proc)
        yield p
    finally:
        client.close()
        rc = proc.stop(signal.SIGTERM)
        assert rc == 0, f"sim_node exited with {rc} on SIGTERM:\n{proc.log_text()[-3000:]}"


def test_spin_up_is_drive_positive_and_every_stamp_is_simulated_time(plant):
    plant.reset()
    col = plant.col
    def send():
        plant.send(primary_torque=SPIN_TORQUE_NM, load_torque=0.0)
    on = plant.wait_status(lambda s: s["applied_torque_primary_Nm"] == SPIN_TORQUE_NM, "torque applied", send)
    w0 = np.array([on["pulley_speed_primary_rad_per_s"], on["pulley_speed_secondary_rad_per_s"]])
    plant.run_sim(SPIN_SIM_S, keep_sending=send)
    w1 = col.joints[-1].velocity
    assert np.all(w0 > 0) and np.all(w1 - w0 > SPIN_MIN_GAIN_RAD_S), (w0, w1)
    # every stamp is simulated time on the control grid, increasing within each stream
    stamps = {round(j.t * 1e9) for j in col.joints} | {round(s.t * 1e9) for s in col.status} | \
             {round(e.t * 1e9) for e in col.elements}
    assert all(s % PERIOD_NS == 0 for s in stamps)
    for stream in (col.joints, col.status, col.elements):
        ts = np.array([round(x.t * 1e9) for x in stream])
        assert np.all(np.diff(ts) > 0)
    # the joint-state effort is the chain's torque on the pulley (status carries the same value)
    by_t = {round(s.t * 1e9): s for s in col.status}
    pairs = [(j, by_t[round(j.t * 1e9)]) for j in col.joints if round(j.t * 1e9) in by_t]
    assert len(pairs) > 10
    for j, s in pairs:
        assert j.effort[0] == s["chain_torque_primary_Nm"] and j.effort[1] == s["chain_torque_secondary_Nm"]
        assert j.velocity[0] == s["pulley_speed_primary_rad_per_s"]
    # under drive the chain transmits torque: the secondary is driven forward on average
    assert np.mean([j.effort[1] for j, _ in pairs[len(pairs) // 2:]]) > 0
    assert all(s["applied_torque_primary_Nm"] == SPIN_TORQUE_NM for s in col.status if s.t >= on.t)


def test_chain_elements_have_75_points_with_the_documented_fields(plant):
    from cvt_msgs_py import ELEMENT_FIELDS
    col = plant.col
    plant.client.spin_until(lambda: col.elements_raw is not None, what="chain/elements", proc=plant.proc)
    m = col.elements_raw
    assert m.width == N_ELEMENTS and m.height == 1 and m.header.frame_id == "cvt"
    assert [f.name for f in m.fields] == list(ELEMENT_FIELDS)
    assert all(f.datatype == f.FLOAT64 for f in m.fields)
    el = col.elements[-1]
    pts = el.points
    assert np.all(pts["z"] == 0) and np.all(np.isfinite(pts.view(np.float64)))
    assert set(np.unique(pts["pulley"])) <= {0.0, 1.0, 2.0} and set(np.unique(pts["stick"])) <= {0.0, 1.0, 2.0, 3.0}
    assert (pts["pulley"] > 0).sum() > 20 and np.all(pts["fn"][pts["pulley"] == 0] == 0)
    radius = np.hypot(pts["x"], pts["y"])
    assert radius.max() < 0.3                        # metres: the chain of a 168 mm centre distance
    assert el.t * 1e9 % PERIOD_NS == pytest.approx(0, abs=1)


def _shift(plant, kappa: float) -> float:
    """Ratio change over SHIFT_SIM_S with F_p / F_s = kappa around the settled clamp level."""
    plant.reset()
    s0 = plant.col.status[-1]
    p_sum = s0["primary_pressure_Pa"] + s0["secondary_pressure_Pa"]
    p_s = p_sum / (1 + kappa)
    p_p = kappa * p_s

    def send():
        plant.send(primary_torque=HOLD_TORQUE_NM, load_torque=0.0, p_primary=p_p, p_secondary=p_s)
    on = plant.wait_status(lambda s: s["primary_pressure_Pa"] == p_p and s["secondary_pressure_Pa"] == p_s,
                           "pressures applied", send)
    plant.run_sim(SHIFT_SIM_S, keep_sending=send)
    s1 = plant.col.status[-1]
    assert s1["primary_pressure_Pa"] == p_p and s1["secondary_pressure_Pa"] == p_s
    return s1["ratio_geometric"] - on["ratio_geometric"]


def test_raising_one_clamp_pressure_against_the_other_moves_the_ratio_the_right_way(plant):
    n0 = int(plant.diag_after(lambda d: True, "diagnostics")["step_limit_rechecks"])
    up = _shift(plant, 1 / 3)       # secondary clamps harder: the chain climbs the secondary, R_s / R_p rises
    down = _shift(plant, 3.0)       # primary clamps harder: the ratio falls
    assert up > SHIFT_MIN_RATIO_CHANGE, up
    assert down < -SHIFT_MIN_RATIO_CHANGE, down
    # the pressure changes (> 50 %) made the node recheck the step limit at the new inputs: still inside it
    # (the limit may not move at all: the binding mode need not depend on the clamp pressure)
    d = plant.diag_after(lambda d: int(d["step_limit_rechecks"]) > n0, "step-limit recheck")
    assert float(d["dt_s"]) < float(d["dt_limit_s"]) and d["step_limit_violations"] == "0"


def _set_param(plant, name, **value):
    from rcl_interfaces.msg import Parameter, ParameterValue
    from rcl_interfaces.srv import SetParameters
    req = SetParameters.Request(parameters=[Parameter(name=name, value=ParameterValue(**value))])
    return plant.client.call(SetParameters, "/cvt/sim_node/set_parameters", req).results[0]


@pytest.fixture
def no_timeout(plant):
    """command_timeout 0 (never stale) for one test: a slow machine must not turn 'holds' into 'timed out'."""
    from rcl_interfaces.msg import ParameterType
    assert _set_param(plant, "command_timeout", type=ParameterType.PARAMETER_DOUBLE, double_value=0.0).successful
    yield
    assert _set_param(plant, "command_timeout", type=ParameterType.PARAMETER_DOUBLE,
                      double_value=TIMEOUT_SIM_S).successful


def test_bad_commands_are_rejected_counted_and_the_previous_value_holds(plant, no_timeout):
    plant.reset()
    col = plant.col
    plant.wait_status(lambda s: s["applied_torque_primary_Nm"] == 2.0, "2 N m applied",
                      lambda: plant.send(primary_torque=2.0, load_torque=0.0))
    d0 = plant.diag_after(lambda d: True, "diagnostics")
    n0, r0, o0 = (int(d0[k]) for k in ("rejected_nonfinite", "rejected_commands", "rejected_out_of_range"))
    bad_torque = [math.nan, math.inf, -math.inf, 1e6, -1e6]
    for v in bad_torque:
        plant.send(primary_torque=v)
    plant.send(p_primary=math.nan, p_secondary=-5.0)
    plant.send(p_primary=2e9)
    d = plant.diag_after(lambda d: int(d["rejected_commands"]) >= r0 + 8, "rejections counted")
    assert int(d["rejected_nonfinite"]) - n0 == 4
    assert int(d["rejected_out_of_range"]) - o0 == 4
    s = plant.status_after(float(d["sim_time_s"]) + 0.01)     # a state after every rejection
    assert s["applied_torque_primary_Nm"] == 2.0        # the last valid command holds
    assert math.isfinite(s["primary_pressure_Pa"]) and s["primary_pressure_Pa"] > 0
    assert plant.proc.alive()


def test_wrong_message_type_is_ignored_and_reported(plant, no_timeout):
    from std_msgs.msg import String
    other = Client("wrong_type_publisher")        # its own participant: one process may not mix types on a topic
    pub = other.node.create_publisher(String, "cmd/primary_torque", 10)
    try:
        for _ in range(5):
            pub.publish(String(data="fast please"))
            plant.client.spin_for(0.05)
        d = plant.diag_after(lambda d: int(d["wrong_type_publishers"]) >= 1, "wrong-type report")
        assert d["level"] == 1 and "wrong type" in d["message"]
        # the valid command still gets through (a wall-clock bounded wait; failing it fails the test)
        plant.wait_status(lambda s: s["applied_torque_primary_Nm"] == 1.5, "1.5 N m applied",
                          lambda: plant.send(primary_torque=1.5))
    finally:
        other.close()
    plant.diag_after(lambda d: int(d["wrong_type_publishers"]) == 0, "wrong-type publisher gone")
    assert plant.proc.alive()


FLOOD_HZ = 10_000
FLOOD_S = 2.0


def test_command_flood_at_10_khz_for_2_s_keeps_the_node_alive_and_stepping(plant, no_timeout):
    plant.reset()
    col = plant.col
    d0 = plant.diag_after(lambda d: True, "diagnostics")
    recv0 = int(d0["commands_received"])
    t_start = col.t
    pub = plant.pub["cmd/primary_torque"]
    C = col.C
    sent = 0
    w0 = time.monotonic()
    while time.monotonic() - w0 < FLOOD_S:
        target = int((time.monotonic() - w0) * FLOOD_HZ)
        while sent < target:
            pub.publish(C.float64_msg(1.0 + (sent % 100) * 0.01))
            sent += 1
        plant.client.ex.spin_once(timeout_sec=0)
    last = 1.0 + ((sent - 1) % 100) * 0.01
    plant.run_sim(0.02)
    d = plant.diag_after(lambda d: int(d["commands_received"]) > recv0, "diagnostics after the flood")
    plant.client.spin_for(3 * DIAG_PERIOD_S)
    d = plant.col.diag
    assert sent >= 0.5 * FLOOD_HZ * FLOOD_S       # the flood really was one (this process kept up)
    assert int(d["commands_received"]) - recv0 > 0
    assert int(d["rejected_commands"]) == int(d0["rejected_commands"])
    assert col.t > t_start                       # it kept stepping through the flood
    plant.client.spin_until(lambda: col.status[-1]["applied_torque_primary_Nm"] == last, what="last flood value",
                            proc=plant.proc)
    assert plant.proc.alive()


def test_silent_controller_triggers_the_safe_action_then_recovers(plant):
    plant.reset()
    col = plant.col
    p_p = col.status[-1]["primary_pressure_Pa"] * 1.01
    on = plant.wait_status(lambda s: s["applied_torque_primary_Nm"] == 4.0 and s["primary_pressure_Pa"] == p_p,
                           "commands applied", lambda: plant.send(primary_torque=4.0, load_torque=1.0, p_primary=p_p))
    # (diagnostics by their simulated time: this client may still hold older records)
    ev0 = int(plant.diag_after(lambda d: float(d["sim_time_s"]) >= on.t and d["stale"] == "false",
                               "fresh diagnostics")["stale_events"])
    # silence: after command_timeout of simulated time the safe action holds
    d = plant.diag_after(lambda d: d["stale"] == "true" and float(d["sim_time_s"]) > on.t, "stale report")
    # (at least one event: on a loaded machine a re-sent command may still land after the first one)
    assert d["level"] == 1 and int(d["stale_events"]) > ev0 and "stale" in d["message"]
    s = plant.status_after(float(d["sim_time_s"]))
    # stale only after command_timeout from the command's arrival (at most ARRIVAL_LAG_PERIODS before `on`)
    assert s.t - on.t > TIMEOUT_SIM_S - ARRIVAL_LAG_PERIODS * PERIOD_NS * 1e-9
    assert s["applied_torque_primary_Nm"] == 0.0 and s["applied_torque_secondary_Nm"] == 0.0
    assert s["primary_pressure_Pa"] == p_p          # pressures held
    plant.wait_status(lambda s: s["applied_torque_primary_Nm"] == 3.0, "fresh command applied",
                      lambda: plant.send(primary_torque=3.0))
    # kept fresh until a diagnostics record (every DIAG_PERIOD_S of wall time) says so: in fast mode one command
    # is stale again after command_timeout of simulated time, 0.2 s of wall here, and a CI run saw no record inside it
    plant.diag_after(lambda d: d["stale"] == "false", "fresh commands", lambda: plant.send(primary_torque=3.0))


def test_pause_stops_simulated_time_and_reset_returns_to_the_settled_state(plant):
    from std_srvs.srv import SetBool
    col = plant.col
    plant.reset()
    r_init = col.status[0]["ratio_geometric"]
    plant.run_sim(0.05)
    assert plant.client.call(SetBool, "/cvt/sim_node/pause", SetBool.Request(data=True)).success
    plant.client.spin_for(0.3)
    t_paused = col.t
    plant.client.spin_for(0.5)
    assert col.t == t_paused
    assert plant.client.call(SetBool, "/cvt/sim_node/pause", SetBool.Request(data=False)).success
    plant.run_sim(0.02)
    assert col.t > t_paused
    plant.reset()
    assert col.status[0].t < 0.01
    assert col.status[0]["ratio_geometric"] == pytest.approx(r_init, abs=1e-3)


def test_parameters_are_checked_at_run_time(plant):
    from rcl_interfaces.msg import ParameterType

    def set_param(name, **value):
        return _set_param(plant, name, **value)

    r = set_param("mode", type=ParameterType.PARAMETER_STRING, string_value="warp")
    assert not r.successful and "realtime, fast, lockstep" in r.reason
    r = set_param("rate_status", type=ParameterType.PARAMETER_DOUBLE, double_value=5000.0)
    assert not r.successful and "rate_status" in r.reason and "1000" in r.reason     # the descriptor's range
    r = set_param("config", type=ParameterType.PARAMETER_STRING, string_value="thesis_pinned")
    assert not r.successful
    r = set_param("command_timeout", type=ParameterType.PARAMETER_DOUBLE, double_value=-1.0)
    assert not r.successful and "command_timeout" in r.reason
    r = set_param("rate_chain", type=ParameterType.PARAMETER_DOUBLE, double_value=100.0)
    assert r.successful
    plant.col.elements.clear()
    plant.run_sim(0.1)
    plant.client.spin_for(0.2)
    ts = np.array([round(e.t * 1e9) for e in plant.col.elements])
    assert len(ts) >= 2 and np.all(ts % (10 * PERIOD_NS) == 0)    # 100 Hz: every 10th period


# ---- the parameter interface as ros2 param sees it ------------------------------------------------------
def _param_client(plant, srv, req):
    return plant.client.call(srv, f"/cvt/sim_node/{_srv_name(srv)}", req)


def _srv_name(srv) -> str:
    return {"ListParameters": "list_parameters", "GetParameters": "get_parameters",
            "DescribeParameters": "describe_parameters"}[srv.__name__]


def test_every_parameter_has_a_typed_value_so_a_dump_lists_them_all(plant):
    """ros2 param dump: list_parameters, then get_parameters over every name."""
    from rcl_interfaces.msg import ParameterType
    from rcl_interfaces.srv import GetParameters, ListParameters
    from cvt_sim.ros.plant.settings import specs
    names = list(_param_client(plant, ListParameters, ListParameters.Request()).result.names)
    assert {s.name for s in specs()} <= set(names)
    vals = _param_client(plant, GetParameters, GetParameters.Request(names=names)).values
    assert len(vals) == len(names)
    by = dict(zip(names, vals))
    assert all(v.type != ParameterType.PARAMETER_NOT_SET for v in vals), [n for n, v in by.items() if v.type == 0]
    assert by["overrides"].type == ParameterType.PARAMETER_STRING_ARRAY and list(by["overrides"].string_array_value) == []
    # given on the command line as the integer 200: a double
    assert by["rate_joint_states"].type == ParameterType.PARAMETER_DOUBLE and by["rate_joint_states"].double_value == 200.0


def test_descriptors_carry_ranges_and_read_only_flags(plant):
    from rcl_interfaces.srv import DescribeParameters
    d = {x.name: x for x in _param_client(plant, DescribeParameters, DescribeParameters.Request(
        names=["rate_status", "ratio", "qos_depth", "dt", "mode", "command_timeout"])).descriptors}
    r = d["rate_status"].floating_point_range[0]
    assert (r.from_value, r.to_value) == (0.0, 1000.0) and not d["rate_status"].read_only   # the control rate
    assert d["qos_depth"].integer_range[0].to_value == 100000 and d["qos_depth"].read_only
    assert d["ratio"].read_only and d["dt"].read_only and d["ratio"].floating_point_range
    assert d["command_timeout"].floating_point_range and not d["mode"].read_only


def test_an_integer_for_a_double_is_taken_and_a_rounded_rate_is_warned_about(plant):
    from rcl_interfaces.msg import ParameterType
    r = _set_param(plant, "rate_ratio", type=ParameterType.PARAMETER_INTEGER, integer_value=333)
    assert r.successful, r.reason
    d = plant.diag_after(lambda d: d["rate_ratio_hz"] != "100", "the new ratio rate in use")
    assert float(d["rate_ratio_hz"]) == pytest.approx(1000.0 / 3)              # every 3rd period
    plant.client.spin_until(lambda: "rate_ratio = 333 Hz is not a whole number of control periods" in
                            plant.proc.log_text(), what="the rounding warning", proc=plant.proc)
    r = _set_param(plant, "ratio", type=ParameterType.PARAMETER_DOUBLE, double_value=1.1)
    assert not r.successful and "read-only" in r.reason
    assert _set_param(plant, "rate_ratio", type=ParameterType.PARAMETER_DOUBLE, double_value=100.0).successful


def test_the_values_in_use_are_in_diagnostics(plant):
    from cvt_msgs_py import topics as T
    from cvt_sim.integrators import INTEGRATORS
    d = plant.diag_after(lambda d: True, "diagnostics")
    assert set(T.DIAG_KEYS) <= set(d)                      # one definition of the keys: the contract's
    assert d["method"] in INTEGRATORS
    assert 0.3 < float(d["ratio_initial"]) < 3.0
    assert float(d["dt_s"]) * int(d["steps_per_period"]) == pytest.approx(1e-3, rel=DIAG_PRINT_REL)
    from rcl_interfaces.srv import GetParameters
    v = _param_client(plant, GetParameters, GetParameters.Request(names=["rate_status", "rate_chain"])).values
    assert float(d["rate_status_hz"]) == v[0].double_value and float(d["rate_chain_hz"]) == v[1].double_value


def test_no_stale_warning_before_any_command_and_joint_positions_from_zero_after_reset(plant):
    plant.reset()
    col = plant.col
    first = next(j for j in col.joints)
    assert first.t == 0.0 and list(first.position) == [JOINT_POSITION_AT_RESET_RAD] * 2, (first.t, first.position)
    t0 = col.t
    plant.run_sim(2 * TIMEOUT_SIM_S)                   # beyond command_timeout with no command at all
    d = plant.diag_after(lambda d: float(d["sim_time_s"]) > t0 + 2 * TIMEOUT_SIM_S, "diagnostics after the wait")
    assert d["stale"] == "false" and "stale" not in d["message"], d["message"]


SLOW_DT_S = 1e-6        # 1000 steps a 1 ms period: far slower than real time on any machine (tens of ms a period)


def test_realtime_diagnostics_go_error_when_the_plant_reanchors(tmp_path):
    """Far behind real time, the plant re-anchors: ERROR (the WARN below 0.98 without a re-anchor needs a plant
    just short of real time, which a test cannot set on a shared machine: tests/unit/test_plant_rules.py)."""
    from diagnostic_msgs.msg import DiagnosticArray
    from cvt_msgs_py import convert as C
    from cvt_msgs_py import topics as T
    # its own namespace: the module's plant (and its readers) must not see this plant's topics
    proc = NodeProcess("sim_node", {"mode": "realtime", "dt": SLOW_DT_S, "diagnostics_period": DIAG_PERIOD_S,
                                    "rate_chain": 0.0}, log=tmp_path / "sim_node.log", extra=["-r", "__ns:=/cvt_rt"])
    client = Client("rtf_observer", namespace="/cvt_rt")
    recs: list[dict] = []

    def keep(m):
        d = C.diagnostic_values(m)
        if d is not None and d["mode"] == "realtime":     # (the module's fast-mode plant publishes here too)
            recs.append(d)
    client.node.create_subscription(DiagnosticArray, T.DIAGNOSTICS, keep, T.DIAGNOSTICS_QOS)
    try:
        client.spin_until(lambda: any(d["level"] == 2 for d in recs), what="an ERROR record", proc=proc)
        d = next(d for d in recs if d["level"] == 2)
        assert "re-anchored" in d["message"] and int(d["reanchors"]) >= 1 and float(d["real_time_factor"]) < 0.98
        n = len(recs)
        client.spin_until(lambda: len(recs) >= n + 5, what="five more records", proc=proc)
        assert all(d["level"] > 0 for d in recs[n:]), [(d["level"], d["message"]) for d in recs[n:]]
    finally:
        client.close()
        rc = proc.stop(signal.SIGTERM)
        assert rc == 0, proc.log_text()[-3000:]


def test_cmd_actuators_carries_the_four_commands_of_a_period(plant, no_timeout):
    from std_msgs.msg import Float64MultiArray
    C, T = plant.col.C, plant.T
    plant.reset()
    pub = plant.client.node.create_publisher(Float64MultiArray, T.CMD_ACTUATORS, T.COMMAND_QOS)
    s0 = plant.col.status[-1]
    p_p, p_s = s0["primary_pressure_Pa"] * 1.02, s0["secondary_pressure_Pa"] * 1.01
    msg = C.actuators_msg(2.5, 0.5, p_p, p_s)
    plant.wait_status(lambda s: s["applied_torque_primary_Nm"] == 2.5 and abs(s["applied_torque_secondary_Nm"]) == 0.5
                      and s["primary_pressure_Pa"] == p_p and s["secondary_pressure_Pa"] == p_s,
                      "cmd/actuators applied", lambda: pub.publish(msg))
    d0 = plant.diag_after(lambda d: True, "diagnostics")
    pub.publish(Float64MultiArray(data=[1.0, 2.0]))                               # not four values: whole rejected
    d = plant.diag_after(lambda d: int(d["rejected_malformed"]) > int(d0["rejected_malformed"]), "malformed counted")
    assert int(d["rejected_commands"]) > int(d0["rejected_commands"])
    assert plant.status_after(float(d["sim_time_s"]) + 0.01)["applied_torque_primary_Nm"] == 2.5   # it held
    plant.client.node.destroy_publisher(pub)


def test_wait_for_subscribers_holds_the_run_until_a_reader_matched(tmp_path):
    """``wait_for_subscribers:=1`` in fast mode: however long nobody listens, the first status a late reader gets
    is the run's first period (t = 0), not one from seconds into a run that started without it."""
    from rclpy.qos import QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import PointCloud2
    from cvt_msgs_py import convert as C
    from cvt_msgs_py import topics as T
    log = tmp_path / "sim.log"
    ns = "/cvt_wait_for_subscribers"        # its own namespace: no other test's reader may count as its subscriber
    proc = NodeProcess("sim_node", {"mode": "fast", "wait_for_subscribers": 1, "rate_chain": 0.0}, log=log,
                       extra=["-r", f"__ns:={ns}"])
    try:
        deadline = time.monotonic() + WALL_TIMEOUT_S
        while "started in" not in proc.log_text():
            assert proc.alive(), proc.log_text()[-2000:]
            assert time.monotonic() < deadline, "sim_node did not start: " + proc.log_text()[-2000:]
            time.sleep(0.1)
        time.sleep(1.0)                     # in fast mode a run that did not wait would be ~1 s of simulated time on
        client = Client("late_reader")
        try:
            stamps: list[int] = []
            client.node.create_subscription(PointCloud2, T.qualified(T.STATUS, ns),
                                            lambda m: stamps.append(C.stamp_to_ns(m.header.stamp)),
                                            QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE))
            client.spin_until(lambda: len(stamps) >= 10, what="status records", proc=proc)
            assert stamps[0] == 0, f"the run started before its reader: first status at {stamps[0] * 1e-9:.3f} s"
            assert "1 subscriber(s)" in proc.log_text()
        finally:
            client.close()
    finally:
        assert proc.stop(signal.SIGTERM) == 0
