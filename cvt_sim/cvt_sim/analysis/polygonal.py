"""Polygonal action of a recorded run (thesis Figs. 30-34): frequency, span vibration, span modes, torque, entry.

Frames and conventions
----------------------
The analysed span is the top one (``y > 0``): it leaves the primary pulley
(centre ``(-c/2, 0)``) and enters the secondary one (centre ``(+c/2, 0)``),
moving in ``+x`` (drive clockwise, model-spec §1).  Its *span frame* is the
common tangent of the two contact circles (mean pin contact radii over the
window): unit vector ``e_s`` along travel, ``e_n`` the outward normal, origin at
the mid-point between the tangent points.  The *transverse displacement* at a
span point ``s`` is the ``e_n`` coordinate of the chain line there, linearly
interpolated between the element CGs on either side; the *transverse force* is
the net joint force on an element along its own ``y_b`` axis (the thesis's
``y_e`` force), interpolated the same way (Eulerian: a fixed observation point
that the elements pass through).  *Following single elements* (Lagrangian), the
same two quantities are taken per element while it crosses the free span.

Amplitudes are *band powers*: the one-sided power spectral density (Hann
window, mean removed) integrated over a narrow band ``order * f_p (1 +- band)``
(at least the window's main lobe), reported as the amplitude of the sinusoid of
that power, ``sqrt(2 P)``.  Unlike a peak pick, this does not depend on where a
line falls between bins.

``f_p`` is counted: the number of element CGs that cross the mid-span normal
per second (crossing times interpolated between records), not ``v / p`` from the
mean element speed (biased by the polygonal speed variation itself).  The
secondary pulley speed over the mean angular pitch of the pins in contact is
reported beside it.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
from scipy import signal

from .io import Run, RunReadError

# --- defaults (each a parameter of the functions below) ----------------------
ORDER_BAND_REL = 0.03        # validation-targets V8: line searched in a +-3 % band around order x f_p
LINE_FREQ_REL_TOL = 0.02     # V8: a spectral line within 2 % of f_p
MAIN_LOBE_BINS = 2.0         # a Hann window's main lobe is +-2 bins: the band never gets narrower
TORQUE_CUTOFF_HZ = 2000.0    # issue 8: low-pass cut-off of the torque peak-to-peak (contact rattle above)
SPAN_POINTS_M = (-0.04, 0.0, 0.04)   # V8: mid-span and +-0.04 m
SPAN_EDGE_MARGIN_PITCHES = 1.5       # free-span elements: at least this far from the tangent points
N_SPAN_MODES = 8
LAGRANGIAN_MIN_SHARE = 0.8   # a complete single-element crossing of the free span: >= 80 % of the median one
PAD_FACTOR = 8               # zero padding for locating a line's frequency (not for the band power)


@dataclass(frozen=True)
class Geometry:
    """What the analysis needs of a run's configuration (SI)."""

    pitch_m: float
    centre_distance_m: float
    pulley_contact_m: tuple[float, float]
    half_angle_rad: float
    pin_half_length_m: float
    z0_ref_m: float
    base_radius_m: float
    mass_kg: float
    n_elements: int
    variant: str

    @classmethod
    def from_config(cls, cfg) -> "Geometry":
        ch, pu = cfg.chain, cfg.pulleys
        return cls(ch.pitch_m, pu.centre_distance_m, tuple(map(float, ch.pulley_contact_m)), pu.half_angle_rad,
                   pu.pin_half_length_m, pu.z0_ref_m, ch.base_radius_m, ch.mass_kg, ch.n_elements,
                   "pinned" if ch.base_radius_m == 0.0 else "involute")

    @property
    def linear_density_kg_per_m(self) -> float:
        return self.mass_kg / self.pitch_m


# ---------------------------------------------------------------------------- windowing
@dataclass
class Window:
    """The analysed part of a run: evenly spaced records from ``t_start`` on."""

    t: np.ndarray
    s: dict[str, np.ndarray]
    dt: float

    @property
    def fs(self) -> float:
        return 1.0 / self.dt

    @property
    def duration(self) -> float:
        return float(self.t[-1] - self.t[0]) if self.t.size > 1 else 0.0


def window(run: Run, t_start_s: float | None = None, t_end_s: float | None = None) -> Window:
    """Records in ``[t_start, t_end]``; they must be evenly spaced."""
    t = np.asarray(run.t, dtype=float)
    keep = np.ones(t.size, dtype=bool)
    if t_start_s is not None:
        keep &= t >= t_start_s - 1e-12
    if t_end_s is not None:
        keep &= t <= t_end_s + 1e-12
    tw = t[keep]
    if tw.size < 64:
        raise RunReadError(f"{run.path}: only {tw.size} records in the analysis window (need >= 64)")
    d = np.diff(tw)
    if not np.allclose(d, d[0], rtol=1e-6, atol=1e-12):
        raise RunReadError(f"{run.path}: records are not evenly spaced in the analysis window")
    return Window(tw, {k: np.asarray(v)[keep] for k, v in run.series.items()}, float(d[0]))


# ---------------------------------------------------------------------------- geometry of the span
@dataclass(frozen=True)
class SpanFrame:
    origin: np.ndarray        # mid-point of the tangent points [m]
    e_s: np.ndarray           # along travel
    e_n: np.ndarray           # outward normal
    length_m: float           # tangent point to tangent point
    radii_m: tuple[float, float]

    def coords(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        dx, dy = x - self.origin[0], y - self.origin[1]
        return dx * self.e_s[0] + dy * self.e_s[1], dx * self.e_n[0] + dy * self.e_n[1]


def span_frame(w: Window, g: Geometry) -> SpanFrame:
    """Top-span tangent of the two mean contact circles over the window."""
    cr = np.asarray(w.s["contact_radius_m"], dtype=float)
    r1, r2 = float(np.nanmean(cr[:, 0])), float(np.nanmean(cr[:, 1]))
    c, h = g.centre_distance_m, 0.5 * g.centre_distance_m
    nx = (r1 - r2) / c
    ny = math.sqrt(1.0 - nx * nx)
    t1 = np.array([-h + r1 * nx, r1 * ny])
    t2 = np.array([h + r2 * nx, r2 * ny])
    d = t2 - t1
    length = float(np.hypot(*d))
    e_s = d / length
    return SpanFrame(0.5 * (t1 + t2), e_s, np.array([nx, ny]), length, (r1, r2))


def pin_points(poses: np.ndarray, a_bc) -> np.ndarray:
    """Pin-to-pulley contact points ``r + R(theta) A_bc`` [m], shape ``(..., 2)``."""
    th = poses[..., 2]
    c, s = np.cos(th), np.sin(th)
    return np.stack([poses[..., 0] + c * a_bc[0] - s * a_bc[1], poses[..., 1] + s * a_bc[0] + c * a_bc[1]], axis=-1)


def transverse_force(w: Window) -> np.ndarray:
    """Net joint force on each element along its own ``y_b`` axis (thesis ``y_e`` force) [N], ``(T, N)``."""
    jf = np.asarray(w.s["joint_force_N"])
    net = jf - np.roll(jf, 1, axis=1)            # own front joint plus the reaction of the front joint of i-1
    th = np.asarray(w.s["poses"])[:, :, 2]
    return -np.sin(th) * net[:, :, 0] + np.cos(th) * net[:, :, 1]


def _in_span(w: Window, fr: SpanFrame, g: Geometry) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    poses = np.asarray(w.s["poses"])
    s, n = fr.coords(poses[:, :, 0], poses[:, :, 1])
    half = 0.5 * fr.length_m - SPAN_EDGE_MARGIN_PITCHES * g.pitch_m
    top = (poses[:, :, 1] > 0.0) & (np.asarray(w.s["pulley"]) == 0)
    return s, n, top & (np.abs(s) <= half)


# ---------------------------------------------------------------------------- polygonal frequency
@dataclass(frozen=True)
class PolygonalFrequency:
    f_p_Hz: float                 # counted pitch passings per second at mid-span
    n_passings: int
    f_pulley_Hz: float            # secondary speed / mean angular pitch of its pins in contact
    f_mean_speed_Hz: float        # v / p from the mean element speed (biased; for comparison only)
    passing_times_s: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))


def polygonal_frequency(w: Window, g: Geometry, fr: SpanFrame | None = None) -> PolygonalFrequency:
    fr = fr or span_frame(w, g)
    poses = np.asarray(w.s["poses"])
    s, _ = fr.coords(poses[:, :, 0], poses[:, :, 1])
    top = poses[:, :, 1] > 0.0
    a, b = s[:-1], s[1:]
    cross = (a < 0.0) & (b >= 0.0) & top[:-1] & top[1:]
    k, i = np.nonzero(cross)
    frac = -a[k, i] / (b[k, i] - a[k, i])
    times = np.sort(w.t[k] + frac * w.dt)
    n = times.size
    if n < 3:
        raise RunReadError("fewer than 3 pitch passings at mid-span in the window: record longer")
    f_count = (n - 1) / float(times[-1] - times[0])
    # pulley-speed estimate: mean angular pitch of consecutive pins in contact with the secondary
    pins = pin_points(poses, g.pulley_contact_m)
    pul = np.asarray(w.s["pulley"])
    ang = np.arctan2(pins[..., 1], pins[..., 0] - 0.5 * g.centre_distance_m)
    both = (pul == 2) & (np.roll(pul, -1, axis=1) == 2)
    dang = np.abs(np.angle(np.exp(1j * (np.roll(ang, -1, axis=1) - ang))))
    gamma = float(np.mean(dang[both])) if np.any(both) else math.nan
    om = float(np.mean(np.asarray(w.s["pulley_speed_rad_per_s"])[:, 1]))
    f_pul = om / gamma if gamma > 0 else math.nan
    v = float(np.mean(w.s["chain_speed_m_per_s"]))
    return PolygonalFrequency(f_count, n, f_pul, v / g.pitch_m, times)


# ---------------------------------------------------------------------------- spectra and band power
@dataclass(frozen=True)
class Spectrum:
    freq_Hz: np.ndarray
    psd: np.ndarray               # one-sided PSD [unit^2/Hz]
    amplitude: np.ndarray         # single-sided amplitude spectrum (Hann, coherent gain removed), zero-padded
    freq_pad_Hz: np.ndarray
    df_Hz: float                  # resolution of the unpadded window


def spectrum(x: np.ndarray, fs: float) -> Spectrum:
    x = np.asarray(x, dtype=float)
    x = x - x.mean()
    f, p = signal.periodogram(x, fs=fs, window="hann", detrend=False, scaling="density")
    win = np.hanning(x.size)
    nfft = PAD_FACTOR * x.size
    amp = np.abs(np.fft.rfft(x * win, nfft)) * 2.0 / win.sum()
    return Spectrum(f, p, amp, np.fft.rfftfreq(nfft, 1.0 / fs), fs / x.size)


def averaged_spectrum(segments: list[np.ndarray], fs: float) -> Spectrum:
    """Mean of the spectra of equal-length segments (e.g. one per element crossing the span)."""
    specs = [spectrum(x, fs) for x in segments]
    s0 = specs[0]
    return Spectrum(s0.freq_Hz, np.mean([s.psd for s in specs], axis=0), np.mean([s.amplitude for s in specs], axis=0),
                    s0.freq_pad_Hz, s0.df_Hz)


def band_halfwidth_Hz(f0: float, df: float, band_rel: float = ORDER_BAND_REL) -> float:
    return max(band_rel * f0, MAIN_LOBE_BINS * df)


def band_amplitude(sp: Spectrum, f0: float, band_rel: float = ORDER_BAND_REL) -> float:
    """Amplitude ``sqrt(2 P)`` of the power ``P`` in ``f0 +- max(band_rel f0, main lobe)``."""
    hw = band_halfwidth_Hz(f0, sp.df_Hz, band_rel)
    if f0 + hw >= sp.freq_Hz[-1]:
        raise RunReadError(f"band around {f0:.1f} Hz reaches the Nyquist frequency {sp.freq_Hz[-1]:.0f} Hz: "
                           "record faster")
    m = (sp.freq_Hz >= f0 - hw) & (sp.freq_Hz <= f0 + hw)
    return float(math.sqrt(2.0 * np.sum(sp.psd[m]) * sp.df_Hz))


def line_near(sp: Spectrum, f0: float, band_rel: float = ORDER_BAND_REL) -> tuple[float, float]:
    """Frequency and amplitude of the largest line within ``f0 +- band`` (zero-padded spectrum)."""
    hw = band_halfwidth_Hz(f0, 0.0, band_rel)
    m = (sp.freq_pad_Hz >= f0 - hw) & (sp.freq_pad_Hz <= f0 + hw)
    if not np.any(m):
        return math.nan, math.nan
    k = int(np.argmax(sp.amplitude[m]))
    return float(sp.freq_pad_Hz[m][k]), float(sp.amplitude[m][k])


# ---------------------------------------------------------------------------- span signals
@dataclass
class SpanSignals:
    points_m: tuple[float, ...]
    displacement_m: np.ndarray       # (T, P) transverse displacement at the points
    force_N: np.ndarray              # (T, P) transverse (y_e) force at the points
    lagrangian_disp: list[np.ndarray]   # per complete element crossing, equal length
    lagrangian_force: list[np.ndarray]
    shape_s_m: np.ndarray            # (T, N) span coordinate of each element (nan off the span)
    shape_n_m: np.ndarray            # (T, N) transverse coordinate (nan off the span)
    force_all_N: np.ndarray          # (T, N) transverse force of each element (nan off the span)


def span_signals(w: Window, g: Geometry, fr: SpanFrame, points_m=SPAN_POINTS_M) -> SpanSignals:
    s, n, ok = _in_span(w, fr, g)
    fy = transverse_force(w)
    T = w.t.size
    pts = tuple(float(p) for p in points_m)
    half = 0.5 * fr.length_m - SPAN_EDGE_MARGIN_PITCHES * g.pitch_m
    for p in pts:
        if abs(p) >= half:
            raise RunReadError(f"span point {p:+.4g} m lies outside the free span (|s| < {half:.4g} m)")
    disp = np.full((T, len(pts)), np.nan)
    force = np.full((T, len(pts)), np.nan)
    for k in range(T):
        idx = np.nonzero(ok[k])[0]
        if idx.size < 2:
            continue
        order = np.argsort(s[k, idx])
        ss, nn, ff = s[k, idx][order], n[k, idx][order], fy[k, idx][order]
        disp[k] = np.interp(pts, ss, nn, left=np.nan, right=np.nan)
        force[k] = np.interp(pts, ss, ff, left=np.nan, right=np.nan)
    if np.isnan(disp).any():
        raise RunReadError("the free span has gaps at the observation points in some records")
    # Lagrangian: each element's complete crossings of the free span, trimmed to a common length
    passes_d, passes_f = [], []
    for i in range(ok.shape[1]):
        m = ok[:, i].astype(np.int8)
        edges = np.diff(np.concatenate([[0], m, [0]]))
        starts, ends = np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0]
        for a, b in zip(starts, ends):
            if a == 0 or b == T:          # cut by the window: not a complete crossing
                continue
            passes_d.append(n[a:b, i])
            passes_f.append(fy[a:b, i])
    if passes_d:
        # a crossing split by a brief touch of a sheave (large vibration near the span ends) is
        # not a crossing: keep those at least LAGRANGIAN_MIN_SHARE of the typical length
        typical = float(np.median([len(x) for x in passes_d]))
        keep = [k for k, x in enumerate(passes_d) if len(x) >= LAGRANGIAN_MIN_SHARE * typical]
        passes_d = [passes_d[k] for k in keep]
        passes_f = [passes_f[k] for k in keep]
    if passes_d and min(len(x) for x in passes_d) < 64:
        passes_d, passes_f = [], []            # too short for a spectrum (e.g. a very short window)
    if passes_d:
        L = min(len(x) for x in passes_d)
        passes_d = [x[(len(x) - L) // 2:(len(x) - L) // 2 + L] for x in passes_d]
        passes_f = [x[(len(x) - L) // 2:(len(x) - L) // 2 + L] for x in passes_f]
    return SpanSignals(pts, disp, force, passes_d, passes_f, np.where(ok, s, np.nan), np.where(ok, n, np.nan),
                       np.where(ok, fy, np.nan))


# ---------------------------------------------------------------------------- span modes
@dataclass(frozen=True)
class SpanModes:
    tension_N: float
    speed_m_per_s: float
    length_m: float
    wave_speed_m_per_s: float
    f_n_Hz: tuple[float, ...]


def span_modes(w: Window, g: Geometry, fr: SpanFrame, n_modes: int = N_SPAN_MODES) -> SpanModes:
    """Moving-string modes ``f_n = n sqrt(T/rho) (1 - v^2/c^2) / (2 l)`` from the measured span tension and speed."""
    _, _, ok = _in_span(w, fr, g)
    ten = np.asarray(w.s["tension_N"])
    tension = float(np.mean(ten[ok]))
    v = float(np.mean(w.s["chain_speed_m_per_s"]))
    rho = g.linear_density_kg_per_m
    c = math.sqrt(max(tension, 0.0) / rho)
    fac = (1.0 - (v / c) ** 2) if c > 0 else math.nan
    f1 = c * fac / (2.0 * fr.length_m)
    return SpanModes(tension, v, fr.length_m, c, tuple(n * f1 for n in range(1, n_modes + 1)))


# ---------------------------------------------------------------------------- torque ripple
@dataclass(frozen=True)
class TorqueRipple:
    mean_Nm: float
    rms_Nm: float                 # RMS of the fluctuation about the mean
    pp_lowpass_Nm: float          # peak-to-peak after a zero-phase 4th-order Butterworth low-pass
    pp_raw_Nm: float              # raw peak-to-peak (contact rattle included; for comparison only)
    cutoff_Hz: float


def lowpass(x: np.ndarray, fs: float, cutoff_Hz: float) -> np.ndarray:
    if not 0.0 < cutoff_Hz < 0.5 * fs:
        raise RunReadError(f"torque cut-off {cutoff_Hz:g} Hz must lie below the Nyquist frequency {0.5 * fs:g} Hz")
    sos = signal.butter(4, cutoff_Hz, fs=fs, output="sos")
    return signal.sosfiltfilt(sos, x)


def torque_ripple(w: Window, pulley: int = 1, cutoff_Hz: float = TORQUE_CUTOFF_HZ) -> TorqueRipple:
    tq = np.asarray(w.s["chain_torque_Nm"])[:, pulley].astype(float)
    m = float(tq.mean())
    lp = lowpass(tq, w.fs, cutoff_Hz)
    return TorqueRipple(m, float(np.sqrt(np.mean((tq - m) ** 2))), float(np.ptp(lp)), float(np.ptp(tq)), cutoff_Hz)


# ---------------------------------------------------------------------------- pulley entry
@dataclass
class Landings:
    """Entering pins of the secondary pulley (from the top span)."""

    times_s: np.ndarray
    dh_m: np.ndarray              # R - y_e of the pin-to-pulley point at landing (>= 0 below the tangent line)
    incidence_rad: np.ndarray     # angle of the pin path to the circle's tangent at landing (0 = tangential)
    radius_m: np.ndarray          # contact-onset radius (w - z0) / tan(beta) at landing
    elements: np.ndarray

    def summary(self) -> dict[str, float]:
        return {"n": int(self.dh_m.size), "dh_mean_m": float(np.mean(self.dh_m)), "dh_std_m": float(np.std(self.dh_m)),
                "incidence_mean_rad": float(np.mean(self.incidence_rad)),
                "incidence_std_rad": float(np.std(self.incidence_rad)),
                "radius_mean_m": float(np.mean(self.radius_m))}


def landings(w: Window, g: Geometry, fr: SpanFrame) -> Landings:
    """Contact onset of each pin entering the secondary from the top span, interpolated between records.

    A pin touches the groove where ``delta = (w - z0 - rho tan(beta)) cos(beta)`` turns positive, i.e.
    at ``rho = (w - z0) / tan(beta)`` with ``z0 = z0_ref + travel / 2`` (kernel ``groove_approach``).
    """
    poses = np.asarray(w.s["poses"])
    vel = np.asarray(w.s["velocities"])
    pul = np.asarray(w.s["pulley"])
    q = pin_points(poses, g.pulley_contact_m)
    cx = 0.5 * g.centre_distance_m
    qx, qy = q[..., 0] - cx, q[..., 1]
    rho = np.hypot(qx, qy)
    z0 = g.z0_ref_m + 0.5 * np.asarray(w.s["sheave_travel_m"])[:, 1]
    r_on = (g.pin_half_length_m - z0) / math.tan(g.half_angle_rad)
    k, i = np.nonzero((pul[:-1] == 0) & (pul[1:] == 2) & (poses[:-1, :, 1] > 0) & (qx[:-1] < 0))
    th = poses[..., 2]
    lx = np.cos(th) * g.pulley_contact_m[0] - np.sin(th) * g.pulley_contact_m[1]
    ly = np.sin(th) * g.pulley_contact_m[0] + np.cos(th) * g.pulley_contact_m[1]
    vqx = vel[..., 0] - vel[..., 2] * ly
    vqy = vel[..., 1] + vel[..., 2] * lx
    # first contact of each pass only: a pin that lifts off and re-touches (chatter) within
    # half a loop period of its landing is the same entry
    v = float(np.mean(w.s["chain_speed_m_per_s"]))
    relanding_s = 0.5 * g.n_elements * g.pitch_m / max(v, 1e-9)
    keep, last = [], {}
    for kk, ii in sorted(zip(k, i), key=lambda x: (x[1], x[0])):
        if ii in last and w.t[kk] - last[ii] < relanding_s:
            continue
        last[ii] = w.t[kk]
        keep.append((kk, ii))
    keep.sort()
    out_t, out_dh, out_inc, out_r, out_el = [], [], [], [], []
    for kk, ii in keep:
        out_el.append(ii)
        g0 = rho[kk, ii] - r_on[kk]
        g1 = rho[kk + 1, ii] - r_on[kk + 1]
        f = g0 / (g0 - g1) if g0 != g1 else 1.0
        f = min(max(f, 0.0), 1.0)
        px = qx[kk, ii] + f * (qx[kk + 1, ii] - qx[kk, ii])
        py = qy[kk, ii] + f * (qy[kk + 1, ii] - qy[kk, ii])
        vx = vqx[kk, ii] + f * (vqx[kk + 1, ii] - vqx[kk, ii])
        vy = vqy[kk, ii] + f * (vqy[kk + 1, ii] - vqy[kk, ii])
        r = r_on[kk] + f * (r_on[kk + 1] - r_on[kk])
        er = np.array([px, py]) / math.hypot(px, py)
        tan = np.array([er[1], -er[0]])
        out_t.append(w.t[kk] + f * w.dt)
        out_dh.append(r - (px * fr.e_n[0] + py * fr.e_n[1]))
        out_inc.append(math.atan2(-(vx * er[0] + vy * er[1]), vx * tan[0] + vy * tan[1]))
        out_r.append(r)
    if not out_t:
        raise RunReadError("no pin entered the secondary pulley from the top span in the window")
    return Landings(np.array(out_t), np.array(out_dh), np.array(out_inc), np.array(out_r), np.array(out_el, dtype=np.int64))


def entry_paths(w: Window, g: Geometry, fr: SpanFrame, lnd: Landings, n_max: int = 12,
                before_pitches: float = 4.0, after_pitches: float = 1.5) -> list[dict[str, np.ndarray]]:
    """Pin-to-pulley point paths of entering pins in the secondary's entry frame (thesis Fig. 30).

    ``x_e`` along the span's direction of travel, ``y_e`` along its outward normal, origin at
    the secondary centre (so the tangent line is ``y_e = R``); ``p_ye`` is the element's
    ``y_e`` momentum ``M v . e_n`` [kg m/s].
    """
    poses = np.asarray(w.s["poses"])
    vel = np.asarray(w.s["velocities"])
    q = pin_points(poses, g.pulley_contact_m)
    cx = 0.5 * g.centre_distance_m
    v = float(np.mean(w.s["chain_speed_m_per_s"]))
    nb = int(before_pitches * g.pitch_m / v / w.dt)
    na = int(after_pitches * g.pitch_m / v / w.dt)
    out = []
    for t_land, el in zip(lnd.times_s, lnd.elements):
        k = int(np.searchsorted(w.t, t_land))
        if k - nb < 0 or k + na >= w.t.size:
            continue
        sl = slice(k - nb, k + na)
        dx, dy = q[sl, el, 0] - cx, q[sl, el, 1]
        out.append({"x_e_m": dx * fr.e_s[0] + dy * fr.e_s[1], "y_e_m": dx * fr.e_n[0] + dy * fr.e_n[1],
                    "p_ye_kgm_per_s": g.mass_kg * (vel[sl, el, 0] * fr.e_n[0] + vel[sl, el, 1] * fr.e_n[1]),
                    "t_s": w.t[sl] - t_land})
        if len(out) >= n_max:
            break
    return out


def static_landing(cfg, radius_m: float) -> dict[str, Any]:
    """The discrete static model's impact dh and incidence at ``radius_m`` with the run's own element geometry."""
    from ..static.discrete import element_geometry, entrance_sweep
    sw = entrance_sweep(radius_m, element_geometry(cfg, cfg.chain.base_radius_m, pinned="config"))
    return {"radius_m": radius_m, "dh_m": sw.dh_m, "incidence_rad": sw.incidence_rad, "converged": sw.converged,
            "max_residual_m": sw.max_residual_m, "message": sw.message, "sweep": sw}


# ---------------------------------------------------------------------------- steadiness
@dataclass(frozen=True)
class Steadiness:
    speed_rel_dev: float          # max |block mean - window mean| / window mean of the chain speed
    ratio_rel_drift: float        # |last - first block mean| / mean of the speed ratio
    span_tension_N: float
    block_s: float


# Averaging block of the steadiness figures: long enough to hold whole periods of the signal
# being analysed (>= 7 polygonal periods at 1.4 m/s, >= 4 periods of the first span mode,
# ~80 Hz), so that what is left is drift, not the polygonal action itself.
STEADY_BLOCK_S = 0.05


def _block_means(x: np.ndarray, n: int) -> np.ndarray:
    m = x.size // n
    return x[:m * n].reshape(m, n).mean(axis=1)


def steadiness(w: Window, g: Geometry, fr: SpanFrame, block_s: float = STEADY_BLOCK_S) -> Steadiness:
    n = max(1, int(round(block_s / w.dt)))
    if w.t.size < 2 * n:
        raise RunReadError(f"window of {w.duration:.3g} s is shorter than two {block_s:g} s steadiness blocks")
    v = _block_means(np.asarray(w.s["chain_speed_m_per_s"], dtype=float), n)
    r = _block_means(np.asarray(w.s["ratio_speed"], dtype=float), n)
    _, _, ok = _in_span(w, fr, g)
    ten = float(np.mean(np.asarray(w.s["tension_N"])[ok]))
    vm = float(np.mean(v))
    return Steadiness(float(np.max(np.abs(v - vm)) / vm), float(abs(r[-1] - r[0]) / np.mean(r)), ten, n * w.dt)


# ---------------------------------------------------------------------------- one-call analysis
@dataclass
class Analysis:
    """Everything the figures and summaries need of one run."""

    label: str
    variant: str
    geometry: Geometry
    window_s: tuple[float, float]
    frame: SpanFrame
    frequency: PolygonalFrequency
    modes: SpanModes
    span: SpanSignals
    point_spectra_disp: list[Spectrum]
    point_spectra_force: list[Spectrum]
    lagrangian_disp: Spectrum | None
    lagrangian_force: Spectrum | None
    torque: TorqueRipple
    torque_series: tuple[np.ndarray, np.ndarray, np.ndarray]     # t, raw, low-passed
    landings: Landings
    static: dict[str, Any] | None
    steady: Steadiness
    amplitudes: dict[str, Any]
    lines: dict[str, Any]
    paths: list = field(default_factory=list)
    snapshot_t_s: np.ndarray = field(default_factory=lambda: np.zeros(0))

    def summary(self) -> dict[str, Any]:
        """JSON-ready summary (SI units in the key names)."""
        fq, md = self.frequency, self.modes
        f1 = md.f_n_Hz[0]
        st = None
        if self.static is not None:
            st = {k: v for k, v in self.static.items() if k != "sweep"}
        return {
            "label": self.label, "variant": self.variant, "window_s": list(self.window_s),
            "polygonal": {"f_p_Hz": fq.f_p_Hz, "n_passings": fq.n_passings, "f_pulley_Hz": fq.f_pulley_Hz,
                          "f_mean_speed_Hz": fq.f_mean_speed_Hz,
                          "mean_speed_bias": fq.f_mean_speed_Hz / fq.f_p_Hz - 1.0},
            "span_modes": {"tension_N": md.tension_N, "speed_m_per_s": md.speed_m_per_s, "length_m": md.length_m,
                           "wave_speed_m_per_s": md.wave_speed_m_per_s, "f_n_Hz": list(md.f_n_Hz),
                           "f_p_over_f1": fq.f_p_Hz / f1, "f2p_over_f1": 2 * fq.f_p_Hz / f1},
            "span_points_m": list(self.span.points_m),
            "amplitudes": self.amplitudes,
            "lines": self.lines,
            "torque_secondary": asdict(self.torque),
            "landing": self.landings.summary(),
            "landing_static": st,
            "steadiness": asdict(self.steady),
            "contact_radii_m": list(self.frame.radii_m),
        }


def analyze(run: Run, t_start_s: float | None = None, t_end_s: float | None = None,
            points_m=SPAN_POINTS_M, band_rel: float = ORDER_BAND_REL, torque_cutoff_Hz: float = TORQUE_CUTOFF_HZ,
            with_static: bool = True) -> Analysis:
    """Analyse a recorded run over ``[t_start, t_end]`` (default: all of it)."""
    if run.config is None:
        raise RunReadError(f"{run.path}: no configuration: cannot tell the geometry")
    run.require("poses", "velocities", "joint_force_N", "tension_N", "pulley", "chain_torque_Nm",
                "contact_radius_m", "pulley_speed_rad_per_s", "sheave_travel_m", "chain_speed_m_per_s", "ratio_speed")
    g = Geometry.from_config(run.config)
    w = window(run, t_start_s, t_end_s)
    fr = span_frame(w, g)
    fq = polygonal_frequency(w, g, fr)
    md = span_modes(w, g, fr)
    sig = span_signals(w, g, fr, points_m)
    sd = [spectrum(sig.displacement_m[:, j], w.fs) for j in range(len(sig.points_m))]
    sf = [spectrum(sig.force_N[:, j], w.fs) for j in range(len(sig.points_m))]
    ld = averaged_spectrum(sig.lagrangian_disp, w.fs) if sig.lagrangian_disp else None
    lf = averaged_spectrum(sig.lagrangian_force, w.fs) if sig.lagrangian_force else None
    amps: dict[str, Any] = {}
    lines: dict[str, Any] = {}
    for order in (1, 2):
        f0 = order * fq.f_p_Hz
        amps[f"order{order}"] = {
            "displacement_m": [band_amplitude(s, f0, band_rel) for s in sd],
            "force_N": [band_amplitude(s, f0, band_rel) for s in sf],
            "lagrangian_displacement_m": band_amplitude(ld, f0, band_rel) if ld else math.nan,
            "lagrangian_force_N": band_amplitude(lf, f0, band_rel) if lf else math.nan,
        }
        fl = [line_near(s, f0, band_rel)[0] for s in sf]
        fd = [line_near(s, f0, band_rel)[0] for s in sd]
        lines[f"order{order}"] = {"expected_Hz": f0, "force_line_Hz": fl, "displacement_line_Hz": fd}
    tq = torque_ripple(w, 1, torque_cutoff_Hz)
    raw = np.asarray(w.s["chain_torque_Nm"])[:, 1].astype(float)
    lnd = landings(w, g, fr)
    static = None
    if with_static:
        r_stat = float(np.mean(lnd.radius_m))
        static = static_landing(run.config, r_stat)
    return Analysis(run.label, g.variant, g, (float(w.t[0]), float(w.t[-1])), fr, fq, md, sig, sd, sf, ld, lf,
                    tq, (w.t, raw, lowpass(raw, w.fs, torque_cutoff_Hz)), lnd, static, steadiness(w, g, fr),
                    amps, lines, entry_paths(w, g, fr, lnd), w.t)
