"""Log a polygonal analysis back into a Rerun recording, as its own entities under ``/analysis``.

``cvt-sim analyze RUN.rrd --out DIR --log-rrd [FILE.rrd]`` writes the results to a new
``.rrd`` that carries the *same* application and recording id as the analysed
recording, so that opening both files in the viewer (``rerun RUN.rrd FILE.rrd``)
shows the analysis in the same recording, on the same ``sim_time`` timeline as the
run's own series.  The source file is never rewritten.  For an ``.npz`` run a new
recording id is used.

Entities (SI units, as the telemetry tree):

* ``/analysis/summary``: the JSON summary (``AnyValues``) and a text digest (``TextDocument``), static;
* ``/analysis/span/displacement/<point>`` and ``/analysis/span/force/<point>``: the transverse
  displacement [m] and y_e force [N] at each observation point, over ``sim_time``;
* ``/analysis/torque/secondary``: the secondary chain torque and its low-passed ripple [N m];
* ``/analysis/landing/dh`` and ``/analysis/landing/incidence``: one value per entering pin, at its landing time;
* ``/analysis/spectra/displacement/<point>``, ``/analysis/spectra/force/<point>``: amplitude
  spectra (``BarChart`` over frequency in Hz), static; ``/analysis/polygonal/f_p``: ``f_p``, its
  second order and the span modes ``f_n`` [Hz] as a static ``AnyValues``.
"""
from __future__ import annotations

import json
import uuid
from pathlib import Path
from typing import Any

import numpy as np

ROOT = "/analysis"
SPECTRUM_MAX_HZ_ORDERS = 3.0      # spectra are logged up to this many times f_p (the orders and the modes between)


def point_name(p: float) -> str:
    """Entity-safe name of a span point, e.g. ``s_-0.040m``."""
    return f"s_{p:+.3f}m".replace("+", "p").replace("-", "m").replace(".", "_")


def source_ids(path: str | Path) -> tuple[str, str]:
    """Application and recording id of an ``.rrd`` (its first recording store); a new id for anything else."""
    from ..telemetry.schema import APP_ID
    p = Path(path)
    if p.suffix == ".rrd":
        from rerun.chunk import RrdReader
        recs = RrdReader(str(p)).recordings()
        if recs:
            return str(recs[0].application_id), str(recs[0].recording_id)
    return APP_ID, uuid.uuid4().hex


def digest(s: dict[str, Any]) -> str:
    po, md, tq, ld = s["polygonal"], s["span_modes"], s["torque_secondary"], s["landing"]
    lines = [f"# Polygonal analysis: {s['label']} ({s['variant']})",
             f"window {s['window_s'][0]:.4g}-{s['window_s'][1]:.4g} s",
             f"f_p = {po['f_p_Hz']:.2f} Hz counted ({po['n_passings']} passings), f_p/f_1 = {md['f_p_over_f1']:.3f}",
             f"span tension {md['tension_N']:.1f} N, f_1 = {md['f_n_Hz'][0]:.1f} Hz"]
    for o in ("order1", "order2"):
        a = s["amplitudes"][o]
        lines.append(f"{o}: displacement " + ", ".join(f"{x * 1e6:.2f}" for x in a["displacement_m"]) + " um, force "
                     + ", ".join(f"{x:.3f}" for x in a["force_N"]) + f" N at {s['span_points_m']} m")
    lines.append(f"secondary torque ripple RMS {tq['rms_Nm']:.3f} N m, low-passed p-p {tq['pp_lowpass_Nm']:.3f} N m")
    lines.append(f"landing dh {ld['dh_mean_m'] * 1e3:.4f} mm over {ld['n']} pins")
    return "\n\n".join(lines)


def log_analysis(an, path: str | Path, source: str | Path, summary: dict[str, Any] | None = None) -> Path:
    """Write the analysis ``an`` (:class:`cvt_sim.analysis.polygonal.Analysis`) to ``path`` (a new ``.rrd``)."""
    import rerun as rr
    from ..telemetry.recording import check_writable
    from ..telemetry.tree import seconds_to_ns, sim_time
    from .. import jsonsafe

    out = check_writable(path, "--log-rrd")
    app_id, rec_id = source_ids(source)
    s = summary if summary is not None else an.summary()
    rec = rr.RecordingStream(app_id, recording_id=rec_id)
    rec.set_sinks(rr.FileSink(str(out)))
    try:
        rec.log(f"{ROOT}/summary", rr.AnyValues(json=jsonsafe.dumps(s, sort_keys=True)), static=True)
        rec.log(f"{ROOT}/summary", rr.TextDocument(digest(s), media_type=rr.MediaType.MARKDOWN), static=True)
        t_ns = seconds_to_ns(an.snapshot_t_s)
        for j, p in enumerate(an.span.points_m):
            for kind, arr, unit in (("displacement", an.span.displacement_m, "m"), ("force", an.span.force_N, "N")):
                ent = f"{ROOT}/span/{kind}/{point_name(p)}"
                rec.log(ent, rr.SeriesLines(names=f"{kind} at {p:+g} m [{unit}]"), static=True)
                rr.send_columns(ent, indexes=[sim_time(t_ns)],
                                columns=rr.Scalars.columns(scalars=np.asarray(arr[:, j], dtype=np.float64)),
                                recording=rec)
        tt, raw, lp = an.torque_series
        ent = f"{ROOT}/torque/secondary"
        rec.log(ent, rr.SeriesLines(names=["chain torque [N m]", f"low-passed <= {an.torque.cutoff_Hz:g} Hz [N m]"]),
                static=True)
        rr.send_columns(ent, indexes=[sim_time(seconds_to_ns(tt))],
                        columns=rr.Scalars.columns(scalars=np.column_stack([raw, lp]).astype(np.float64)),
                        recording=rec)
        lt = seconds_to_ns(an.landings.times_s)
        for name, vals in (("dh", an.landings.dh_m), ("incidence", an.landings.incidence_rad)):
            ent = f"{ROOT}/landing/{name}"
            rec.log(ent, rr.SeriesPoints(names=f"landing {name} [{'m' if name == 'dh' else 'rad'}]"), static=True)
            rr.send_columns(ent, indexes=[sim_time(lt)],
                            columns=rr.Scalars.columns(scalars=np.asarray(vals, dtype=np.float64)), recording=rec)
        fmax = SPECTRUM_MAX_HZ_ORDERS * an.frequency.f_p_Hz
        for kind, specs in (("displacement", an.point_spectra_disp), ("force", an.point_spectra_force)):
            for p, sp in zip(an.span.points_m, specs):
                m = sp.freq_Hz <= fmax
                amp = np.sqrt(2.0 * sp.psd[m] * sp.df_Hz)        # amplitude of each bin's power
                rec.log(f"{ROOT}/spectra/{kind}/{point_name(p)}",
                        rr.BarChart(amp.astype(np.float64), abscissa=sp.freq_Hz[m].astype(np.float64)), static=True)
        f_n = [float(x) for x in an.modes.f_n_Hz]
        rec.log(f"{ROOT}/polygonal/f_p", rr.AnyValues(f_p_Hz=float(an.frequency.f_p_Hz),
                                                      f_2p_Hz=2.0 * float(an.frequency.f_p_Hz),
                                                      f_n_Hz=json.dumps(f_n)), static=True)
    finally:
        rec.flush()
        rec.disconnect()
    return out
