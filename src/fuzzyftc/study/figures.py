"""The study report's figures (PNG, matplotlib): the post-fault error per test set, the Pareto
front on the test set, the spread over tuning seeds, the Pareto fronts of the tuning trials,
each metric against fault magnitude per controller, and representative trajectories."""

from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")  # figures are written to files; no display is needed
import matplotlib.pyplot as plt
import numpy as np

from .stats import pareto_front, per_run, per_set, present_metrics, stratified_bootstrap


def _colours(names) -> dict:
    cycle = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    return {name: cycle[j % len(cycle)] for j, name in enumerate(names)}


def _log_if_spread(ax, axes: str = "xy") -> None:
    """A logarithmic axis where the plotted positive values span more than a factor of 30."""
    for axis in axes:
        data = [np.asarray(getattr(line, f"get_{axis}data")(), float) for line in ax.lines]
        values = np.concatenate(data) if data else np.array([])
        values = values[np.isfinite(values) & (values > 0)]
        if values.size and values.max() > 30 * values.min():
            getattr(ax, f"set_{axis}scale")("log")


def plot_sets(rows, metric: str, label: str, seed: int, path) -> None:
    """Each controller's mean ``metric`` per test set with its 95 % interval over the set's runs
    (every tuning seed's runs pooled), the sets grouped into interpolation and extrapolation."""
    table = per_set(rows, metric, seed)
    sets = list(dict.fromkeys(rows["set"]))
    group_of = dict(zip(rows["set"], rows["group"])) if "group" in rows else {}
    order = sorted(sets, key=lambda s: (group_of.get(s) != "interpolation", sets.index(s)))
    names = list(dict.fromkeys(table["controller"]))
    colours = _colours(names)
    fig, ax = plt.subplots(figsize=(max(7.0, 0.55 * len(order) + 2), 4.4))
    width = 0.8 / max(len(names), 1)
    for j, name in enumerate(names):
        mine = table[table["controller"] == name].set_index("set").reindex(order)
        x = np.arange(len(order)) - 0.4 + (j + 0.5) * width
        mean, low, high = (mine[c].to_numpy(float) for c in ("mean", "low", "high"))
        ax.errorbar(
            x, mean, yerr=[mean - low, high - mean], fmt="o", ms=3.5, lw=1, capsize=2, color=colours[name], label=name
        )
        failed = mine["failed"].to_numpy() > 0
        if failed.any():
            ax.plot(
                x[failed],
                np.full(failed.sum(), 1.0),
                "x",
                color=colours[name],
                transform=ax.get_xaxis_transform(),
                clip_on=False,
            )
    split = sum(1 for s in order if group_of.get(s) == "interpolation")
    if 0 < split < len(order):
        ax.axvline(split - 0.5, color="k", lw=0.8, ls="--")
        ax.text(split / 2 - 0.5, 1.01, "interpolation", transform=ax.get_xaxis_transform(), ha="center", fontsize=8)
        ax.text(
            (split + len(order)) / 2 - 0.5,
            1.01,
            "extrapolation",
            transform=ax.get_xaxis_transform(),
            ha="center",
            fontsize=8,
        )
    values = table["mean"].to_numpy(float)
    values = values[np.isfinite(values) & (values > 0)]
    if values.size and values.max() > 30 * values.min():
        ax.set_yscale("log")
    ax.set_xticks(np.arange(len(order)), order, rotation=45, ha="right", fontsize=7)
    ax.set_ylabel(label, fontsize=9)
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=7, ncol=min(len(names), 5), loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_front(rows, front_rows, metric: str, chattering: str, limit: float | None, path) -> None:
    """Every candidate run on the test set (the constrained and unconstrained choices of each
    tuning seed, and the training front's trials) as its mean ``chattering`` (x) and mean
    ``metric`` (y) over the test runs, with each controller's non-dominated front among the
    candidates within ``limit`` (dashed: the limit)."""
    frames = [rows] if front_rows is None else [rows, front_rows]
    import pandas as pd

    all_rows = pd.concat(frames, ignore_index=True)
    names = list(dict.fromkeys(all_rows["controller"]))
    colours = _colours(names)
    fig, ax = plt.subplots(figsize=(6.6, 4.4))
    markers = {"constrained": "o", "unconstrained": "s", "front": "."}
    for name in names:
        mine = all_rows[all_rows["controller"] == name]
        points = []
        for (choice, _, _), group in mine.groupby(["choice", "tuning_seed", "trial"], sort=False):
            x, y = float(np.nanmean(per_run(group, chattering))), float(np.nanmean(per_run(group, metric)))
            points.append((x, y, choice))
        xs = np.array([p[0] for p in points])
        ys = np.array([p[1] for p in points])
        for choice, marker in markers.items():
            chosen = np.array([p[2] == choice for p in points])
            if chosen.any():
                ax.plot(
                    xs[chosen],
                    ys[chosen],
                    marker,
                    ms=5 if marker != "." else 7,
                    color=colours[name],
                    mfc="none" if choice == "unconstrained" else colours[name],
                    ls="none",
                )
        within = np.isfinite(xs) & (xs <= (limit if limit is not None else np.inf))
        front = pareto_front(np.where(within, xs, np.nan), ys)
        ax.plot(xs[front], ys[front], "-", color=colours[name], lw=1.2, label=f"{name} ({front.size} on the front)")
    if limit is not None:
        ax.axvline(limit, color="k", ls="--", lw=0.8)
    _log_if_spread(ax)
    ax.set_xlabel(f"mean {chattering} over the test runs")
    ax.set_ylabel(f"mean {metric} over the test runs")
    ax.set_title("test set: filled the constrained choice, hollow unconstrained, dots the training front", fontsize=8)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_seed_spread(rows, metric: str, label: str, seed: int, path) -> None:
    """Each controller's mean test ``metric`` with its interval (within the test sets) per tuning
    seed: filled for the constrained choice, hollow for the unconstrained one."""
    names = list(dict.fromkeys(rows["controller"]))
    colours = _colours(names)
    seeds = sorted(rows["tuning_seed"].unique())
    fig, ax = plt.subplots(figsize=(max(5.0, 1.3 * len(names) + 1.5), 4.0))
    for j, name in enumerate(names):
        for k, tuning_seed in enumerate(seeds):
            for choice, offset, fill in (("constrained", -0.1, True), ("unconstrained", 0.1, False)):
                group = rows[
                    (rows["controller"] == name) & (rows["tuning_seed"] == tuning_seed) & (rows["choice"] == choice)
                ]
                if not len(group):
                    continue
                mean, low, high = stratified_bootstrap(per_run(group, metric), group["set"], seed)
                x = j + offset + 0.12 * (k - (len(seeds) - 1) / 2)
                ax.errorbar(
                    [x],
                    [mean],
                    yerr=[[mean - low], [high - mean]],
                    fmt="o",
                    ms=4,
                    capsize=2,
                    color=colours[name],
                    mfc=colours[name] if fill else "none",
                )
    _log_if_spread(ax, "y")
    ax.set_xticks(np.arange(len(names)), names, fontsize=8)
    ax.set_ylabel(label, fontsize=9)
    ax.set_title(
        f"per tuning seed ({', '.join(map(str, seeds))}): filled constrained, hollow unconstrained", fontsize=8
    )
    ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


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
