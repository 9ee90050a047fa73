"""The polygonal-action tools on signals whose answers are known (no simulation)."""
from __future__ import annotations

import json
import math

import numpy as np
import pytest

from cvt_sim.analysis import RunReadError, load_run
from cvt_sim.analysis.io import Run
from cvt_sim.analysis.polygonal import (Geometry, band_amplitude, polygonal_frequency, span_frame, span_modes,
                                        span_signals, spectrum, torque_ripple, window)
from cvt_sim.params import load_config

FS_HZ = 10_000.0
BAND_AMP_REL_TOL = 0.01        # a Hann-windowed line keeps > 99.9 % of its power within +-2 bins
PASSING_REL_TOL = 1e-9         # crossing times interpolated exactly for uniform straight motion
LOWPASS_PP_REL_TOL = 0.02      # a 300 Hz tone through a 2 kHz 4th-order zero-phase Butterworth


def _rigid_span(v=2.0, duration=0.2, wobble_m=0.0, f_wobble=0.0):
    """Top span of elements at y = R moving in +x at speed v (pitch 9.33 mm), optional standing wobble."""
    cfg = load_config("physical_pinned")
    g = Geometry.from_config(cfg)
    r = 0.0594
    t = np.arange(0.0, duration, 1.0 / FS_HZ)
    n = 40
    x = (np.arange(n)[None, :] * g.pitch_m + v * t[:, None]) % (n * g.pitch_m) - 0.5 * n * g.pitch_m
    y = np.full_like(x, r) + wobble_m * np.sin(2 * math.pi * f_wobble * t)[:, None] * np.cos(math.pi * x / 0.168)
    poses = np.stack([x, y, np.zeros_like(x)], axis=-1)
    vel = np.zeros_like(poses)
    vel[..., 0] = v
    s = {"poses": poses, "velocities": vel, "pulley": np.zeros(x.shape, dtype=np.int64),
         "joint_force_N": np.zeros(x.shape + (2,)), "tension_N": np.full(x.shape, 1000.0),
         "contact_radius_m": np.full((t.size, 2), r), "pulley_speed_rad_per_s": np.full((t.size, 2), v / r),
         "chain_speed_m_per_s": np.full(t.size, v), "ratio_speed": np.ones(t.size),
         "sheave_travel_m": np.zeros((t.size, 2)), "chain_torque_Nm": np.zeros((t.size, 2))}
    return Run("<synthetic>", t, s, {}, cfg), g


@pytest.mark.parametrize("f0", [250.0, 251.3, 252.5])
def test_band_amplitude_is_independent_of_the_bin_offset(f0):
    t = np.arange(0.0, 0.5, 1.0 / FS_HZ)
    x = 3.0 * np.sin(2 * math.pi * f0 * t) + 0.5 * np.sin(2 * math.pi * 2.2 * f0 * t)
    assert band_amplitude(spectrum(x, FS_HZ), f0) == pytest.approx(3.0, rel=BAND_AMP_REL_TOL)


def test_band_amplitude_of_absent_order_is_small():
    t = np.arange(0.0, 0.5, 1.0 / FS_HZ)
    x = 3.0 * np.sin(2 * math.pi * 250.0 * t)
    assert band_amplitude(spectrum(x, FS_HZ), 500.0) < 1e-3 * 3.0


def test_counted_passings_give_v_over_p():
    run, g = _rigid_span(v=2.0)
    w = window(run)
    fq = polygonal_frequency(w, g)
    assert fq.f_p_Hz == pytest.approx(2.0 / g.pitch_m, rel=PASSING_REL_TOL)
    assert fq.n_passings >= 3


def test_span_displacement_sees_the_standing_wobble():
    amp, f = 20e-6, 180.0
    run, g = _rigid_span(v=2.0, duration=0.3, wobble_m=amp, f_wobble=f)
    w = window(run)
    fr = span_frame(w, g)
    sig = span_signals(w, g, fr, points_m=(0.0,))
    a = band_amplitude(spectrum(sig.displacement_m[:, 0], w.fs), f)
    # the chain line at mid-span is interpolated between CGs on the cos(pi x / 0.168) shape
    assert a == pytest.approx(amp, rel=0.02)


def test_moving_string_modes():
    run, g = _rigid_span(v=2.0)
    w = window(run)
    fr = span_frame(w, g)
    md = span_modes(w, g, fr)
    c = math.sqrt(1000.0 / g.linear_density_kg_per_m)
    f1 = c * (1 - (2.0 / c) ** 2) / (2 * fr.length_m)
    assert md.f_n_Hz[0] == pytest.approx(f1, rel=1e-12)
    assert md.f_n_Hz[2] == pytest.approx(3 * f1, rel=1e-12)


def test_torque_ripple_rms_and_lowpassed_peak_to_peak():
    run, _ = _rigid_span(duration=0.3)
    t = run.t
    tq = 10.0 + 2.0 * np.sin(2 * math.pi * 300.0 * t) + 5.0 * np.sin(2 * math.pi * 4500.0 * t)
    run.series["chain_torque_Nm"] = np.column_stack([np.zeros_like(t), tq])
    r = torque_ripple(window(run), 1, 2000.0)
    assert r.mean_Nm == pytest.approx(10.0, abs=1e-2)
    assert r.rms_Nm == pytest.approx(math.sqrt(2.0 ** 2 / 2 + 5.0 ** 2 / 2), rel=1e-2)
    assert r.pp_raw_Nm > 10.0
    assert r.pp_lowpass_Nm == pytest.approx(4.0, rel=LOWPASS_PP_REL_TOL)


def test_lowpass_cutoff_above_nyquist_is_refused():
    run, _ = _rigid_span()
    with pytest.raises(RunReadError, match="Nyquist"):
        torque_ripple(window(run), 1, 6000.0)


def test_load_run_errors(tmp_path):
    with pytest.raises(RunReadError, match="no such file"):
        load_run(tmp_path / "missing.npz")
    (tmp_path / "x.csv").write_text("a")
    with pytest.raises(RunReadError, match="unknown run format"):
        load_run(tmp_path / "x.csv")
    np.savez(tmp_path / "bare.npz", a=np.zeros(3))
    with pytest.raises(RunReadError, match="not a cvt-sim run"):
        load_run(tmp_path / "bare.npz")
    np.savez(tmp_path / "noconf.npz", t=np.zeros(3), meta=np.array(json.dumps({})))
    with pytest.raises(RunReadError, match="configuration"):
        load_run(tmp_path / "noconf.npz")


def test_rrd_goes_through_the_telemetry_reader(tmp_path, monkeypatch):
    """Run files are read by the one reader, ``cvt_sim.telemetry.load_run``; decimated element series set
    the time base of the analysis."""
    import cvt_sim.analysis.io as io
    from cvt_sim.telemetry.reader import RunData

    t = np.arange(10) * 1e-4
    p = tmp_path / "r.rrd"
    rec = RunData(str(p), t, {"chain_speed_m_per_s": np.arange(10.0)}, {"config": "physical_pinned"},
                  element_t=t[::2], element_series={"poses": np.zeros((5, 75, 3))})
    seen = []
    monkeypatch.setattr(io, "read_run_file", lambda path: seen.append(path) or rec)
    run = load_run(p)
    assert seen == [p]
    assert np.array_equal(run.t, t[::2])
    assert np.array_equal(run.series["chain_speed_m_per_s"], [0.0, 2.0, 4.0, 6.0, 8.0])
    assert run.series["poses"].shape == (5, 75, 3) and run.config.name == "physical_pinned"
