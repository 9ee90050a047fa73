"""A figure drawn from a recording's read-back data: the chain at one instant, contact forces by stick / slip.

    python -m cvt_sim.telemetry.figures RUN.rrd --t 0.5 --out chain.png

Everything plotted comes from :func:`cvt_sim.telemetry.load_run` (the ``.rrd`` read back
through ``rerun.chunk.RrdReader``); the pulley centres come from the recorded configuration.
"""
from __future__ import annotations

import argparse
import sys

import numpy as np

from .reader import load_run
from .tree import STICK_COLORS, circle, contact_vectors

STATE_NAMES = ("free", "slip", "stick", "transition")


def chain_figure(path, t: float | None = None, out=None):
    """Chain at the element frame nearest ``t`` (default: the last): elements, tension, contact forces."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from ..params import load_config
    rec = load_run(path)
    if rec.element_t is None or "poses" not in rec.element_series:
        raise ValueError(f"{path}: the recording has no element frames")
    i = len(rec.element_t) - 1 if t is None else int(np.argmin(np.abs(rec.element_t - t)))
    el = {k: v[i] for k, v in rec.element_series.items()}
    cfg = load_config(rec.meta.get("config_file") or rec.meta["config"], rec.meta.get("overrides") or {})
    cd = cfg.pulleys.centre_distance_m
    centres = np.array([[-0.5 * cd, 0.0], [0.5 * cd, 0.0]])
    poses, stick, pulley = el["poses"], el["stick"].astype(np.int64), el["pulley"].astype(np.int64)
    f = contact_vectors(poses[None], el["force_radial_N"][None], el["friction_circ_N"][None], pulley[None],
                        centres)[0]
    fig, ax = plt.subplots(figsize=(10, 5.2), dpi=110)
    mm = 1e3
    for k, name in enumerate(("primary", "secondary")):
        cr = rec.series.get("contact_radius_m")
        if cr is not None and len(rec.t):
            j = int(np.argmin(np.abs(rec.t - rec.element_t[i])))
            r = cr[j, k]
            if np.isfinite(r):
                c = circle(centres[k], r) * mm
                ax.plot(c[:, 0], c[:, 1], color="0.75", lw=0.8, zorder=0)
        ax.plot(*(centres[k] * mm), "+", color="0.3", ms=10)
        ax.annotate(name, centres[k] * mm, textcoords="offset points", xytext=(6, 6), fontsize=9, color="0.3")
    xy = poses[:, :2] * mm
    nxt = np.roll(xy, -1, axis=0)
    tn = el["tension_N"]
    norm = matplotlib.colors.Normalize(float(np.min(tn)), float(np.max(tn)))
    cmap = plt.get_cmap("plasma")
    for a, b, v in zip(xy, nxt, tn):
        ax.plot([a[0], b[0]], [a[1], b[1]], color=cmap(norm(v)), lw=2.6, zorder=1)
    fmax = float(np.max(np.hypot(f[:, 0], f[:, 1]))) or 1.0
    scale = 25.0 / fmax                              # the largest force draws 25 mm long
    for s in (2, 1, 3):
        m = (stick == s) & (pulley > 0)
        if m.any():
            ax.quiver(xy[m, 0], xy[m, 1], f[m, 0] * scale, f[m, 1] * scale, angles="xy", scale_units="xy", scale=1,
                      color=STICK_COLORS[s, :3] / 255.0, width=0.003, zorder=3,
                      label=f"contact force, {STATE_NAMES[s]} ({int(m.sum())} pins)")
    ax.scatter(xy[:, 0], xy[:, 1], s=14, c=STICK_COLORS[np.clip(stick, 0, 3), :3] / 255.0, zorder=4,
               edgecolors="k", linewidths=0.3)
    fig.colorbar(plt.cm.ScalarMappable(cmap=cmap, norm=norm), ax=ax, fraction=0.03, pad=0.02,
                 label="front-joint tension [N]")
    tips = np.vstack([xy, xy + f * scale])
    pad = 5.0
    ax.set_xlim(tips[:, 0].min() - pad, tips[:, 0].max() + pad)
    ax.set_ylim(tips[:, 1].min() - pad, tips[:, 1].max() + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_title(f"{rec.meta.get('config', '')} at t = {rec.element_t[i]:.4f} s (read back from {_name(path)}); "
                 f"arrows: in-plane contact force, longest {fmax:.0f} N", fontsize=9)
    ax.legend(loc="lower center", fontsize=8, ncol=3, bbox_to_anchor=(0.5, -0.28))
    fig.tight_layout()
    if out is not None:
        fig.savefig(out)
        plt.close(fig)
    return fig


def _name(path) -> str:
    from pathlib import Path
    return Path(path).name


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m cvt_sim.telemetry.figures", description=__doc__.split("\n\n")[0])
    ap.add_argument("recording", help=".rrd (or .npz) with element frames")
    ap.add_argument("--t", type=float, default=None, help="simulated time [s] (default: the last frame)")
    ap.add_argument("--out", required=True, help="PNG to write")
    a = ap.parse_args(argv)
    chain_figure(a.recording, a.t, a.out)
    print(f"wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
