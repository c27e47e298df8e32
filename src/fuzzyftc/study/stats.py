"""The study's tables and its verdict: per-run metrics, bootstrap confidence intervals, the ranking,
paired comparisons with the leader, and the sentences the report states, all computed from the
test rows (nothing in the verdict is written by hand).

A metric without an output prefix (``rmse``) is the worst output's (or input's) value of a run;
a run that did not complete (diverged, raised) counts as a failure and is left out of the means;
a value that is not finite (a ``recovery_time`` that never came) is left out and counted.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from ..tuning.problem import metric_columns

#: the metrics the report compares: (metric, label with unit)
REPORT_METRICS = (
    ("rmse", "tracking RMSE [rad]"),
    ("peak_after_fault", "peak |e| after the fault [rad]"),
    ("recovery_time", "recovery time [s]"),
    ("u_peak", "peak commanded |u| [N·m]"),
    ("chattering", "chattering [N·m/s]"),
    ("energy", "control energy [N²·m²·s]"),
    ("saturated_time", "time at the actuator limit [s]"),
)
CONFIDENCE = 0.95
RESAMPLES = 2000


def per_run(rows: pd.DataFrame, metric: str) -> pd.Series:
    """The worst output's (or input's) ``metric`` of each row; NaN where the run did not complete
    or the value is not finite."""
    columns = metric_columns(metric, rows.columns)
    if not columns:
        return pd.Series(np.nan, index=rows.index)
    values = rows[columns].apply(lambda c: pd.to_numeric(c, errors="coerce")).to_numpy(float).max(axis=1)
    values[~np.isfinite(values) | (rows["outcome"] != "completed").to_numpy()] = np.nan
    return pd.Series(values, index=rows.index)


def present_metrics(rows: pd.DataFrame) -> list[tuple[str, str]]:
    return [(m, label) for m, label in REPORT_METRICS if metric_columns(m, rows.columns)]


def bootstrap_mean(values, seed: int) -> tuple[float, float, float]:
    """``(mean, low, high)``: the mean of the finite ``values`` and its 95 % percentile bootstrap
    interval (``scipy.stats.bootstrap``, 2000 resamples); NaNs when there is no value."""
    from scipy.stats import bootstrap

    x = np.asarray(values, float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return math.nan, math.nan, math.nan
    mean = float(x.mean())
    if x.size < 2 or np.ptp(x) == 0:
        return mean, mean, mean
    ci = bootstrap(
        (x,),
        np.mean,
        n_resamples=RESAMPLES,
        confidence_level=CONFIDENCE,
        method="percentile",
        random_state=np.random.default_rng(seed),
    ).confidence_interval
    return mean, float(ci.low), float(ci.high)


def ranking(rows: pd.DataFrame, primary: str, seed: int) -> pd.DataFrame:
    """One row per controller, best first: fewest failed test runs, then the lowest mean ``primary``
    over the completed ones. Columns: ``rank``, ``controller``, ``runs``, ``failed``, and per metric
    ``m`` the mean ``m`` with ``m_low``, ``m_high`` (its 95 % bootstrap interval) and ``m_missing``
    (completed runs where it is not finite)."""
    table = []
    for name, group in rows.groupby("controller", sort=False):
        row = {"controller": name, "runs": len(group), "failed": int((group["outcome"] != "completed").sum())}
        completed = group["outcome"] == "completed"
        for metric, _ in present_metrics(rows):
            values = per_run(group, metric)
            row[metric], row[f"{metric}_low"], row[f"{metric}_high"] = bootstrap_mean(values, seed)
            row[f"{metric}_missing"] = int((completed & values.isna()).sum())
        table.append(row)
    frame = pd.DataFrame(table).sort_values(["failed", primary], kind="stable").reset_index(drop=True)
    frame.insert(0, "rank", np.arange(1, len(frame) + 1))
    return frame


def paired_ratio(rows: pd.DataFrame, metric: str, leader: str, other: str, seed: int) -> dict:
    """``mean(other) / mean(leader)`` of ``metric`` over the test runs both completed (paired by
    set and seed), with its 95 % bootstrap interval over the pairs."""
    from scipy.stats import bootstrap

    def keyed(name):
        group = rows[rows["controller"] == name]
        return pd.Series(per_run(group, metric).to_numpy(), index=pd.MultiIndex.from_frame(group[["set", "seed"]]))

    both = pd.concat([keyed(leader), keyed(other)], axis=1, keys=["leader", "other"]).dropna()
    if both.empty or both["leader"].mean() == 0:
        return {"pairs": len(both), "ratio": math.nan, "low": math.nan, "high": math.nan}
    ratio = float(both["other"].mean() / both["leader"].mean())
    if len(both) < 2:
        return {"pairs": 1, "ratio": ratio, "low": ratio, "high": ratio}
    statistic = lambda a, b, axis=-1: np.mean(b, axis=axis) / np.mean(a, axis=axis)
    ci = bootstrap(
        (both["leader"].to_numpy(), both["other"].to_numpy()),
        statistic,
        paired=True,
        n_resamples=RESAMPLES,
        confidence_level=CONFIDENCE,
        method="percentile",
        vectorized=True,
        random_state=np.random.default_rng(seed),
    ).confidence_interval
    return {"pairs": len(both), "ratio": ratio, "low": float(ci.low), "high": float(ci.high)}


def per_set(rows: pd.DataFrame, metric: str) -> pd.DataFrame:
    """Mean ``metric`` and failed runs per controller and test set (columns ``controller``, ``set``,
    ``family``, ``magnitude``, ``mean``, ``failed``, ``runs``)."""
    frame = rows[["controller", "set", "family", "magnitude"]].copy()
    frame["value"] = per_run(rows, metric)
    frame["failed"] = (rows["outcome"] != "completed").astype(int)
    return (
        frame.groupby(["controller", "set", "family", "magnitude"], sort=False, dropna=False)
        .agg(mean=("value", "mean"), failed=("failed", "sum"), runs=("failed", "size"))
        .reset_index()
    )


def _number(value: float) -> str:
    return "n/a" if value is None or not np.isfinite(value) else f"{value:.3g}"


def verdict(rows: pd.DataFrame, table: pd.DataFrame, primary: str, seed: int) -> list[str]:
    """The report's plain-words verdict: who ranks first and by how much, who wins each metric, and
    where each controller fails; every number in it comes from the tables."""
    labels = dict(REPORT_METRICS)
    sentences = []
    leader = table.iloc[0]["controller"]
    lead = table.iloc[0]
    sentences.append(
        f"{leader} ranks first: {int(lead['failed'])} of {int(lead['runs'])} test runs failed, mean "
        f"{labels.get(primary, primary)} {_number(lead[primary])} (95 % CI {_number(lead[primary + '_low'])} to "
        f"{_number(lead[primary + '_high'])})."
    )
    for _, row in table.iloc[1:].iterrows():
        pair = paired_ratio(rows, primary, leader, row["controller"], seed)
        if not np.isfinite(pair["ratio"]):
            sentences.append(
                f"{row['controller']}: no test run completed by both it and {leader}, "
                f"{int(row['failed'])} of {int(row['runs'])} failed."
            )
            continue
        if pair["low"] > 1:
            how = "worse, a difference the 95 % interval does not cross 1"
        elif pair["high"] < 1:
            how = f"better on the runs both completed (it ranks below {leader} by failed runs)"
        else:
            how = "not distinguishable from it: the 95 % interval contains 1"
        sentences.append(
            f"{row['controller']} (rank {int(row['rank'])}, {int(row['failed'])} failed): its mean {primary} is "
            f"{pair['ratio']:.2f} times {leader}'s over the {pair['pairs']} runs both completed "
            f"(95 % CI {pair['low']:.2f} to {pair['high']:.2f}): {how}."
        )
    for metric, label in present_metrics(rows):
        if metric == primary or table[metric].isna().all():
            continue
        best = table.loc[table[metric].idxmin()]
        others = table[table["controller"] != best["controller"]][metric].dropna()
        runner_up = table.loc[others.idxmin(), "controller"] if len(others) else None
        if runner_up is None:
            margin = ""
        elif _number(others.min()) == _number(best[metric]):
            margin = f", tied at three digits with {runner_up}"
        else:
            margin = f", next best {runner_up} {_number(others.min())}"
        sentences.append(
            f"Lowest {label}: {best['controller']}, {_number(best[metric])} "
            f"(95 % CI {_number(best[metric + '_low'])} to {_number(best[metric + '_high'])}){margin}."
        )
    sets = per_set(rows, primary)
    for name, group in sets.groupby("controller", sort=False):
        failed = group[group["failed"] > 0]
        if len(failed):
            where = ", ".join(f"{r['set']} ({int(r['failed'])} of {int(r['runs'])})" for _, r in failed.iterrows())
            sentences.append(f"{name} fails (diverges or raises) on: {where}.")
        finite = group.dropna(subset=["mean"])
        if len(finite):
            worst = finite.loc[finite["mean"].idxmax()]
            sentences.append(
                f"{name} is weakest on {worst['set']}: mean {primary} {_number(worst['mean'])}, "
                f"against {_number(finite['mean'].min())} on its easiest test set."
            )
        missing = (
            table.loc[table["controller"] == name, "recovery_time_missing"]
            if "recovery_time_missing" in table
            else pd.Series(dtype=float)
        )
        if len(missing) and int(missing.iloc[0]) > 0:
            sentences.append(
                f"{name} never returned into the recovery band in {int(missing.iloc[0])} completed test runs."
            )
    return sentences


def at_bounds(parameters, params: dict, margin: float = 0.02) -> list[str]:
    """The numeric parameters whose tuned value lies within ``margin`` of either end of its range
    (in the search's own scale, logarithmic for ``log``): the search would have gone further."""
    edge = []
    for p in parameters:
        if p.type == "choice" or p.key not in params:
            continue
        u = p.to_unit(params[p.key])
        if u <= margin or u >= 1 - margin:
            edge.append(
                f"{p.key} = {params[p.key]:.4g} ({'lower' if u <= margin else 'upper'} bound "
                f"{p.low if u <= margin else p.high:g})"
            )
    return edge


def edge_sentences(problems: dict, best: dict) -> list[str]:
    """A sentence per controller whose tuned parameters sit at the edge of their ranges."""
    out = []
    for name, problem in problems.items():
        edge = at_bounds(problem.parameters, best[name])
        if edge:
            out.append(
                f"{name}'s tuned values at the edge of their ranges: {'; '.join(edge)}; its ranking holds "
                "for these ranges, wider ones might move it."
            )
    return out


def saturation_sentences(table: pd.DataFrame, horizon: float) -> list[str]:
    """A sentence per controller that spends more than a tenth of the run at the actuator limit."""
    if "saturated_time" not in table:
        return []
    return [
        f"{r['controller']} spends {r['saturated_time']:.3g} s of the {horizon:g} s runs at the actuator limit "
        f"(mean; peak commanded |u| {_number(r.get('u_peak', math.nan))} N·m): it works saturated."
        for _, r in table.iterrows()
        if np.isfinite(r["saturated_time"]) and r["saturated_time"] > 0.1 * horizon
    ]


def pareto_front(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Indices of the points not dominated in (``x``, ``y``), both minimised, sorted by ``x``."""
    order = np.lexsort((y, x))
    front, best_y = [], math.inf
    for i in order:
        if np.isfinite(x[i]) and np.isfinite(y[i]) and y[i] < best_y:
            front.append(i)
            best_y = y[i]
    return np.array(front, dtype=int)
