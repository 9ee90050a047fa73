"""Sweeps on a 2-worker Dask LocalCluster: bit-identical to serial, failures recorded, resume,
``--scheduler`` against a cluster started separately, and a 2 x 2 x 2 efficiency map end to end.

Simulated durations are short (the configuration's settling, 20-50 ms warm-up, 20 ms window): these
tests check the engine and the bookkeeping, not converged physics.  No wall-clock assertions.
"""
from __future__ import annotations

import json
import shutil

import numpy as np
import pandas as pd
import pytest
import yaml

from cvt_sim.cli import main
from cvt_sim.sweep import build_spec, run_sweep
from cvt_sim.params import load_config
from cvt_sim.sweep.engine import POINTS_DIR, RESULTS_PARQUET
from cvt_sim.sweep.map import INTEGRATOR_ACCURACY

pytestmark = pytest.mark.slow

N_WORKERS = 2
DEFAULT_METHOD = load_config("physical_involute").integrator.method
STEADY_TOL = 0.05          # 20 ms windows after a short warm-up still drift by 1-2 % (PI loop settling)
POWER_BALANCE_REL_TOL = 0.05   # the linear-implicit step dissipates numerically outside the physical losses:
                               # 0.01-2.5 % of the input over these windows (10 W at 10 N m, 40 rad/s)
PROTOCOL = {"warmup_s": 0.02, "window_s": 0.02, "record_dt_s": 1.0e-4, "steady_tolerance": STEADY_TOL}
DIVERGING_LOAD_NM = 1.0e300   # the secondary's speed overflows in the first step: non-finite state
REFUSED_DT_S = 1.0e-3          # about 40x the linear-implicit stability limit of the physical set
MAP_WARMUP_S = 0.05        # simulated time between settling and the window
MAP_STEADY_TOL = 0.1       # at 10 N m (clamp at the rule's 2 kN floor) the output speed still swings 4-7 %
                           # between the halves of a 20 ms window
MAP_SETTLE_MAX_S = 0.3     # cap each settling phase (the shipped 1 s is reached at 10 N m): test time
RUN_COLUMNS_NOT_COMPARED = {"wall_s", "setup_s", "worker"}   # walls and where it ran: not metrics

SPEC = {"name": "t_sweep", "config": "physical_involute",
        "grid": {"ratio": [0.9, 1.1], "load_torque_Nm": [20.0]},
        "points": [{"ratio": 1.0, "drive.load_torque_Nm": DIVERGING_LOAD_NM},
                   {"ratio": 1.0, "protocol.dt": REFUSED_DT_S, "initial.settle_max_time_s": 0.05}],
        "protocol": PROTOCOL}


@pytest.fixture(scope="module")
def cluster():
    pytest.importorskip("distributed")
    from cvt_sim.sweep.engine import local_cluster
    with local_cluster(n_workers=N_WORKERS, threads_per_worker=1, processes=True, dashboard_address=":0") as c:
        yield c


@pytest.fixture(scope="module")
def spec():
    return build_spec(SPEC, "t_sweep.yaml")


@pytest.fixture(scope="module")
def serial(spec, tmp_path_factory):
    """The same points run serially in a fresh process of their own (``cvt-sim sweep --serial``), as a user
    runs them alone; the pytest process has run every other test before and is no clean reference."""
    import subprocess
    import sys
    out = tmp_path_factory.mktemp("serial")
    spec_file = out / "t_sweep.yaml"
    spec_file.write_text(yaml.safe_dump(SPEC))
    r = subprocess.run([sys.executable, "-m", "cvt_sim.cli", "sweep", str(spec_file), "--out", str(out / "res"),
                        "--serial", "--quiet"], capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr[-3000:]
    return pd.read_parquet(out / "res" / RESULTS_PARQUET)


@pytest.fixture(scope="module")
def on_cluster(spec, cluster, tmp_path_factory):
    out = tmp_path_factory.mktemp("dask")
    run = run_sweep(spec, out, scheduler=cluster.scheduler_address, progress=False)
    return out, run


def assert_same_results(a: pd.DataFrame, b: pd.DataFrame) -> None:
    assert list(a.columns) == list(b.columns)
    for c in a.columns:
        if c in RUN_COLUMNS_NOT_COMPARED:
            continue
        x, y = a[c].to_numpy(), b[c].to_numpy()
        if x.dtype.kind == "f":
            assert np.array_equal(x, y, equal_nan=True), c       # bit-identical, NaN where both failed
        else:
            assert [None if pd.isna(v) else v for v in x] == [None if pd.isna(v) else v for v in y], c


def test_cluster_equals_serial_and_failures_are_recorded(serial, on_cluster):
    out, run = on_cluster
    t = run.table
    assert run.workers == N_WORKERS and run.ran == 4
    assert list(t["status"][:2]) == ["ok"] * 2, t[["status", "message"]]
    assert t.loc[2, "status"] == "diverged" and "settling" in t.loc[2, "message"]
    assert np.isnan(t.loc[2, "efficiency"])
    assert t.loc[3, "status"] == "step refused" and f"exceeds the {DEFAULT_METHOD} stability limit" in t.loc[3, "message"]
    assert t.loc[3, "protocol_dt"] == str(REFUSED_DT_S)
    assert len(set(t["worker"])) == N_WORKERS            # the points really ran on both workers
    assert_same_results(serial, t)
    back = pd.read_parquet(out / RESULTS_PARQUET)
    assert_same_results(back, t)
    assert json.loads((out / "units.json").read_text())["loss_friction_W"] == "W"


def test_resume_runs_only_the_missing_points(spec, cluster, on_cluster, tmp_path):
    out, run = on_cluster
    shutil.copytree(out, tmp_path / "r")
    # as if killed after two points: two point files gone (the quick ones), never consolidated
    for pid in run.table["point_id"][[2, 3]]:
        (tmp_path / "r" / POINTS_DIR / f"{pid}.json").unlink()
    (tmp_path / "r" / RESULTS_PARQUET).unlink()
    again = run_sweep(spec, tmp_path / "r", scheduler=cluster.scheduler_address, progress=False)
    assert again.ran == 2 and again.skipped == 2
    assert_same_results(run.table, again.table)


def test_cli_with_scheduler_address(spec, cluster, on_cluster, tmp_path, capsys):
    out, run = on_cluster
    f = tmp_path / "spec.yaml"
    f.write_text(yaml.safe_dump(SPEC, sort_keys=False))
    shutil.copytree(out, tmp_path / "c")
    (tmp_path / "c" / POINTS_DIR / f"{run.table.loc[3, 'point_id']}.json").unlink()
    (tmp_path / "c" / RESULTS_PARQUET).unlink()
    rc = main(["sweep", str(f), "--out", str(tmp_path / "c"), "--scheduler", cluster.scheduler_address,
               "--quiet", "--json", "--plot", "ratio::efficiency,slip_fraction"])
    assert rc == 0
    s = json.loads(capsys.readouterr().out)
    assert s["ran"] == 1 and s["skipped"] == 3 and s["status"] == {"ok": 2, "diverged": 1, "step refused": 1}
    assert sorted(p.name for p in (tmp_path / "c").glob("study_*.png")) == [
        "study_efficiency_vs_ratio.png", "study_slip_fraction_vs_ratio.png"]
    assert_same_results(run.table, pd.read_parquet(tmp_path / "c" / RESULTS_PARQUET))


def test_unreachable_scheduler_is_one_clear_error(tmp_path, capsys):
    f = tmp_path / "spec.yaml"
    f.write_text(yaml.safe_dump(SPEC, sort_keys=False))
    rc = main(["sweep", str(f), "--out", str(tmp_path / "o"), "--scheduler", "tcp://127.0.0.1:9", "--quiet",
               "--connect-timeout", "2"])
    assert rc == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("cvt-sim: error: --scheduler tcp://127.0.0.1:9") and len(err.splitlines()) == 1


NANNY_ENVIRON = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MALLOC_TRIM_THRESHOLD_")


def test_map_2x2x2_default_local_cluster(tmp_path, capsys, monkeypatch):
    import os
    for k in NANNY_ENVIRON:           # what a LocalCluster's nannies set to spawn their workers
        monkeypatch.delenv(k, raising=False)
    env = dict(os.environ)
    out = tmp_path / "map"
    rc = main(["map", "--torque", "10,60", "--speed", "30,50", "--ratio", "0.8,1.25", "--warmup", str(MAP_WARMUP_S),
               "--window", "0.02", "--steady-tolerance", str(MAP_STEADY_TOL), "--workers", str(N_WORKERS),
               "--set", f"initial.settle_max_time_s={MAP_SETTLE_MAX_S}",
               "--out", str(out), "--quiet", "--json"])
    assert rc == 0
    # the LocalCluster's nannies set OPENBLAS_NUM_THREADS=1 etc. in this process to spawn the workers
    changed = {k for k in set(env) | set(os.environ) if env.get(k) != os.environ.get(k)}
    assert not changed, f"the sweep left the environment changed: {sorted(changed)}"
    s = json.loads(capsys.readouterr().out)
    assert s["status"] == {"ok": 8} and s["workers"] == N_WORKERS
    doc = json.loads((out / "map_lookup.json").read_text())
    assert [a["name"] for a in doc["axes"]] == ["input_torque_Nm", "input_speed_rad_per_s", "ratio"]
    assert doc["axes"][0]["unit"] == "N*m" and doc["config"]["name"] == "physical_involute"
    assert doc["integrator"]["methods"] == [DEFAULT_METHOD]
    assert doc["integrator"]["meets_accuracy_tolerances"] == INTEGRATOR_ACCURACY.get(DEFAULT_METHOD, (False,))[0]
    q = {k: np.array(v["values"], dtype=float) for k, v in doc["quantities"].items()}
    eff = q["efficiency"]
    assert eff.shape == (2, 2, 2) and np.all((eff > 0) & (eff < 1))
    losses = sum(q[f"loss_{k}_W"] for k in ("friction", "damp_joint", "damp_contact", "bearing", "sheave"))
    assert np.all(losses > 0)
    # the physical losses = input - output power, up to the change of stored mechanical energy, the
    # pressure work and what the integrator's step dissipates
    res = pd.read_parquet(out / RESULTS_PARQUET)
    d_mech, p_pr = (res[c].to_numpy().reshape(2, 2, 2) for c in ("power_d_mech_W", "power_pressure_W"))
    net = q["power_in_W"] + p_pr - q["power_out_W"] - losses - d_mech
    assert np.all(np.abs(net) <= POWER_BALANCE_REL_TOL * q["power_in_W"]), net / q["power_in_W"]
    # fixed clamping safety factor: more torque, more of the pins in contact slide
    assert np.all(q["slip_fraction"][1] > q["slip_fraction"][0]), q["slip_fraction"]
    # the clamp rule: the secondary clamp follows the torque (above its floor) and holds the chain
    assert np.all(q["clamp_force_secondary_N"][1] > q["clamp_force_secondary_N"][0])
    table = pd.read_csv(out / "map_lookup.csv")
    assert len(table) == 8 and np.allclose(table["efficiency"].to_numpy(), eff.ravel(), rtol=0, atol=0)
    assert {f.name for f in out.glob("map_ratio_*.png")} == {"map_ratio_0.8.png", "map_ratio_1.25.png"}
