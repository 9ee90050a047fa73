"""``cvt-sim run --scenario NAME --rrd FILE``: the software-in-the-loop run's recording."""
from __future__ import annotations

import numpy as np


def test_a_sil_run_records_to_rrd_with_the_controller_beside_the_plant(tmp_path, capsys, verify):
    """``cvt-sim run --scenario --rrd``: a recording that verifies, the plant's series as ``cvt-sim run --rrd``
    writes them (read back by ``load_run``) and the controller's record of every period under ``/tcu``, equal
    to the ``.npz`` of the same run."""
    from rerun.chunk import RrdReader

    from cvt_sim.cli import main
    from cvt_sim.telemetry import load_run
    from cvt_sim.telemetry.schema import TCU_PREFIX
    out, rrd = tmp_path / "sil.npz", tmp_path / "sil.rrd"
    assert main(["run", "--scenario", "kickdown", "--duration", "0.02", "--out", str(out), "--rrd", str(rrd)]) == 0
    assert "wrote" in capsys.readouterr().out
    assert verify(rrd)[0] == 0
    rec = load_run(rrd)
    z = np.load(out)
    assert len(rec.t) == len(z["t"])                                  # one plant record per period
    assert np.array_equal(rec.series["ratio_geometric"], z["ratio_geometric"])
    chunks = [c for c in RrdReader(str(rrd)).stream().to_chunks() if c.entity_path == f"{TCU_PREFIX}/thrust_ratio_command"]
    assert chunks, "no controller series in the recording"
    kappa = np.concatenate([np.asarray(c.to_record_batch().column(c.to_record_batch().schema.names[-1]).to_pylist(),
                                       dtype=object) for c in chunks])
    vals = np.array([float(np.ravel(v)[0]) for v in kappa])
    assert np.array_equal(vals, z["thrust_ratio_command"])
