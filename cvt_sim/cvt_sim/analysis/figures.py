"""Figures of the polygonal analysis (thesis Figs. 30-34) and the resonance map; a CSV beside every PNG.

Every function takes one or more :class:`~cvt_sim.analysis.polygonal.Analysis`
objects (one run, or involute and pinned side by side), writes ``NAME.png`` and
``NAME.csv`` into ``out_dir`` and returns the PNG path.
"""
from __future__ import annotations

import csv
from pathlib import Path
from typing import Sequence

import numpy as np

COLORS = {"involute": "tab:blue", "pinned": "tab:red"}
SHAPE_SNAPSHOTS = 6              # span shapes drawn over one polygonal period


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _color(an, k: int) -> str:
    return COLORS.get(an.variant, f"C{k}")


def _write_csv(path: Path, header: Sequence[str], rows) -> None:
    with open(path, "w", newline="") as fh:
        wr = csv.writer(fh)
        wr.writerow(header)
        for r in rows:
            wr.writerow([f"{x:.9g}" if isinstance(x, float) else x for x in r])


def _save(fig, out: Path, name: str) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    p = out / f"{name}.png"
    fig.tight_layout()
    fig.savefig(p, dpi=110)
    _plt().close(fig)
    return p


def fig30_entry(ans, out: Path) -> Path:
    """Entering pin paths relative to the tangent line, and y_e momentum, at the secondary entry."""
    plt = _plt()
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.2))
    rows = []
    for k, an in enumerate(ans):
        c = _color(an, k)
        r = an.landings.summary()["radius_mean_m"]
        for j, pth in enumerate(an.paths):
            lab = an.label if j == 0 else None
            a1.plot(pth["x_e_m"] * 1e3, (pth["y_e_m"] - r) * 1e3, color=c, lw=0.8, alpha=0.7, label=lab)
            a2.plot(pth["x_e_m"] * 1e3, pth["p_ye_kgm_per_s"] * 1e3, color=c, lw=0.8, alpha=0.7, label=lab)
            rows += [(an.label, j, float(t), float(x), float(y - r), float(pm)) for t, x, y, pm in
                     zip(pth["t_s"], pth["x_e_m"], pth["y_e_m"], pth["p_ye_kgm_per_s"])]
        if an.static is not None and an.static.get("sweep") is not None:
            from ..static.discrete import pin_path
            pp = pin_path(an.static["sweep"])
            a1.plot(pp[:, 0] * 1e3, (pp[:, 1] - an.static["radius_m"]) * 1e3, color=c, ls="--", lw=1.6,
                    label=f"{an.variant}: static model")
        lnd = an.landings
        a1.plot([], [], " ", label=f"{an.variant}: dh = {lnd.dh_m.mean() * 1e3:.3f} mm (dyn.)"
                                   + (f", {an.static['dh_m'] * 1e3:.3f} mm (static)" if an.static else ""))
    xx = np.linspace(-25, 10, 200)
    rr = ans[0].landings.summary()["radius_mean_m"] * 1e3
    a1.plot(xx, np.sqrt(np.maximum(rr ** 2 - xx ** 2, 0)) - rr, color="k", lw=0.8, label="contact circle")
    a1.axhline(0, color="k", lw=0.5, ls=":")
    a1.set(xlabel="x_e [mm] (travel; secondary centre at 0)", ylabel="y_e - R [mm]",
           title="Fig. 30: entering pin path", xlim=(-25, 10))
    a1.legend(fontsize=7)
    a2.set(xlabel="x_e [mm]", ylabel="y_e momentum [g m/s]", title="element y_e momentum at entry", xlim=(-25, 10))
    a2.legend(fontsize=7)
    _write_csv(out / "fig30_entry.csv", ["run", "landing", "t_rel_s", "x_e_m", "y_e_minus_R_m", "p_ye_kgm_per_s"], rows)
    return _save(fig, out, "fig30_entry")


def _snapshots(an) -> np.ndarray:
    t = an.snapshot_t_s
    period = 1.0 / an.frequency.f_p_Hz
    t0 = t[t.size // 2]
    return np.array([int(np.searchsorted(t, t0 + j * period / SHAPE_SNAPSHOTS)) for j in range(SHAPE_SNAPSHOTS)])


def fig31_32_span(ans, out: Path) -> tuple[Path, Path]:
    """Span shape (transverse displacement of the elements) and y_e force along the span, over one period."""
    plt = _plt()
    paths = []
    for name, field, unit, scale, title in (
            ("fig31_span_shape", "shape_n_m", "transverse displacement [um]", 1e6, "Fig. 31: span shape"),
            ("fig32_span_force", "force_all_N", "y_e force [N]", 1.0, "Fig. 32: y_e force along the span")):
        fig, axs = plt.subplots(1, len(ans), figsize=(5.5 * len(ans), 4), squeeze=False, sharey=True)
        rows = []
        for k, an in enumerate(ans):
            ax = axs[0, k]
            sp = an.span
            vals = getattr(sp, field)
            mean_n = np.nanmean(sp.shape_n_m) if field == "shape_n_m" else 0.0
            for j, idx in enumerate(_snapshots(an)):
                if idx >= sp.shape_s_m.shape[0]:
                    continue
                s, y = sp.shape_s_m[idx], vals[idx]
                m = np.isfinite(s)
                o = np.argsort(s[m])
                ax.plot(s[m][o] * 1e3, (y[m][o] - mean_n) * scale, marker=".", lw=0.9, color=plt.cm.viridis(j / SHAPE_SNAPSHOTS),
                        label=f"t0 + {j}/{SHAPE_SNAPSHOTS} T_p")
                rows += [(an.label, j, float(an.snapshot_t_s[idx]), float(a), float(b - mean_n)) for a, b in zip(s[m][o], y[m][o])]
            for p in sp.points_m:
                ax.axvline(p * 1e3, color="k", lw=0.5, ls=":")
            ax.set(xlabel="span coordinate s [mm] (mid-span 0)", title=f"{title}: {an.label}")
            if k == 0:
                ax.set_ylabel(unit)
            ax.legend(fontsize=7)
        _write_csv(out / f"{name}.csv", ["run", "snapshot", "t_s", "s_m", field.replace("_all", "")], rows)
        paths.append(_save(fig, out, name))
    return paths[0], paths[1]


def fig33_spectra(ans, out: Path, f_max_factor: float = 3.5) -> Path:
    """Spectra of the span y_e force at mid-span and following single elements, f_p, 2 f_p, f_n marked."""
    plt = _plt()
    fig, axs = plt.subplots(1, 2, figsize=(12, 4.2))
    rows = []
    fmax = f_max_factor * max(an.frequency.f_p_Hz for an in ans)
    for k, an in enumerate(ans):
        c = _color(an, k)
        mid = int(np.argmin(np.abs(np.asarray(an.span.points_m))))
        sp = an.point_spectra_force[mid]
        m = sp.freq_pad_Hz <= fmax
        axs[0].semilogy(sp.freq_pad_Hz[m], sp.amplitude[m], color=c, lw=0.8, label=an.label)
        rows += [(an.label, "mid-span", float(f), float(a)) for f, a in zip(sp.freq_pad_Hz[m][::4], sp.amplitude[m][::4])]
        if an.lagrangian_force is not None:
            lf = an.lagrangian_force
            m2 = lf.freq_pad_Hz <= fmax
            axs[1].semilogy(lf.freq_pad_Hz[m2], lf.amplitude[m2], color=c, lw=0.8, label=an.label)
            rows += [(an.label, "following elements", float(f), float(a)) for f, a in zip(lf.freq_pad_Hz[m2], lf.amplitude[m2])]
    for ax, title in zip(axs, ("Fig. 33: span y_e force at mid-span", "following single elements through the span")):
        for k, an in enumerate(ans):
            c = _color(an, k)
            for o in (1, 2):
                ax.axvline(o * an.frequency.f_p_Hz, color=c, ls="--", lw=0.9)
            for n, f in enumerate(an.modes.f_n_Hz, 1):
                if f <= fmax:
                    ax.axvline(f, color=c, ls=":", lw=0.6)
                    if k == 0:
                        ax.text(f, ax.get_ylim()[1] if ax.lines else 1, f"f{n}", fontsize=6, va="top")
        ax.set(xlabel="frequency [Hz]", ylabel="amplitude [N]", title=title, xlim=(0, fmax))
        ax.legend(fontsize=7, title="-- f_p, 2 f_p   : span modes f_n", title_fontsize=7)
    _write_csv(out / "fig33_spectra.csv", ["run", "signal", "freq_Hz", "amplitude_N"], rows)
    return _save(fig, out, "fig33_spectra")


def fig34_torque(ans, out: Path, n_periods: float = 8.0) -> Path:
    """Secondary chain torque over a few polygonal periods: raw and low-passed, with RMS and peak-to-peak."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(9, 4))
    rows = []
    for k, an in enumerate(ans):
        c = _color(an, k)
        t, raw, lp = an.torque_series
        tp = n_periods / an.frequency.f_p_Hz
        m = (t >= t[0]) & (t <= t[0] + tp)
        tq = an.torque
        ax.plot((t[m] - t[0]) * 1e3, raw[m], color=c, lw=0.5, alpha=0.4)
        ax.plot((t[m] - t[0]) * 1e3, lp[m], color=c, lw=1.3,
                label=f"{an.label}: RMS {tq.rms_Nm:.2f} N m, p-p (<= {tq.cutoff_Hz:g} Hz) {tq.pp_lowpass_Nm:.2f} N m")
        rows += [(an.label, float(a), float(b), float(d)) for a, b, d in zip(t[m], raw[m], lp[m])]
    ax.set(xlabel="time [ms]", ylabel="chain torque on the secondary [N m]",
           title="Fig. 34: secondary torque (thin: raw, thick: low-passed)")
    ax.legend(fontsize=7)
    _write_csv(out / "fig34_torque.csv", ["run", "t_s", "torque_raw_Nm", "torque_lowpass_Nm"], rows)
    return _save(fig, out, "fig34_torque")


def all_figures(ans, out: Path) -> list[Path]:
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    f31, f32 = fig31_32_span(ans, out)
    return [fig30_entry(ans, out), f31, f32, fig33_spectra(ans, out), fig34_torque(ans, out)]


# ---------------------------------------------------------------------------- speed sweep
def steady_pair(si: dict, sp: dict) -> tuple[bool, float]:
    """Whether one speed's involute and pinned runs are steady by V8's criteria; and |T_inv / T_pin - 1|."""
    from .study import STEADY_RATIO_REL, STEADY_SPEED_REL, STEADY_TENSION_REL
    mismatch = abs(si["span_modes"]["tension_N"] / sp["span_modes"]["tension_N"] - 1.0)
    ok = all(s["steadiness"]["speed_rel_dev"] <= STEADY_SPEED_REL and s["steadiness"]["ratio_rel_drift"]
             <= STEADY_RATIO_REL for s in (si, sp)) and mismatch <= STEADY_TENSION_REL
    return ok, mismatch


def resonance_map(cmp: dict, summaries: list[dict], out: Path) -> list[Path]:
    """Involute/pinned ratios against chain speed with f_p/f_n crossings, and landing dh against speed."""
    plt = _plt()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    v = np.asarray(cmp["speeds_m_per_s"])
    fig, axs = plt.subplots(2, 1, figsize=(9, 7), sharex=True, gridspec_kw={"height_ratios": [2.2, 1]})
    ax = axs[0]
    rows = []
    for key, lab, st in (("order1_displacement_m", "order 1, displacement", "-o"),
                         ("order2_displacement_m", "order 2, displacement", "-s"),
                         ("order1_force_N", "order 1, force", "--o"), ("order2_force_N", "order 2, force", "--s")):
        r = np.asarray(cmp["ratios"][key])          # (speeds, points)
        g = np.exp(np.mean(np.log(r), axis=1))
        ax.semilogy(v, g, st, ms=4, lw=1.2, label=f"{lab} (gm over points; overall {cmp['geomean'][key]:.2f})")
    ax.semilogy(v, cmp["torque_rms_ratio"], "-^", color="k", ms=4, label=f"torque RMS (overall {cmp['geomean']['torque_rms']:.2f})")
    ax.axhline(1.0, color="k", lw=0.6)
    ax.axhline(0.8, color="gray", lw=0.6, ls=":")
    ax.set(ylabel="involute / pinned", title="Resonance map: where the involute lowers polygonal action")
    # f_p / f_n = 1 and 2 f_p / f_n = 1 crossings from the involute runs' measured modes
    by = {(s["setup"]["speed_m_per_s"], s["variant"]): s for s in summaries}
    fp = np.array([by[(x, "involute")]["polygonal"]["f_p_Hz"] for x in v])
    fn = np.array([by[(x, "involute")]["span_modes"]["f_n_Hz"] for x in v])       # (speeds, modes)
    ytop = ax.get_ylim()[1]
    for order, ls, col in ((1, "-", "tab:green"), (2, "--", "tab:purple")):
        for n in range(fn.shape[1]):
            if order == 2 and (n + 1) % 2 == 0:
                continue                    # 2 f_p = f_2k is the same speed as f_p = f_k
            d = order * fp / fn[:, n] - 1.0
            for j in range(v.size - 1):
                if d[j] == 0 or d[j] * d[j + 1] < 0:
                    vc = v[j] - d[j] * (v[j + 1] - v[j]) / (d[j + 1] - d[j])
                    ax.axvline(vc, color=col, ls=ls, lw=1.0)
                    ax.text(vc, ytop, f"{'2 ' if order == 2 else ''}f_p = f{n + 1}", rotation=90, fontsize=7,
                            va="top", ha="right", color=col)
    # V8's steadiness at each speed (both variants): speeds that fail it are shaded
    steady = [steady_pair(by[(x, "involute")], by[(x, "pinned")]) for x in v]
    half = 0.5 * (float(np.min(np.diff(v))) if v.size > 1 else 0.1)
    for j, (ok, mismatch) in enumerate(steady):
        if not ok:
            ax.axvspan(v[j] - half, v[j] + half, color="0.85", zorder=0)
            ax.text(v[j], 1.0, f"not steady\n(tensions\n{mismatch:.0%} apart)", fontsize=6,
                    ha="center", va="bottom", color="0.3")
    ax.set_ylim(min(ax.get_ylim()[0], 0.02), ytop)
    ax.legend(fontsize=6, loc="lower center", ncol=2)
    dh_i = [by[(x, "involute")]["landing"]["dh_mean_m"] * 1e3 for x in v]
    dh_p = [by[(x, "pinned")]["landing"]["dh_mean_m"] * 1e3 for x in v]
    st_i = [by[(x, "involute")]["landing_static"]["dh_m"] * 1e3 for x in v]
    st_p = [by[(x, "pinned")]["landing_static"]["dh_m"] * 1e3 for x in v]
    axs[1].plot(v, dh_i, "-o", color=COLORS["involute"], ms=4, label="involute (dynamic)")
    axs[1].plot(v, st_i, ":", color=COLORS["involute"], label="involute (static model)")
    axs[1].plot(v, dh_p, "-o", color=COLORS["pinned"], ms=4, label="pinned (dynamic)")
    axs[1].plot(v, st_p, ":", color=COLORS["pinned"], label="pinned (static model)")
    axs[1].set(xlabel="chain speed [m/s]", ylabel="landing dh [mm]")
    axs[1].legend(fontsize=7)
    ax2 = axs[0].twiny()
    ax2.set_xlim(axs[0].get_xlim())
    ax2.set_xticks(v[::2])
    ax2.set_xticklabels([f"{fp[j] / fn[j, 0]:.2f}" for j in range(0, v.size, 2)], fontsize=7)
    ax2.set_xlabel("f_p / f_1", fontsize=8)
    for j, x in enumerate(v):
        rows.append([float(x), float(fp[j]), float(fp[j] / fn[j, 0])]
                    + [float(np.exp(np.mean(np.log(cmp["ratios"][k][j])))) for k in
                       ("order1_displacement_m", "order2_displacement_m", "order1_force_N", "order2_force_N")]
                    + [float(cmp["torque_rms_ratio"][j]), float(cmp["torque_pp_lowpass_ratio"][j]),
                       float(dh_i[j] / 1e3), float(dh_p[j] / 1e3), float(st_i[j] / 1e3), float(st_p[j] / 1e3),
                       float(steady[j][1]), int(steady[j][0])])
    _write_csv(out / "resonance_map.csv",
               ["speed_m_per_s", "f_p_Hz", "f_p_over_f1", "ratio_order1_disp", "ratio_order2_disp", "ratio_order1_force",
                "ratio_order2_force", "ratio_torque_rms", "ratio_torque_pp_lowpass", "dh_involute_m", "dh_pinned_m",
                "dh_static_involute_m", "dh_static_pinned_m", "span_tension_mismatch", "steady"], rows)
    p1 = _save(fig, out, "resonance_map")
    # landing dh alone, with its own CSV (the same rows)
    fig, ax = plt.subplots(figsize=(7, 3.5))
    ax.plot(v, dh_i, "-o", color=COLORS["involute"], label="involute (dynamic)")
    ax.plot(v, st_i, ":", color=COLORS["involute"], label="involute (static)")
    ax.plot(v, dh_p, "-o", color=COLORS["pinned"], label="pinned (dynamic)")
    ax.plot(v, st_p, ":", color=COLORS["pinned"], label="pinned (static)")
    ax.set(xlabel="chain speed [m/s]", ylabel="landing dh [mm]", title="Landing dh of entering pins against speed")
    ax.legend(fontsize=7)
    _write_csv(out / "landing_dh.csv", ["speed_m_per_s", "dh_involute_m", "dh_pinned_m", "dh_static_involute_m",
                                         "dh_static_pinned_m"],
               [(float(x), a / 1e3, b / 1e3, c / 1e3, d / 1e3) for x, a, b, c, d in zip(v, dh_i, dh_p, st_i, st_p)])
    return [p1, _save(fig, out, "landing_dh")]
