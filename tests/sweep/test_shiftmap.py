"""``cvt-sim shiftmap`` on a tiny grid, on the Dask engine: the files, the fit, the kappa* map file.

One operating point (1:1, 100 rad/s, 20 N m) and three thrust ratios on both sides of the hold, 40 ms after
each step: this checks the engine, the bookkeeping and the fit, not converged shift rates (docs "Shifting").
"""
from __future__ import annotations

import json

import pandas as pd
import pytest
import yaml

from cvt_sim.cli import main
from cvt_sim.kappa_map import load_kappa_map

pytestmark = pytest.mark.slow

KAPPAS = "0.5,1,2"          # the 1:1 hold is near 1.1 on physical_involute at 20 N m: both shift directions
ARGS = ["shiftmap", "--ratio", "1.0", "--speed", "100", "--torque", "20", "--kappa", KAPPAS, "--duration", "0.04",
        "--workers", "1", "--quiet"]


@pytest.fixture(scope="module")
def shiftmap_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("shiftmap")
    kmap = out / "kappa.yaml"
    rc = main(ARGS + ["--out", str(out), "--write-kappa-map", str(kmap), "--json"])
    assert rc == 0
    return out, kmap


def test_shiftmap_runs_on_the_engine_and_writes_its_files(shiftmap_run):
    out, kmap = shiftmap_run
    for f in ("results.parquet", "results.csv", "shift_rates.csv", "shiftmap_lookup.json", "shift_map.png"):
        assert (out / f).is_file(), f
    t = pd.read_parquet(out / "results.parquet")
    assert list(t["status"]) == ["ok"], t[["status", "message"]].to_dict("records")
    assert t["worker"].iloc[0]                                     # run by a Dask worker, recorded
    rates = pd.read_csv(out / "shift_rates.csv")
    assert sorted(rates["kappa"]) == [0.5, 1.0, 2.0]
    doc = json.loads((out / "shiftmap_lookup.json").read_text())
    assert [a["name"] for a in doc["axes"]] == ["ratio", "primary_speed_rad_per_s", "input_torque_Nm", "kappa"]
    assert doc["command"].startswith("cvt-sim shiftmap") and "--write-kappa-map" in doc["command"]


def test_fitted_kappa_star_at_1_to_1_lies_where_the_rate_changes_sign(shiftmap_run):
    out, kmap = shiftmap_run
    rates = pd.read_csv(out / "shift_rates.csv").sort_values("kappa")
    r = rates["rate_per_s"].to_numpy()
    k = rates["kappa"].to_numpy()
    assert r[0] > 0 > r[-1], rates.to_dict("records")          # low kappa upshifts r, high kappa downshifts it
    change = [(k[i], k[i + 1]) for i in range(len(k) - 1) if r[i] > 0 >= r[i + 1]]
    assert len(change) == 1
    lo, hi = change[0]
    doc = json.loads((out / "shiftmap_lookup.json").read_text())
    # the form the map is written from (the smallest residual); the others are reported beside it
    used = doc["fit"][doc["fit_form_used"]]["groups"][0]["kappa_star"]
    assert lo < used < hi, (doc["fit_form_used"], used, lo, hi)
    assert doc["fit"][doc["fit_form_used"]]["groups"][0]["kappa_sign_change"] == [lo, hi]
    m = load_kappa_map(kmap)
    assert m.values[0][0] == pytest.approx(used, rel=1e-4)       # written rounded to 5 decimals
    meta = yaml.safe_load(kmap.read_text())
    assert meta["config"]["name"] == "physical_involute" and meta["integrator"]["methods"]


def test_rerun_skips_the_stored_points(shiftmap_run, capsys):
    out, _ = shiftmap_run
    capsys.readouterr()
    assert main(ARGS + ["--out", str(out)]) == 0
    assert "ran 0, skipped 1" in capsys.readouterr().out


def test_bad_grid_is_one_error_line(tmp_path, capsys):
    assert main(["shiftmap", "--kappa", "2,1", "--out", str(tmp_path)]) == 2
    assert capsys.readouterr().err.strip() == "cvt-sim: error: --kappa: give the values in increasing order, got '2,1'"
    assert main(["shiftmap", "--ratio", "9", "--out", str(tmp_path)]) == 2
    assert "--ratio 9: the chain cannot be wrapped there" in capsys.readouterr().err
