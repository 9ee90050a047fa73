"""``cvt-sim analyze``, ``compare`` and ``polygonal-sweep`` on real (short) runs: files, JSON, one-line errors."""
from __future__ import annotations

import json

import pytest

from cvt_sim.cli import main

FIGURES = ("fig30_entry", "fig31_span_shape", "fig32_span_force", "fig33_spectra", "fig34_torque")
# A short run of the fast integrator is enough to exercise every output; the physics is V8's job.
RUN_ARGS = ["--method", "linear_implicit", "--duration", "0.12", "--record-dt", "1e-4", "--quiet",
            "--set", "drive.load_torque_Nm=0"]


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory):
    d = tmp_path_factory.mktemp("runs")
    paths = []
    for name in ("physical_involute", "physical_pinned"):
        p = d / f"{name}.npz"
        assert main(["run", "--config", name, "--out", str(p), *RUN_ARGS]) == 0
        paths.append(p)
    return paths


def test_analyze_writes_figures_csv_and_summary(two_runs, tmp_path, capsys):
    out = tmp_path / "an"
    assert main(["analyze", str(two_runs[1]), "--out", str(out), "--t-start", "0.01"]) == 0
    txt = capsys.readouterr().out
    assert "f_p =" in txt and "landing" in txt
    for f in FIGURES:
        assert (out / f"{f}.png").stat().st_size > 0 and (out / f"{f}.csv").stat().st_size > 0
    s = json.loads((out / "summary.json").read_text())
    assert s["variant"] == "pinned"
    po = s["polygonal"]
    assert po["n_passings"] >= 3
    assert po["f_p_Hz"] == pytest.approx(po["f_pulley_Hz"], rel=0.01)      # two independent counts agree
    assert len(s["amplitudes"]["order1"]["displacement_m"]) == 3
    assert s["landing_static"]["converged"]
    assert s["span_modes"]["f_n_Hz"][1] == pytest.approx(2 * s["span_modes"]["f_n_Hz"][0])


def test_compare_gives_ratios_and_unit_self_ratio(two_runs, tmp_path, capsys):
    out = tmp_path / "cmp"
    assert main(["compare", str(two_runs[0]), str(two_runs[1]), "--out", str(out), "--no-static"]) == 0
    doc = json.loads((out / "compare.json").read_text())
    assert [r["variant"] for r in doc["runs"]] == ["involute", "pinned"]
    assert len(doc["comparison"]["ratio_a_over_b"]["amplitudes"]["order2"]["force_N"]) == 3
    capsys.readouterr()
    out2 = tmp_path / "self"
    assert main(["compare", str(two_runs[0]), str(two_runs[0]), "--out", str(out2), "--no-static", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)["comparison"]["ratio_a_over_b"]
    assert r["torque_rms"] == 1.0 and r["amplitudes"]["order1"]["displacement_m"] == [1.0, 1.0, 1.0]


@pytest.mark.parametrize("argv, needle", [
    (["analyze", "missing.npz", "--out", "o"], "no such file"),
    (["analyze", "run.txt", "--out", "o"], "unknown run format"),
    (["polygonal-sweep", "--speeds", "3:1:0.5", "--out", "o"], "--speeds"),
    (["polygonal-sweep", "--speeds", "1,x", "--out", "o"], "--speeds"),
    (["polygonal-sweep", "--speeds", "2", "--out", "o"], "at least two speeds"),
])
def test_bad_input_is_one_line_error(tmp_path, monkeypatch, capsys, argv, needle):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "run.txt").write_text("x")
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err and err.startswith("cvt-sim: error:")


def test_analyze_refuses_a_run_without_element_series(tmp_path, capsys):
    p = tmp_path / "g.npz"
    assert main(["run", "--config", "physical_pinned", "--duration", "0.002", "--no-elements", "--quiet",
                 "--method", "linear_implicit", "--out", str(p)]) == 0
    assert main(["analyze", str(p), "--out", str(tmp_path / "o")]) == 2
    assert "without --no-elements" in capsys.readouterr().err


def test_polygonal_sweep_writes_the_resonance_map(tmp_path, capsys):
    out = tmp_path / "sw"
    assert main(["polygonal-sweep", "--speeds", "2.0,2.5", "--method", "linear_implicit", "--warmup", "0.05",
                 "--window", "0.12", "--workers", "2", "--quiet", "--save-runs", "--out", str(out)]) == 0
    assert "geometric mean" in capsys.readouterr().out
    for f in ("resonance_map", "landing_dh"):
        assert (out / f"{f}.png").stat().st_size > 0
        rows = (out / f"{f}.csv").read_text().splitlines()
        assert len(rows) == 3
    doc = json.loads((out / "sweep.json").read_text())
    assert doc["speeds_m_per_s"] == [2.0, 2.5] and len(doc["runs"]) == 4
    assert {r["variant"] for r in doc["runs"]} == {"involute", "pinned"}
    # --save-runs: every run's window as .npz, which analyses exactly as the sweep's own summary
    assert sorted(p.name for p in (out / "npz").iterdir()) == ["involute_2.5.npz", "involute_2.npz",
                                                              "pinned_2.5.npz", "pinned_2.npz"]
    assert main(["compare", str(out / "npz" / "involute_2.npz"), str(out / "npz" / "pinned_2.npz"),
                 "--out", str(tmp_path / "cmp")]) == 0
    cmp = json.loads((tmp_path / "cmp" / "compare.json").read_text())
    by = {(r["variant"], r["setup"]["speed_m_per_s"]): r for r in doc["runs"]}
    for run, variant in zip(cmp["runs"], ("involute", "pinned")):
        assert run["polygonal"]["f_p_Hz"] == by[(variant, 2.0)]["polygonal"]["f_p_Hz"]
        assert run["amplitudes"] == by[(variant, 2.0)]["amplitudes"]


def test_analyze_a_real_recording_and_log_the_results_back(tmp_path, capsys):
    """A real ``cvt-sim run --rrd`` recording (Rerun SDK reader) analyses exactly as the same run's ``.npz``;
    ``--log-rrd`` writes the results as ``/analysis`` entities into a recording with the source's id."""
    import numpy as np
    from rerun.chunk import RrdReader

    from cvt_sim.analysis.rrd_log import point_name
    from cvt_sim.telemetry.reader import load_run, read_chunks

    rrd, npz = tmp_path / "run.rrd", tmp_path / "run.npz"
    assert main(["run", "--config", "physical_pinned", "--rrd", str(rrd), "--out", str(npz), *RUN_ARGS]) == 0
    assert main(["analyze", str(rrd), "--out", str(tmp_path / "a_rrd"), "--t-start", "0.01", "--log-rrd"]) == 0
    assert "logged the analysis under /analysis" in capsys.readouterr().out
    s_rrd = json.loads((tmp_path / "a_rrd" / "summary.json").read_text())
    # --- the results, logged back --------------------------------------------------------------
    out = tmp_path / "a_rrd" / "analysis.rrd"
    assert s_rrd["analysis_rrd"] == str(out)
    src, dst = RrdReader(str(rrd)).recordings()[0], RrdReader(str(out)).recordings()[0]
    assert (dst.application_id, dst.recording_id) == (src.application_id, src.recording_id)
    temporal, static, _ = read_chunks(out)
    assert set(static) >= {"/analysis/summary", "/analysis/polygonal/f_p",
                           f"/analysis/spectra/force/{point_name(-0.04)}"}
    assert json.loads(static["/analysis/summary"]["json"].to_pylist()[-1][0])["amplitudes"] == s_rrd["amplitudes"]
    (parts,) = temporal[f"/analysis/span/displacement/{point_name(0.0)}"].values()
    t0, t1 = s_rrd["window_s"]
    a = load_run(rrd)
    assert sum(len(t) for t, _ in parts) == np.count_nonzero((a.t >= t0) & (a.t <= t1))   # every record of the window
    assert min(int(t.min()) for t, _ in parts) == int(round(t0 * 1e9))           # on the run's sim_time
    assert len(temporal["/analysis/landing/dh"]["Scalars:scalars"][0][0]) == s_rrd["landing"]["n"]
    # --- the same analysis as the run's .npz ----------------------------------------------------
    b = load_run(npz)
    for k in ("poses", "velocities", "joint_force_N"):      # the same records in both files
        assert np.array_equal(a.series[k], b.series[k]), k
    assert main(["analyze", str(npz), "--out", str(tmp_path / "a_npz"), "--t-start", "0.01", "--json"]) == 0
    s_npz = json.loads(capsys.readouterr().out)
    for key in ("polygonal", "amplitudes", "span_modes", "torque_secondary", "landing"):
        assert s_rrd[key] == s_npz[key], key                  # float64 round trip through Rerun is exact


def test_log_rrd_refuses_a_bad_path_before_analysing(two_runs, tmp_path, capsys):
    assert main(["analyze", str(two_runs[0]), "--out", str(tmp_path / "o"), "--log-rrd", str(tmp_path / "x.txt")]) == 2
    err = capsys.readouterr().err
    assert "--log-rrd" in err and ".rrd" in err and "Traceback" not in err
