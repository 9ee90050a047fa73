"""The engine without physics: every outcome recorded, resume by key, consolidated tables."""
from __future__ import annotations

import json

import pandas as pd
import pytest

from cvt_sim.sweep import run_points, stored_rows
from cvt_sim.sweep.engine import POINTS_DIR, RESULTS_CSV, RESULTS_PARQUET

CALLS: list[float] = []


def square(point):
    CALLS.append(point["x"])
    if point["x"] < 0:
        raise ArithmeticError("negative x")
    return {"status": "ok", "y": point["x"] ** 2}


def points(xs):
    return [{"x": float(x)} for x in xs]


def test_serial_run_records_every_point_and_an_exception_as_error(tmp_path):
    CALLS.clear()
    run = run_points(points([1, -2, 3]), square, tmp_path, serial=True, progress=False)
    t = run.table
    assert list(t["index"]) == [0, 1, 2] and list(t["status"]) == ["ok", "error", "ok"]
    assert t.loc[1, "message"].startswith("ArithmeticError: negative x")
    assert t.loc[2, "y"] == 9.0 and run.ran == 3 and run.skipped == 0
    back = pd.read_parquet(tmp_path / RESULTS_PARQUET)
    pd.testing.assert_frame_equal(back, pd.read_csv(tmp_path / RESULTS_CSV), check_dtype=False)
    assert back.loc[2, "y"] == 9.0


def test_resume_runs_only_the_missing_points(tmp_path):
    CALLS.clear()
    run_points(points([1, 2]), square, tmp_path, serial=True, progress=False)
    # a sweep killed before it consolidated: only the per-point files are there
    (tmp_path / RESULTS_PARQUET).unlink()
    CALLS.clear()
    run = run_points(points([1, 2, 3, 4]), square, tmp_path, serial=True, progress=False)
    assert CALLS == [3.0, 4.0] and run.ran == 2 and run.skipped == 2
    assert list(run.table["y"]) == [1.0, 4.0, 9.0, 16.0]
    # a point file cut by a kill is run again
    pid = run.table.loc[3, "point_id"]
    (tmp_path / POINTS_DIR / f"{pid}.json").write_text('{"point_id": "')
    (tmp_path / RESULTS_PARQUET).unlink()
    CALLS.clear()
    run_points(points([1, 2, 3, 4]), square, tmp_path, serial=True, progress=False)
    assert CALLS == [4.0]
    assert set(stored_rows(tmp_path)) == set(run.table["point_id"])


def stop_at_three(point):
    if point["x"] == 3:
        raise KeyboardInterrupt
    return {"status": "ok", "y": point["x"]}


def test_ctrl_c_keeps_the_finished_points(tmp_path):
    run = run_points(points([1, 2, 3, 4]), stop_at_three, tmp_path, serial=True, progress=False)
    assert run.interrupted and run.ran == 2 and list(run.table["y"]) == [1.0, 2.0]
    assert len(pd.read_parquet(tmp_path / RESULTS_PARQUET)) == 2
    CALLS.clear()
    again = run_points(points([1, 2, 3, 4]), square, tmp_path, serial=True, progress=False)
    assert CALLS == [3.0, 4.0] and not again.interrupted and len(again.table) == 4


def test_duplicate_points_are_refused(tmp_path):
    with pytest.raises(ValueError, match="same point more than once"):
        run_points(points([1, 1]), square, tmp_path, serial=True, progress=False)


def test_point_files_are_plain_json(tmp_path):
    run = run_points(points([5]), square, tmp_path, serial=True, progress=False)
    row = json.loads((tmp_path / POINTS_DIR / f"{run.table.loc[0, 'point_id']}.json").read_text())
    assert row["y"] == 25.0 and row["status"] == "ok" and row["wall_s"] >= 0
