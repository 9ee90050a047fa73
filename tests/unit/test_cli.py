"""The ``cvt-sim`` command line: outputs, and one-line errors (exit 2, no traceback) for bad input."""
from __future__ import annotations

import json

import numpy as np
import pytest

from cvt_sim.cli import main
from cvt_sim.params import load_config


def test_help_lists_every_subcommand(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    for sub in ("run", "validate", "bench", "static", "configs"):
        assert sub in out


def test_run_writes_npz_with_units(tmp_path, capsys):
    out = tmp_path / "r.npz"
    rc = main(["run", "--config", "thesis_pinned", "--duration", "0.002", "--record-dt", "1e-4",
               "--out", str(out), "--json", "--quiet"])
    assert rc == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["integrator"] == "rk4" and summary["dt_s"] <= summary["dt_limit_s"]["rk4"]
    with np.load(out) as z:
        meta = json.loads(str(z["meta"]))
        assert meta["units"]["tension_N"] == "N"
        assert z["series/poses"].shape[1:] == (75, 3)
        # records: every round(1e-4 / dt) steps over round(0.002 / dt) steps, plus the start (the count
        # follows the computed step: the exact RK4 bound per damping ratio changed it from 21 to 20)
        dt = summary["dt_s"]
        every = max(1, round(1e-4 / dt))
        assert z["t"].shape[0] == z["series/tension_N"].shape[0] == round(0.002 / dt) // every + 1
        assert meta["step_limit"]["dt_limit_s"]["rk4"] > 0


@pytest.mark.parametrize("argv, needle", [
    (["run", "--config", "nope", "--out", "x.npz"], "no such configuration"),
    (["run", "--set", "chain.mass_kg=-1", "--out", "x.npz"], "chain.mass_kg"),
    (["run", "--set", "pulleys.half_angle_rad=1.0", "--out", "x.npz"], "pulleys.half_angle"),
    (["run", "--set", "chain.masss=1", "--out", "x.npz"], "unknown field"),
    (["run", "--dt", "1e-4", "--out", "x.npz"], "exceeds the rk4 stability limit"),
    (["run", "--duration", "-1", "--out", "x.npz"], "--duration must be positive"),
    (["validate", "--case", "V99"], "unknown case"),
    (["validate", "--case", "V3", "--set", "nonsense=1"], "unknown parameter"),
])
def test_bad_input_is_one_line_error(tmp_path, monkeypatch, capsys, argv, needle):
    monkeypatch.chdir(tmp_path)
    rc = main(argv)
    err = capsys.readouterr().err
    assert rc == 2
    assert needle in err and "Traceback" not in err
    assert err.startswith("cvt-sim: error:")


def test_bad_yaml_file_is_named(tmp_path, capsys):
    bad = tmp_path / "broken.yaml"
    bad.write_text("chain: [unclosed\n")
    assert main(["run", "--config", str(bad), "--out", str(tmp_path / "x.npz")]) == 2
    assert str(bad) in capsys.readouterr().err


def test_bench_json_structure(capsys):
    assert main(["bench", "--seconds", "0.2", "--no-scaling", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    names = [r["integrator"] for r in doc["integrators"]]
    from cvt_sim.bench import SPEED_ORDER
    default = load_config("physical_involute").integrator.method
    assert names == [default] + [m for m in SPEED_ORDER if m != default]   # the default first, then the others
    assert "linear_implicit_stick" in names
    for r in doc["integrators"]:
        assert r["steps_per_s"] > 0 and r["real_time_factor"] > 0
        assert r["pins_in_contact"] > 20
    st = doc["stages"]                      # per-stage timing of the default integrator
    assert st["integrator"] == default
    assert set(st["groups_us"]) == {"force evaluation", "implicit assembly", "ring solve", "integration"}
    assert all(v > 0 for v in st["groups_us"].values()) and st["step_us"] > 0
    assert st["stages_us"]["deriv"] > st["stages_us"]["contact"] > 0


def test_validate_json_document(capsys):
    rc = main(["validate", "--case", "V6", "--set", "spring_N_per_m=80", "--json"])
    doc = json.loads(capsys.readouterr().out)
    assert rc == 0 and len(doc) == 1
    case = doc[0]
    assert case["id"] == "V6" and case["params"]["spring_N_per_m"] == 80.0
    for key in ("measured", "expected", "error", "tolerance", "passed"):
        assert key in case
    assert set(case["measured"]) == set(case["expected"]) == set(case["tolerance"])
    # the analytical answer follows the overridden parameters: x = (M g / sin b) (mu_s / K)
    import math
    p = case["params"]
    want = p["mass_kg"] * p["gravity_m_per_s2"] / math.sin(p["half_angle_rad"]) * p["mu_s"] / p["spring_N_per_m"]
    assert case["expected"]["breakaway_position_m"] == pytest.approx(want, rel=1e-12)


def test_save_then_load_settled_state(tmp_path, capsys):
    st = tmp_path / "settled.npz"
    a, b = tmp_path / "a.npz", tmp_path / "b.npz"
    assert main(["run", "--config", "thesis_pinned", "--duration", "0.0005", "--save-state", str(st),
                 "--out", str(a), "--quiet", "--json"]) == 0
    assert main(["run", "--config", "thesis_pinned", "--duration", "0.0005", "--load-state", str(st),
                 "--out", str(b), "--quiet", "--json"]) == 0
    with np.load(a) as za, np.load(b) as zb:       # same settled start, same inputs: bit-identical
        assert np.array_equal(za["series/poses"], zb["series/poses"])
    capsys.readouterr()
    assert main(["run", "--config", "thesis_involute", "--load-state", str(st), "--out", str(b)]) == 2
    assert "saved for another model" in capsys.readouterr().err


def test_ctrl_c_keeps_a_readable_recording(tmp_path):
    """SIGINT during a long run: exit 130 and the records so far in a valid .npz, no partial file left."""
    import os
    import signal
    import subprocess
    import sys
    import time
    out = tmp_path / "long.npz"
    log = tmp_path / "err.txt"
    cmd = [sys.executable, "-m", "cvt_sim.cli", "run", "--config", "physical_pinned", "--duration", "60",
           "--record-dt", "1e-3", "--no-elements", "--out", str(out)]
    with open(log, "w") as err:
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err, start_new_session=True)
        deadline = time.monotonic() + 120
        # wait until the progress bar shows it is stepping (settling and compiling come first)
        while "simulating" not in log.read_text() and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.2)
        time.sleep(1.0)
        os.killpg(proc.pid, signal.SIGINT)
        try:               # the signal only sets a flag checked between chunks of steps: the run stops at once
            rc = proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            raise
    assert rc == 130, log.read_text()
    assert "interrupted" in log.read_text()
    with np.load(out) as z:
        meta = json.loads(str(z["meta"]))
        assert meta["interrupted"] is True
        assert z["t"].size >= 2 and z["series/chain_speed_m_per_s"].shape == z["t"].shape
    assert not list(tmp_path.glob("*.partial.npz"))
