"""Polygonal-action spectra of span forces and pulley torque ripple (thesis Figs. 33 and 34).

The thesis analyses "the forces in the y_e direction applied to the chain elements
as they travel along the chain span".  Here the y-force on an element is the sum
of its two joint forces (span elements touch no sheave); the signal is sampled
Eulerian -- the element nearest a fixed observation point of the tight (top)
span, mid-way between the pulleys by default -- so consecutive elements passing
the point give the polygonal frequency and its orders.  The polygonal frequency
is counted from the pitch passings (:func:`cvt_sim.analysis.polygonal.polygonal_frequency`),
not ``v / p`` from the mean element speed (biased 1-2 % by the polygonal speed
variation); lines are searched within +-3 % of each order (validation-targets V8);
the torque ripple is the low-passed peak-to-peak.  :func:`cvt_sim.analysis.analyze`
gives the full set (band powers, span points, span modes, entry kinematics).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .simulate import Result


@dataclass(frozen=True)
class SpanSpectrum:
    freq_Hz: np.ndarray
    amplitude_N: np.ndarray          # single-sided amplitude spectrum of the y-force (Hann window, coherent gain removed)
    polygonal_Hz: float              # counted pitch passings per second at mid-span
    signal_N: np.ndarray
    t_s: np.ndarray


def span_force_spectrum(res: Result, pitch_m: float, x_obs_m: float = 0.0, t_start_s: float = 0.0) -> SpanSpectrum:
    """Spectrum of the y-force on the element passing ``x_obs_m`` on the top span (needs element series)."""
    if "poses" not in res.series or "joint_force_N" not in res.series:
        raise ValueError("span_force_spectrum needs a run recorded with element series")
    keep = res.t >= t_start_s
    t = res.t[keep]
    if t.size < 16:
        raise ValueError("too few records after t_start_s for a spectrum")
    dt = np.diff(t)
    if not np.allclose(dt, dt[0], rtol=1e-6):
        raise ValueError("records must be evenly spaced")
    poses = res.series["poses"][keep]
    fy_joint = res.series["joint_force_N"][keep][:, :, 1]
    fy = fy_joint - np.roll(fy_joint, 1, axis=1)      # front joint on i minus the front joint of i-1
    x, y = poses[:, :, 0], poses[:, :, 1]
    idx = np.argmin(np.where(y > 0, np.abs(x - x_obs_m), np.inf), axis=1)
    sig = fy[np.arange(idx.size), idx]
    win = np.hanning(sig.size)
    spec = np.abs(np.fft.rfft((sig - sig.mean()) * win)) * 2.0 / win.sum()
    freq = np.fft.rfftfreq(sig.size, dt[0])
    from dataclasses import replace
    from ..params import load_config
    from .io import Run
    from .polygonal import Geometry, polygonal_frequency, window
    g = replace(Geometry.from_config(load_config(res.config)), pitch_m=pitch_m)
    w = window(Run("<result>", res.t, res.series, dict(res.meta)), t_start_s)
    return SpanSpectrum(freq, spec, polygonal_frequency(w, g).f_p_Hz, sig, t)


def order_amplitude(s: SpanSpectrum, order: int, band: float = 0.03) -> tuple[float, float]:
    """Largest amplitude and its frequency within ``+-band`` of ``order x v/p``."""
    f0 = order * s.polygonal_Hz
    m = (s.freq_Hz > (1 - band) * f0) & (s.freq_Hz < (1 + band) * f0)
    if not np.any(m):
        raise ValueError(f"no spectral line near order {order} ({f0:.1f} Hz): record faster or longer")
    k = int(np.argmax(s.amplitude_N[m]))
    return float(s.amplitude_N[m][k]), float(s.freq_Hz[m][k])


def torque_ripple(res: Result, pulley: int = 1, t_start_s: float = 0.0, cutoff_Hz: float = 2000.0) -> float:
    """Low-passed (``cutoff_Hz``) peak-to-peak chain torque on a pulley (0 primary, 1 secondary) [N m]."""
    from .io import Run
    from .polygonal import torque_ripple as _ripple, window
    return _ripple(window(Run("<result>", res.t, res.series, dict(res.meta)), t_start_s), pulley, cutoff_Hz).pp_lowpass_Nm
