"""The study report's figures (PNG, matplotlib): Pareto fronts of the tuning trials, each metric
against fault magnitude per controller, and representative trajectories on one test run."""

from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")  # figures are written to files; no display is needed
import matplotlib.pyplot as plt
import numpy as np

from .stats import pareto_front, per_set, present_metrics


def plot_pareto(trials: dict, x_label: str, y_label: str, path) -> None:
    """Every controller's tuning trials in (``x``, ``y``) and their non-dominated front.

    Parameters
    ----------
    trials : dict
        Controller name -> ``(x, y)``, two arrays of shape (trials,) (failed trials as NaN).
    """
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for name, (x, y) in trials.items():
        x, y = np.asarray(x, float), np.asarray(y, float)
        (points,) = ax.plot(x, y, ".", ms=3, alpha=0.3)
        front = pareto_front(x, y)
        ax.plot(x[front], y[front], "-o", ms=3, color=points.get_color(), label=f"{name} ({front.size} on the front)")
    for axis, values in (("x", [v[0] for v in trials.values()]), ("y", [v[1] for v in trials.values()])):
        finite = np.concatenate([np.asarray(v, float) for v in values])
        finite = finite[np.isfinite(finite) & (finite > 0)]
        if finite.size and finite.max() > 30 * finite.min():
            getattr(ax, f"set_{axis}scale")("log")
    ax.set_xlabel(x_label)
    ax.set_ylabel(y_label)
    ax.set_title("tuning trials on the training set and their Pareto fronts", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_magnitudes(rows, path) -> None:
    """One panel per (metric, family): each controller's mean over the seeds against the test
    sets' fault magnitude (a family without magnitudes: its sets in order)."""
    metrics = present_metrics(rows)
    families = list(dict.fromkeys(rows["family"]))
    fig, axes = plt.subplots(
        len(metrics), len(families), figsize=(3.4 * len(families), 2.3 * len(metrics)), squeeze=False
    )
    for i, (metric, label) in enumerate(metrics):
        table = per_set(rows, metric)
        for j, family in enumerate(families):
            ax = axes[i, j]
            for name, group in table[table["family"] == family].groupby("controller", sort=False):
                magnitudes = group["magnitude"].to_numpy(float)
                x = magnitudes if np.isfinite(magnitudes).all() else np.arange(len(group))
                (line,) = ax.plot(x, group["mean"].to_numpy(float), "-o", ms=3, lw=1.2, label=name)
                failed = group["failed"].to_numpy() > 0
                if failed.any():  # failures marked at the panel's top edge
                    ax.plot(
                        x[failed],
                        np.full(failed.sum(), 1.0),
                        "x",
                        color=line.get_color(),
                        transform=ax.get_xaxis_transform(),
                        clip_on=False,
                    )
            values = table[table["family"] == family]["mean"].to_numpy(float)
            values = values[np.isfinite(values) & (values > 0)]
            if values.size and values.max() > 100 * values.min():
                ax.set_yscale("log")
            if i == 0:
                ax.set_title(family, fontsize=9)
            if j == 0:
                ax.set_ylabel(label, fontsize=8)
            if i == len(metrics) - 1:
                ax.set_xlabel("fault magnitude", fontsize=8)
            ax.tick_params(labelsize=7)
            ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_trajectories(results: dict, title: str, path) -> None:
    """Tracking error of every output and command of every input against time, one line per
    controller (``results``: name -> full :class:`fuzzyftc.SimulationResult`)."""
    first = next(iter(results.values()))
    q = first.plant.q
    fig, axes = plt.subplots(2, q, figsize=(5.2 * q, 5.2), squeeze=False, sharex=True)
    for name, result in results.items():
        for i in range(q):
            axes[0, i].plot(result.t, result.error[:, i], lw=1.0, label=name)
            axes[1, i].plot(result.t, result.u[:, i], lw=0.8, label=name)
    for i in range(q):
        axes[0, i].set_title(f"tracking error e{i + 1} [rad]", fontsize=9)
        axes[1, i].set_title(f"commanded u{i + 1} [N·m] (dashed: the actuator limit)", fontsize=9)
        axes[1, i].set_xlabel("t [s]")
        # the median controller's 99th percentile: one controller's command far beyond the others (or
        # beyond the actuator limit) goes off the panel instead of flattening every other line
        peak = float(np.median([np.nanpercentile(np.abs(r.u[:, i]), 99) for r in results.values()]))
        limit = first.scenario.actuator.limit
        limit = limit[i] if isinstance(limit, list) else limit
        if limit is not None:
            for sign in (-1, 1):
                axes[1, i].axhline(sign * limit, color="k", ls="--", lw=0.7)
            peak = max(peak, limit)
        if math.isfinite(peak) and peak > 0:
            axes[1, i].set_ylim(-1.3 * peak, 1.3 * peak)
        for ax in axes[:, i]:
            ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
