"""Offline recordings (``cvt-sim run --rrd``): round trip through ``rerun.chunk.RrdReader``, blueprint, signals."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from cvt_sim.cli import main
from cvt_sim.telemetry import VIEW_NAMES, load_run
from cvt_sim.telemetry.reader import read_chunks
from cvt_sim.telemetry.schema import STATE_ENTITY, TIMELINE

SIGNAL_WAIT_S = 180          # settle-free start + compile-cache load, on a loaded 2-core machine


def _run(tmp_path, state, *extra):
    out, rrd = tmp_path / "r.npz", tmp_path / "r.rrd"
    rc = main(["run", "--config", "thesis_pinned", "--load-state", str(state), "--duration", "0.003",
               "--record-dt", "2e-5", "--out", str(out), "--rrd", str(rrd), "--quiet", "--json", *extra])
    assert rc == 0
    return out, rrd


def test_every_series_reads_back_equal(tmp_path, thesis_state, capsys, verify):
    """Same records to .npz and .rrd: every series of the .npz comes back from the .rrd bit-equal."""
    out, rrd = _run(tmp_path, thesis_state)
    summary = json.loads(capsys.readouterr().out)
    assert summary["records"] > 100
    npz, rec = load_run(out), load_run(rrd)
    assert np.array_equal(rec.t, npz.t)                         # t = step * dt, exactly
    for name, v in npz.series.items():
        assert name in rec.series, name
        assert rec.series[name].dtype.kind == v.dtype.kind, name
        assert np.array_equal(rec.series[name], v, equal_nan=True), name
    # and the recording's own extra series: commanded pressures, pin counts
    assert rec.series["clamp_pressure_Pa"].shape == (len(rec.t), 2)
    assert np.array_equal(rec.series["pin_counts"][:, 0], (npz.series["stick"] == 2).sum(axis=1))
    assert verify(rrd)[0] == 0


def test_timeline_is_integer_nanoseconds_of_sim_time(tmp_path, thesis_state):
    _, rrd = _run(tmp_path, thesis_state)
    from rerun.chunk import RrdReader
    chunks = [c for c in RrdReader(str(rrd)).stream().to_chunks() if c.entity_path == STATE_ENTITY]
    assert chunks and all(c.timeline_names == [TIMELINE] for c in chunks)
    col = chunks[0].to_record_batch().column(TIMELINE)
    assert str(col.type) == "duration[ns]"
    t_ns = np.concatenate([c.to_record_batch().column(TIMELINE).cast("int64").to_numpy() for c in chunks])
    rec = load_run(rrd)
    assert np.array_equal(t_ns, np.rint(rec.element_t * 1e9).astype(np.int64))


def test_element_decimation(tmp_path, thesis_state):
    """--element-dt keeps every k-th frame of the element series; the scalars keep every record."""
    out, rrd = _run(tmp_path, thesis_state, "--element-dt", "1e-4")
    npz, rec = load_run(out), load_run(rrd)
    k = rec.meta["element_every"]
    assert k == 5 and "poses" not in rec.series
    assert np.array_equal(rec.element_t, npz.t[::k])
    for name in ("poses", "tension_N", "stick", "normal_force_N", "joint_force_N"):
        assert np.array_equal(rec.element_series[name], npz.series[name][::k]), name


def test_blueprint_is_in_the_recording(tmp_path, thesis_state):
    _, rrd = _run(tmp_path, thesis_state)
    _, static, views = read_chunks(rrd)
    for want in VIEW_NAMES:
        assert any(v.startswith(want) for v in views), (want, views)
    # the pulley geometry is static: logged once, on no timeline
    assert "/chain2d/pulleys/primary" in static and "/chain2d/pulleys/centres" in static


def test_bad_rrd_path_is_one_line_error(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("")
    assert main(["run", "--rrd", str(blocker / "sub" / "x.rrd")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("cvt-sim: error: --rrd") and "cannot write" in err and err.count("\n") == 1
    assert main(["run", "--rrd", str(tmp_path / "x.txt")]) == 2
    assert ".rrd" in capsys.readouterr().err


def test_npz_that_would_not_fit_in_memory_is_refused(tmp_path, thesis_state, capsys):
    rc = main(["run", "--config", "thesis_pinned", "--load-state", str(thesis_state), "--duration", "600",
               "--out", str(tmp_path / "x.npz")])
    assert rc == 2 and "--rrd" in capsys.readouterr().err


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_signal_mid_run_leaves_a_valid_recording(tmp_path, thesis_state, rerun_env, verify, sig):
    """SIGINT / SIGTERM during a long run: exit 130, `rerun rrd verify` passes, records up to the signal."""
    rrd = tmp_path / "long.rrd"
    log = tmp_path / "err.txt"
    cmd = [sys.executable, "-m", "cvt_sim.cli", "run", "--config", "thesis_pinned", "--load-state",
           str(thesis_state), "--duration", "600", "--rrd", str(rrd)]
    with open(log, "w") as err:
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=err, start_new_session=True, env=rerun_env)
        deadline = time.monotonic() + SIGNAL_WAIT_S
        while "simulating" not in log.read_text() and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.2)
        time.sleep(2.0)
        os.killpg(proc.pid, sig)
        try:
            rc = proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            raise
    assert rc == 130, log.read_text()
    assert "interrupted" in log.read_text()
    code, text = verify(rrd)
    assert code == 0, text
    rec = load_run(rrd)
    assert rec.meta["interrupted"] is True
    assert rec.t.size >= 3 and rec.t[-1] == pytest.approx(rec.meta["t_end_s"], abs=rec.meta["dt_s"] * 300)
    assert rec.element_series["poses"].shape[1:] == (75, 3)


def test_chain_figure_from_read_back_data(tmp_path, thesis_state):
    """The README's chain figure is drawn from a recording's read-back element frames."""
    from cvt_sim.telemetry.figures import chain_figure
    _, rrd = _run(tmp_path, thesis_state)
    png = tmp_path / "chain.png"
    chain_figure(rrd, t=0.002, out=png)
    assert png.stat().st_size > 10_000


def test_scalar_only_records_equal_the_npz(tmp_path, thesis_state):
    """An .rrd-only run takes the cheap scalar path on records without an element frame: same values."""
    out, rrd = tmp_path / "r.npz", tmp_path / "r.rrd"
    common = ["run", "--config", "thesis_pinned", "--load-state", str(thesis_state), "--duration", "0.003",
              "--record-dt", "2e-5", "--quiet", "--json"]
    assert main([*common, "--out", str(out)]) == 0
    assert main([*common, "--rrd", str(rrd), "--element-dt", "1e-4"]) == 0
    npz, rec = load_run(out), load_run(rrd)
    k = rec.meta["element_every"]
    assert k == 5
    assert np.array_equal(rec.t, npz.t)
    scalars = [name for name in npz.series if name in rec.series]
    assert {"chain_torque_Nm", "contact_radius_m", "ratio_geometric", "efficiency", "power_in_W",
            "energy_E_numerical_J"} <= set(scalars)
    for name in scalars:
        assert np.array_equal(rec.series[name], npz.series[name], equal_nan=True), name
    assert np.array_equal(rec.series["pin_counts"][:, 0], (npz.series["stick"] == 2).sum(axis=1))
    assert np.array_equal(rec.series["pin_counts"][:, 2], (npz.series["pulley"] > 0).sum(axis=1))
    for name in ("poses", "tension_N", "stick"):
        assert np.array_equal(rec.element_series[name], npz.series[name][::k]), name


def test_link_strips_have_the_arrow_type_the_viewer_draws():
    """The viewer skips line strips whose Arrow type differs from the SDK's (nullability included)."""
    import rerun as rr
    from cvt_sim.telemetry import tree
    col = tree.strips_column(np.zeros((4, 2, 2)), np.array([2, 2]))
    sdk = rr.components.LineStrip2DBatch([np.zeros((2, 2))]).as_arrow_array().type
    assert col.as_arrow_array().type.value_type == sdk        # rows of strips; each strip as the SDK logs it


SMALL_BLOCK_RECORDS = 16     # many blocks in a short run: every block boundary of the writer is exercised
SMALL_BLOCK_FRAMES = 4


def test_no_array_is_written_after_it_was_logged(tmp_path, thesis_state, monkeypatch):
    """The SDK may keep a logged numpy array without copying it until its batcher writes it: the writer must
    never write into an array it has handed over (a reused block buffer once overwrote logged rows)."""
    from cvt_sim.telemetry import writer
    handed: list[tuple[np.ndarray, np.ndarray]] = []

    def keep(value):
        if isinstance(value, np.ndarray):
            handed.append((value, value.copy()))
        elif isinstance(value, dict):
            for v in value.values():
                keep(v)

    def spy(fn):
        def wrapped(*args, **kwargs):
            for v in (*args, *kwargs.values()):
                keep(v)
            return fn(*args, **kwargs)
        return wrapped

    monkeypatch.setattr(writer, "BLOCK_RECORDS", SMALL_BLOCK_RECORDS)
    monkeypatch.setattr(writer, "BLOCK_FRAMES", SMALL_BLOCK_FRAMES)
    monkeypatch.setattr(writer.tree, "log_scalar_block", spy(writer.tree.log_scalar_block))
    monkeypatch.setattr(writer.tree, "log_element_block", spy(writer.tree.log_element_block))
    out, rrd = _run(tmp_path, thesis_state)
    assert len(handed) > 20
    changed = [i for i, (a, snap) in enumerate(handed) if not np.array_equal(a, snap, equal_nan=True)]
    assert not changed, f"{len(changed)} of {len(handed)} logged arrays were overwritten afterwards"
    npz, rec = load_run(out), load_run(rrd)            # and the file holds every record, in order
    for name, v in npz.series.items():
        assert np.array_equal(rec.series[name], v, equal_nan=True), name
