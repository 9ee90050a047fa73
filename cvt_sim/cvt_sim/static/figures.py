"""Figures of the discrete static model (thesis Figs. 9 and 11-15).

Each function takes :class:`~cvt_sim.static.discrete.EntranceSweep` results and
returns a :class:`matplotlib.figure.Figure` (no pyplot state, no display).  A
sweep that did not converge is never drawn as data: its radius is marked with a
red cross on the axis and listed in the legend as "not converged".
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Sequence

import numpy as np
from matplotlib.figure import Figure

from .discrete import EntranceSweep

MM = 1e3       # m -> mm for axes
FIG_SIZE_IN = (7.0, 4.5)
DPI = 130

FIGURE_FILES = {
    "fig09": "fig09_entrance_path.png",
    "fig11": "fig11_dh_vs_radius.png",
    "fig12": "fig12_incidence_vs_radius.png",
    "fig13": "fig13_paths_vs_rb.png",
    "fig14": "fig14_dh_vs_rb.png",
    "fig15": "fig15_element5_amplitude.png",
}


def _label(rb_m: float) -> str:
    return "pinned (Rb = 0)" if rb_m == 0.0 else f"involute Rb = {rb_m * MM:.4g} mm"


def _by_rb(sweeps: Sequence[EntranceSweep]) -> dict[float, list[EntranceSweep]]:
    out: dict[float, list[EntranceSweep]] = {}
    for s in sweeps:
        out.setdefault(s.base_radius_m, []).append(s)
    for v in out.values():
        v.sort(key=lambda s: s.radius_m)
    return out


def _radius_plot(ax, sweeps: Sequence[EntranceSweep], value, ylabel: str, rbs: Sequence[float],
                 suffix: dict[float, str] | None = None) -> None:
    """Plot ``value(sweep)`` against radius for each base radius; crosses for failed sweeps."""
    groups = _by_rb(sweeps)
    failed_r = []
    for rb in rbs:
        group = groups.get(rb, [])
        r = np.array([s.radius_m for s in group]) * MM
        v = np.array([value(s) if s.converged else math.nan for s in group])
        ax.plot(r, v, marker="o", ms=3, label=_label(rb) + (suffix or {}).get(rb, ""))
        failed_r += [s.radius_m * MM for s in group if not s.converged]
    if failed_r:
        ax.plot(failed_r, np.zeros(len(failed_r)), "rx", ms=8, mew=2, label="not converged", clip_on=False)
    ax.set_xlabel("equilibrium (contact) radius R [mm]")
    ax.set_ylabel(ylabel)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)


def _circle_y(x_m: np.ndarray, radius_m: float) -> np.ndarray:
    return np.sqrt(np.clip(radius_m ** 2 - x_m ** 2, 0.0, None))


def _draw_paths(ax, sweeps: Sequence[EntranceSweep], annotate: bool) -> None:
    """Pin paths relative to the tangent line, ``y_e - R`` in mm against ``x_e`` in mm.

    The vertical axis is limited to the paths (exaggerated, as in the thesis);
    the impact of each chain is a filled marker, its ``dh`` and incidence in the legend.
    """
    radius = sweeps[0].radius_m
    xs, ys = [], []
    failed = []
    for s in sweeps:
        if not s.converged:
            failed.append(_label(s.base_radius_m))
            continue
        segs = [np.array([sv.pin_m[k - 1] for sv in s.solves]) for k in (6, 5, 4, 3)]
        # after landing the pin rides on the circle for one more pitch
        a0 = s.impact_polar_rad
        a = np.linspace(a0, a0 - s.wrap.pitch_angle_rad, 30)
        segs.append(np.column_stack([-radius * np.sin(a), radius * np.cos(a)]))
        path = np.vstack(segs)
        label = _label(s.base_radius_m)
        if annotate:
            label += f": dh = {s.dh_m * MM:.3f} mm, incidence = {math.degrees(s.incidence_rad):.2f} deg"
        else:
            label += f": dh = {s.dh_m * MM:.3f} mm"
        (line,) = ax.plot(path[:, 0] * MM, (path[:, 1] - radius) * MM, lw=1.5, label=label)
        ax.plot(s.impact_m[0] * MM, (s.impact_m[1] - radius) * MM, "o", color=line.get_color(), ms=7,
                markeredgecolor="k")
        xs.append(path[:, 0])
        ys.append(np.vstack(segs[:-1])[:, 1] - radius)   # limits from the free path, not the wrap
    if xs:
        x_all, y_all = np.concatenate(xs), np.concatenate(ys)
        xc = np.linspace(x_all.min(), x_all.max(), 600)
        ax.plot(xc * MM, (_circle_y(xc, radius) - radius) * MM, "k-", lw=0.8, label="contact circle")
        pad = 0.15 * max(float(np.ptp(y_all)), 1e-5)
        # headroom above the paths for the legend
        ax.set_ylim((y_all.min() - 2.0 * pad) * MM, (max(y_all.max(), 0.0) + 4.0 * pad) * MM)
        ax.set_xlim(x_all.min() * MM, x_all.max() * MM)
    ax.axhline(0.0, color="k", ls="--", lw=0.8, label="tangent line y = R")
    ax.plot([], [], "o", color="w", markeredgecolor="k", label="impact on the contact circle")
    if failed:
        ax.text(0.02, 0.04, "not converged (not drawn): " + ", ".join(failed), transform=ax.transAxes,
                color="r", fontsize=8)
    ax.set_xlabel("x_e, direction of travel [mm]  (pulley centre at x_e = 0)")
    ax.set_ylabel("y_e - R [mm] (vertical axis exaggerated)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="upper right", framealpha=0.9)


def fig_entrance_path(sweeps: Sequence[EntranceSweep]) -> Figure:
    """Thesis Fig. 9: path of the pin-to-pulley contact point at the entrance, involute and pinned."""
    fig = Figure(figsize=FIG_SIZE_IN, dpi=DPI)
    ax = fig.add_subplot()
    _draw_paths(ax, sweeps, annotate=True)
    ax.set_title(f"Chain path at entrance, R = {sweeps[0].radius_m * MM:.4g} mm "
                 "(pulley clockwise, chain left to right)", fontsize=10)
    fig.tight_layout()
    return fig


def fig_paths_vs_rb(sweeps: Sequence[EntranceSweep]) -> Figure:
    """Thesis Fig. 13: pin paths for chains of different base radii at one radius."""
    fig = Figure(figsize=FIG_SIZE_IN, dpi=DPI)
    ax = fig.add_subplot()
    _draw_paths(ax, sweeps, annotate=False)
    ax.set_title(f"Chain path for several Rb, R = {sweeps[0].radius_m * MM:.4g} mm", fontsize=10)
    fig.tight_layout()
    return fig


def fig_dh_vs_radius(sweeps: Sequence[EntranceSweep], rbs: Sequence[float], title: str) -> Figure:
    """Thesis Figs. 11 and 14: ``dh`` (impact below the tangent line) against radius."""
    fig = Figure(figsize=FIG_SIZE_IN, dpi=DPI)
    ax = fig.add_subplot()
    groups = _by_rb(sweeps)
    means = {}
    for rb in rbs:
        g = groups.get(rb, [])
        if g and all(s.converged for s in g):
            means[rb] = f", mean {np.mean([s.dh_m for s in g]) * MM:.4f} mm"
    _radius_plot(ax, sweeps, lambda s: s.dh_m * MM, "dh, impact below tangent line [mm]", rbs, means)
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    return fig


def fig_incidence_vs_radius(sweeps: Sequence[EntranceSweep], rbs: Sequence[float]) -> Figure:
    """Thesis Fig. 12: angle of incidence of the pin-to-pulley impact against radius."""
    fig = Figure(figsize=FIG_SIZE_IN, dpi=DPI)
    ax = fig.add_subplot()
    _radius_plot(ax, sweeps, lambda s: math.degrees(s.incidence_rad), "angle of incidence [deg]", rbs)
    ax.set_title("Impact incidence angle (path vs. contact-circle tangent)", fontsize=10)
    fig.tight_layout()
    return fig


def fig_element5_amplitude(sweeps: Sequence[EntranceSweep], rbs: Sequence[float]) -> Figure:
    """Thesis Fig. 15: peak-to-peak ``y_e`` displacement of element 5 over one pitch."""
    fig = Figure(figsize=FIG_SIZE_IN, dpi=DPI)
    ax = fig.add_subplot()
    _radius_plot(ax, sweeps, lambda s: s.element5_amplitude_m * MM,
                 "element 5 peak-to-peak y_e displacement [mm]", rbs)
    ax.set_title("Amplitude of element no. 5 (rear contact, on the line of action)", fontsize=10)
    fig.tight_layout()
    return fig


def reference_rbs(rbs: Sequence[float], involute_rb_m: float) -> list[float]:
    """Chains of Figs. 9, 11, 12: the pinned chain (if swept) and one involute chain.

    The involute chain is the configuration's ``Rb`` if it was swept, else the
    first non-zero base radius.
    """
    out = [rb for rb in rbs if rb == 0.0][:1]
    inv = [rb for rb in rbs if rb > 0.0]
    if inv:
        match = [rb for rb in inv if abs(rb - involute_rb_m) <= 1e-12]
        out.append(match[0] if match else inv[0])
    return out


def write_figures(sweeps: Sequence[EntranceSweep], rbs: Sequence[float], involute_rb_m: float,
                  out_dir: Path) -> list[Path]:
    """Write the six figures into ``out_dir`` and return their paths (names in :data:`FIGURE_FILES`)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    rbs = list(rbs)
    ref = reference_rbs(rbs, involute_rb_m)
    groups = _by_rb(sweeps)
    r0 = min(s.radius_m for s in sweeps)
    at_r0 = lambda chosen: [s for rb in chosen for s in groups.get(rb, []) if s.radius_m == r0]  # noqa: E731
    figs = {
        "fig09": fig_entrance_path(at_r0(ref)),
        "fig11": fig_dh_vs_radius(sweeps, ref, "Distance dh of the impact from the tangent line"),
        "fig12": fig_incidence_vs_radius(sweeps, ref),
        "fig13": fig_paths_vs_rb(at_r0(rbs)),
        "fig14": fig_dh_vs_radius(sweeps, rbs, "dh for involute chains of various Rb"),
        "fig15": fig_element5_amplitude(sweeps, rbs),
    }
    paths = []
    for key, fig in figs.items():
        path = out_dir / FIGURE_FILES[key]
        fig.savefig(path)
        paths.append(path)
    return paths
