"""Line plots of a sweep table: ``y`` against ``x``, one line per value of ``series`` (``--plot``)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from .metrics import unit_of
from .spec import SpecError

PLOTTED_STATUS = ("ok",)     # the others (a sliding chain's efficiency can be far below 0) are listed under the plot


def parse_plot(text: str) -> tuple[str, str | None, list[str]]:
    """``X:SERIES:Y1,Y2`` (SERIES may be empty) -> (x, series, [y...])."""
    parts = text.split(":")
    if len(parts) != 3 or not parts[0] or not parts[2]:
        raise SpecError(f"--plot {text!r}: expected X:SERIES:Y1,Y2 (SERIES may be empty), "
                        "e.g. ratio:chain.base_radius_m:efficiency")
    return parts[0], parts[1] or None, [y for y in parts[2].split(",") if y]


def plot_study(table: pd.DataFrame, x: str, series: str | None, ys: list[str], out: Path, title: str,
               note: str = "") -> list[Path]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    missing = [c for c in [x, *( [series] if series else []), *ys] if c not in table.columns]
    if missing:
        raise SpecError(f"--plot: no column(s) {missing} in the results; columns: {', '.join(table.columns)}")
    files = []
    use = table[table["status"].isin(PLOTTED_STATUS)]
    left = table[~table["status"].isin(PLOTTED_STATUS)]
    keys = [x] + ([series] if series else [])
    if len(left):
        gone = "; ".join(", ".join(f"{k} = {r[k]:.4g}" if isinstance(r[k], float) else f"{k} = {r[k]}" for k in keys)
                         + f": {r['status']}" for _, r in left.iterrows())
        note = (note + "\n" if note else "") + "not shown: " + gone
    groups = [(None, use)] if series is None else list(use.groupby(series, sort=True))
    for y in ys:
        fig, ax = plt.subplots(figsize=(6.4, 4.2), constrained_layout=True)
        for val, g in groups:
            g = g.sort_values(x)
            label = None if val is None else f"{series} = {val:.4g}" if isinstance(val, float) else f"{series} = {val}"
            line, = ax.plot(g[x], g[y], "-", label=label)
            ax.plot(g[x], g[y], "o", color=line.get_color())
        ax.set_xlabel(f"{x} [{unit_of(x)}]")
        ax.set_ylabel(f"{y} [{unit_of(y)}]")
        ax.grid(alpha=0.3)
        if series is not None:
            ax.legend(fontsize=8)
        ax.set_title(title, fontsize=9)
        if note:
            fig.text(0.01, 0.005, note, fontsize=6.5)
            fig.get_layout_engine().set(rect=(0, 0.04 * (1 + note.count("\n")), 1, 0.96 - 0.04 * note.count("\n")))
        f = out / f"study_{y}_vs_{x}.png"
        fig.savefig(f, dpi=110)
        plt.close(fig)
        files.append(f)
    return files
