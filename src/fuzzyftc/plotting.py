"""Figures of a result, laid out as the paper's Figs. 3-5 (panels A-H). The engine never imports this.

For a plant with two subsystems the eight panels are, as in the paper:
A, B outputs ``y_i`` against ``y_di``; C, D velocities ``x_i2`` against ``y_di'``;
E, F tracking errors ``e_i``; G, H commanded torque ``u_i`` and applied torque ``u_i^f``.
Plants with another number of subsystems get one column per subsystem with the same rows.
"""

from __future__ import annotations

import string

import matplotlib

matplotlib.use("Agg")  # figures are written to files; no display is needed
import matplotlib.pyplot as plt
import numpy as np
from matplotlib.ticker import MaxNLocator


def _unit(plant, name, fallback=""):
    return plant.units.get(name, fallback)


def plot_result(result, path=None, title=None, dpi=110):
    """Draw the eight-panel figure of ``result``; save it to ``path`` if given.

    Parameters
    ----------
    result : SimulationResult
    path : str or Path, optional
        PNG (or any matplotlib format) to write.
    title : str, optional
        Figure title; defaults to the scenario name and description.

    Returns
    -------
    matplotlib.figure.Figure
    """
    plant = result.plant
    q = plant.q
    t = result.t
    yd_dot = result.reference(1)
    fig, axes = plt.subplots(4, q, figsize=(5.2 * q, 9.6), sharex=True, squeeze=False)
    letters = iter(string.ascii_uppercase)
    rows = []
    for i in range(q):
        off = plant.offsets[i]
        y_name = plant.state_names[off]
        rows.append(
            [
                ("y", y_name, result.x[:, off], result.yd[:, i], f"$y_{{d{i + 1}}}$"),
                (
                    "v",
                    plant.state_names[off + 1] if plant.orders[i] > 1 else None,
                    result.x[:, off + 1] if plant.orders[i] > 1 else None,
                    yd_dot[:, i],
                    f"$\\dot y_{{d{i + 1}}}$",
                ),
                ("e", f"e{i + 1}", result.error[:, i], None, None),
                ("u", plant.input_names[i], result.u[:, i], result.ua[:, i], None),
            ]
        )
    t_fault = result.scenario.metrics.fault_time
    if t_fault is not None and t_fault > result.scenario.sim.T:
        t_fault = None  # a fault after the horizon is not on the time axis
    limits = result.scenario.actuator_limits(q)
    for r in range(4):
        for i in range(q):
            ax = axes[r, i]
            kind, name, actual, desired, desired_label = rows[i][r]
            letter = next(letters) if q == 2 else None
            if kind == "u":
                ax.plot(t, actual, color="tab:blue", lw=0.8, label=f"$u_{i + 1}$ commanded")
                ax.plot(t, desired, color="tab:orange", lw=0.8, alpha=0.8, label=f"$u^f_{i + 1}$ applied")
                if np.isfinite(limits[i]):
                    for sign in (1, -1):
                        ax.axhline(
                            sign * limits[i],
                            color="tab:red",
                            ls="--",
                            lw=0.7,
                            label="actuator limit" if sign > 0 else None,
                        )
                ax.set_ylabel(f"{name} [{_unit(plant, name, 'input')}]")
            elif kind == "e":
                ax.plot(t, actual, color="tab:purple", lw=0.9)
                ax.axhline(0.0, color="0.6", lw=0.6)
                band = result.scenario.metrics.band
                ax.axhspan(-band, band, color="tab:green", alpha=0.12, lw=0, label=f"±{band} band")
                unit = _unit(plant, plant.state_names[plant.offsets[i]])
                ax.set_ylabel(f"{name} [{unit}]" if unit else name)
            elif actual is None:
                ax.set_visible(False)
                continue
            else:
                actual_color, desired_color = ("tab:blue", "tab:red") if kind == "y" else ("tab:red", "tab:blue")
                ax.plot(t, actual, color=actual_color, lw=1.0, label=f"{name} actual")
                ax.plot(t, desired, color=desired_color, lw=1.0, ls="--", label=desired_label + " desired")
                ax.set_ylabel(f"{name} [{_unit(plant, name)}]")
            if t_fault is not None:
                ax.axvline(t_fault, color="0.3", ls=":", lw=0.9)
            if letter:
                ax.set_title(f"({letter})", loc="left", fontsize=10, fontweight="bold")
            ax.grid(True, alpha=0.3)
            ax.legend(fontsize=7, loc="upper right")
            # a few ticks: matplotlib makes every tick an object at each draw, a sixth of the
            # figure's time with the default locator (docs/performance.md, start-up)
            ax.yaxis.set_major_locator(MaxNLocator(4))
            ax.xaxis.set_major_locator(MaxNLocator(5))
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    if result.diverged:
        for ax in axes.flat:
            ax.axvline(result.diverged_at, color="red", lw=1.2)
    sc = result.scenario
    status = (
        f"  (DIVERGED at t = {result.diverged_at:g} s)"
        if result.diverged
        else "  (CANCELLED)"
        if result.outcome == "cancelled"
        else ""
    )
    fig.suptitle(title or f"{sc.name} [{sc.controller.kind}]: {sc.description}{status}", fontsize=10)
    # fixed margins: tight_layout would draw the whole figure once more just to measure it
    fig.subplots_adjust(left=0.09, right=0.98, top=0.93, bottom=0.06, hspace=0.32, wspace=0.22)
    if path is not None:
        fig.savefig(path, dpi=dpi)
        plt.close(fig)
    return fig


def plot_sensitivity(grid_rows, grid_cols, values, path, row_label, col_label, title, fmt="{:.3f}"):
    """A heat map of a sweep (e.g. the K, Q study of ambiguity A2) with every cell annotated."""
    values = np.asarray(values, dtype=float)
    fig, ax = plt.subplots(figsize=(1.1 * len(grid_cols) + 2.5, 0.6 * len(grid_rows) + 2))
    shown = np.where(np.isfinite(values), values, np.nan)
    image = ax.imshow(np.log10(shown), cmap="viridis_r", aspect="auto")
    ax.set_xticks(range(len(grid_cols)), [str(c) for c in grid_cols])
    ax.set_yticks(range(len(grid_rows)), [str(r) for r in grid_rows])
    ax.set_xlabel(col_label)
    ax.set_ylabel(row_label)
    for r in range(values.shape[0]):
        for c in range(values.shape[1]):
            v = values[r, c]
            ax.text(
                c,
                r,
                fmt.format(v) if np.isfinite(v) else "diverged",
                ha="center",
                va="center",
                fontsize=7,
                color="white" if np.isfinite(v) else "red",
            )
    fig.colorbar(image, ax=ax, label="log10 of the objective")
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
