"""The campaign report's figures: quantile bands of the metrics against an axis, and heat maps.

They consume the tables the report's queries return (:mod:`fuzzyftc.campaigns.report`); nothing
here reads the results itself.
"""

from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")  # figures are written to files; no display is needed
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.colors import LogNorm, Normalize

COLUMNS = 4


def plot_bands(bands, metrics: list[str], x_label: str, path, *, categorical: bool, log_x: bool, title: str):
    """One panel per metric: the median against ``x`` per group, with the 25-75 % and 10-90 %
    bands shaded.

    Parameters
    ----------
    bands : pandas.DataFrame
        Columns ``x``, ``group`` and, per metric ``m``, ``m|q10``, ``m|q25``, ``m|q50``, ``m|q75``,
        ``m|q90`` (NaN where a group has no completed run at that ``x``).
    metrics : list of str
        The metrics to draw, in panel order.
    categorical : bool
        ``x`` holds categories (drawn at positions 0, 1, ...), not numbers.
    """
    rows = math.ceil(len(metrics) / COLUMNS)
    fig, axes = plt.subplots(rows, COLUMNS, figsize=(3.3 * COLUMNS, 2.5 * rows), squeeze=False)
    categories = list(dict.fromkeys(bands["x"])) if categorical else []
    for ax, metric in zip(axes.flat, metrics):
        shown = bands[[f"{metric}|q{q}" for q in (10, 50, 90)]].to_numpy(float)
        shown = shown[np.isfinite(shown)]
        if shown.size and shown.min() > 0 and shown.max() > 100 * shown.min():
            ax.set_yscale("log")  # controllers a hundred times apart: each stays readable
        for group, frame in bands.groupby("group", sort=False):
            x = np.array([categories.index(v) for v in frame["x"]]) if categorical else frame["x"].to_numpy(float)
            median = frame[f"{metric}|q50"].to_numpy(float)
            (line,) = ax.plot(x, median, marker="o", ms=3, lw=1.2, label=str(group))
            ax.fill_between(
                x,
                frame[f"{metric}|q25"].to_numpy(float),
                frame[f"{metric}|q75"].to_numpy(float),
                color=line.get_color(),
                alpha=0.25,
                lw=0,
            )
            ax.fill_between(
                x,
                frame[f"{metric}|q10"].to_numpy(float),
                frame[f"{metric}|q90"].to_numpy(float),
                color=line.get_color(),
                alpha=0.12,
                lw=0,
            )
        ax.set_title(metric, fontsize=9)
        ax.tick_params(labelsize=7)
        if categorical:
            ax.set_xticks(range(len(categories)), [str(c) for c in categories], rotation=30, ha="right")
        elif log_x:
            ax.set_xscale("log")
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(metrics) :]:
        ax.set_visible(False)
    for ax in axes[-1]:
        ax.set_xlabel(x_label, fontsize=8)
    handles, labels = axes.flat[0].get_legend_handles_labels()
    if len(labels) > 1:
        fig.legend(handles, labels, loc="upper right", fontsize=8, ncols=min(len(labels), 4))
    fig.suptitle(title, fontsize=10, x=0.01, ha="left")
    fig.tight_layout(rect=(0, 0, 1, 0.97))
    fig.savefig(path, dpi=90)
    plt.close(fig)


def plot_heat_maps(panels, row_label: str, col_label: str, path, *, title: str):
    """A row of heat maps, one per ``(caption, rows, cols, values, fmt, cmap, limits)`` in ``panels``
    (``limits``: ``(vmin, vmax)`` of the colour scale, or None for the data's range, logarithmic
    where it spans more than a factor of 100), every cell annotated; NaN cells (no completed run)
    are blank and marked."""
    fig, axes = plt.subplots(
        1,
        len(panels),
        figsize=(
            0.9 * max(len(p[2]) for p in panels) * len(panels) + 3.5 * len(panels),
            0.45 * max(len(p[1]) for p in panels) + 2.2,
        ),
        squeeze=False,
    )
    for ax, (caption, rows, cols, values, fmt, cmap, limits) in zip(axes.flat, panels):
        values = np.asarray(values, dtype=float)
        finite = values[np.isfinite(values)]
        if limits is None and finite.size and finite.min() > 0 and finite.max() > 100 * finite.min():
            norm: Normalize = LogNorm(finite.min(), finite.max())  # cells a hundred times apart: each stays readable
        else:
            norm = Normalize(*(limits or (None, None)))
        image = ax.imshow(np.ma.masked_invalid(values), cmap=cmap, aspect="auto", norm=norm)
        ax.set_xticks(range(len(cols)), [str(c) for c in cols], rotation=30, ha="right", fontsize=7)
        ax.set_yticks(range(len(rows)), [str(r) for r in rows], fontsize=7)
        ax.set_xlabel(col_label, fontsize=8)
        ax.set_ylabel(row_label, fontsize=8)
        for r in range(values.shape[0]):
            for c in range(values.shape[1]):
                v = values[r, c]
                ax.text(
                    c,
                    r,
                    fmt.format(v) if np.isfinite(v) else "none",
                    ha="center",
                    va="center",
                    fontsize=6,
                    color="black" if np.isfinite(v) else "red",
                )
        fig.colorbar(image, ax=ax, fraction=0.05)
        ax.set_title(caption, fontsize=9)
    fig.suptitle(title, fontsize=10, x=0.01, ha="left")
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    fig.savefig(path, dpi=90)
    plt.close(fig)
