"""The study's tables and its verdict, computed from the test rows (nothing in the verdict is
written by hand): per-run metrics, intervals that respect the design, paired comparisons, the
rankings per tuning seed, winners per group of test sets, deployability under the stated limits.

The design: every controller, once tuned per sampler seed, runs every test set with the same run
seeds. Runs of one set share its fault and differ only in their seeds, so the sets are strata:

- a mean's interval is a bootstrap that resamples the runs *within* each test set
  (:func:`stratified_bootstrap`), the overall mean being the mean over all runs;
- the test sets weigh equally, whatever the scale of their errors: a controller's *score* on a
  metric is the geometric mean over the test sets of its set mean divided by the lowest set mean
  of the controllers compared (1: the best on every set; :func:`relative_scores`), so that one set
  where every controller loses the pendulum (a stuck actuator: errors of radians, not milliradians)
  cannot decide the ranking alone, as it did a plain mean over all runs;
- two controllers are compared on the same runs (paired by set and seed,
  :func:`paired_comparison`): the geometric mean over the sets of the ratio of their set means,
  with a paired bootstrap within sets, and the Wilcoxon signed-rank test of the differences
  (scipy.stats.wilcoxon);
- a controller *wins* a group of sets when its paired interval against every other controller
  lies on its side of 1; otherwise the group has *no winner* (the intervals overlap);
- a statement holds for the study only if it holds for every tuning seed.

A metric without an output prefix (``rmse_after_fault``) is the worst output's (or input's) value
of a run; a run that did not complete (diverged, raised) counts as a failure and is left out of
the means; a value that is not finite (a ``recovery_time`` that never came) is left out and counted.
"""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

from ..tuning.problem import metric_columns, run_values
from ..tuning.spec import statistic

#: the metrics the report compares: (metric, label with its window and signal, unit)
REPORT_METRICS = (
    ("rmse_after_fault", "RMSE after the fault [rad]"),
    ("rmse_transient", "RMSE over the transient [rad]"),
    ("rmse", "RMSE, whole run [rad]"),
    ("peak_after_fault", "peak |e| after the fault [rad]"),
    ("recovery_time", "recovery time [s]"),
    ("chattering_applied", "chattering of the applied torque [N·m/s]"),
    ("saturated_time", "time at the actuator limit [s]"),
    ("u_peak", "peak commanded |u| [N·m]"),
    ("chattering", "chattering of the command [N·m/s]"),
    ("energy", "delivered energy [N²·m²·s]"),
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
    """The :data:`REPORT_METRICS` these rows have."""
    return [(m, label) for m, label in REPORT_METRICS if metric_columns(m, rows.columns)]


def metric_label(metric: str) -> str:
    """A metric's label for tables and sentences (its name where it has none)."""
    return dict(REPORT_METRICS).get(metric, metric)


def _percentile_interval(replicates: np.ndarray) -> tuple[float, float]:
    alpha = (1.0 - CONFIDENCE) / 2.0
    return float(np.quantile(replicates, alpha)), float(np.quantile(replicates, 1.0 - alpha))


def stratified_bootstrap(values, strata, seed: int, resamples: int = RESAMPLES) -> tuple[float, float, float]:
    """``(mean, low, high)``: the mean of the finite ``values`` and its 95 % percentile interval by a
    bootstrap that resamples, with replacement, the values *within* each stratum (``strata``: a
    label per value, the test set), so that every resample keeps each set's share of the runs;
    NaNs when no value is finite.

    Each replicate is ``sum_s sum_{j in resample_s} v_j / N``: the mean over all ``N`` values with
    every stratum ``s`` redrawn at its own size ``n_s``.
    """
    x = np.asarray(values, float)
    labels = np.asarray(strata)
    keep = np.isfinite(x)
    x, labels = x[keep], labels[keep]
    if x.size == 0:
        return math.nan, math.nan, math.nan
    mean = float(x.mean())
    if x.size < 2 or np.ptp(x) == 0:
        return mean, mean, mean
    rng = np.random.default_rng(seed)
    totals = np.zeros(resamples)
    for label in pd.unique(labels):
        group = x[labels == label]
        picks = rng.integers(0, group.size, size=(resamples, group.size))
        totals += group[picks].sum(axis=1)
    low, high = _percentile_interval(totals / x.size)
    return mean, low, high


def paired_comparison(rows: pd.DataFrame, metric: str, leader: str, other: str, seed: int) -> dict:
    """``other`` against ``leader`` on the runs both completed (paired by test set and run seed):
    ``ratio``, the geometric mean over the test sets of ``mean_s(other) / mean_s(leader)`` (each
    set weighs equally; one set: the ratio of the means), with its 95 % interval by a paired
    bootstrap within the test sets; ``wilcoxon_p`` (the two-sided signed-rank test of the
    differences; NaN with fewer than 2 pairs or no difference), ``pairs``, ``other_better`` (pairs
    where ``other`` is lower) and ``pooled`` (the ratio of the means over all pairs, for reference)."""
    from scipy.stats import wilcoxon

    def keyed(name):
        group = rows[rows["controller"] == name]
        return pd.Series(per_run(group, metric).to_numpy(), index=pd.MultiIndex.from_frame(group[["set", "seed"]]))

    both = pd.concat([keyed(leader), keyed(other)], axis=1, keys=["leader", "other"]).dropna()
    out = {"pairs": len(both), "ratio": math.nan, "low": math.nan, "high": math.nan, "wilcoxon_p": math.nan}
    out["other_better"] = int((both["other"] < both["leader"]).sum())
    out["pooled"] = math.nan
    if both.empty or both["leader"].mean() == 0:
        return out
    a, b = both["leader"].to_numpy(), both["other"].to_numpy()
    out["pooled"] = float(b.mean() / a.mean())
    sets = both.index.get_level_values("set").to_numpy()
    labels = pd.unique(sets)
    members = [np.flatnonzero(sets == label) for label in labels]
    with np.errstate(divide="ignore", invalid="ignore"):
        out["ratio"] = float(np.exp(np.mean([np.log(b[m].mean() / a[m].mean()) for m in members])))
        if len(both) < 2:
            out["low"] = out["high"] = out["ratio"]
            return out
        rng = np.random.default_rng(seed)
        logs = np.zeros(RESAMPLES)
        for m in members:
            picks = m[rng.integers(0, m.size, size=(RESAMPLES, m.size))]
            logs += np.log(b[picks].sum(axis=1) / a[picks].sum(axis=1))
        out["low"], out["high"] = _percentile_interval(np.exp(logs / len(members)))
    if np.any(a != b):
        out["wilcoxon_p"] = float(wilcoxon(b, a).pvalue)
    return out


def relative_scores(rows: pd.DataFrame, metric: str, seed: int) -> pd.DataFrame:
    """Per controller: ``score``, the geometric mean over the test sets of its mean ``metric`` on
    the set divided by the lowest mean on that set among the controllers of ``rows`` (1: the lowest
    on every set), and ``score_low``, ``score_high``: its 95 % interval by a bootstrap that
    resamples each controller's runs within each set. A set where a controller completed no run
    is left out of every controller's score (its failures are counted apart)."""
    frame = rows[["controller", "set"]].copy()
    frame["value"] = per_run(rows, metric).to_numpy()
    frame = frame.dropna(subset=["value"])
    names = list(dict.fromkeys(rows["controller"]))
    sets = [s for s, g in frame.groupby("set", sort=False) if set(g["controller"]) == set(names)]
    rng = np.random.default_rng(seed)
    logs, samples = np.zeros(len(names)), np.zeros((RESAMPLES, len(names)))
    for label in sets:
        group = frame[frame["set"] == label]
        means, drawn = np.zeros(len(names)), np.zeros((RESAMPLES, len(names)))
        for c, name in enumerate(names):
            values = group.loc[group["controller"] == name, "value"].to_numpy()
            means[c] = values.mean()
            drawn[:, c] = values[rng.integers(0, values.size, size=(RESAMPLES, values.size))].mean(axis=1)
        with np.errstate(divide="ignore", invalid="ignore"):
            logs += np.log(means / means.min())
            samples += np.log(drawn / drawn.min(axis=1, keepdims=True))
    if not sets:
        return pd.DataFrame({"controller": names, "score": math.nan, "score_low": math.nan, "score_high": math.nan})
    intervals = [_percentile_interval(np.exp(samples[:, c] / len(sets))) for c in range(len(names))]
    return pd.DataFrame(
        {
            "controller": names,
            "score": np.exp(logs / len(sets)),
            "score_low": [low for low, _ in intervals],
            "score_high": [high for _, high in intervals],
        }
    )


def ranking(rows: pd.DataFrame, primary: str, seed: int) -> pd.DataFrame:
    """One row per controller, best first: fewest failed test runs, then the lowest ``score`` of
    ``primary`` (:func:`relative_scores`: every test set weighs equally). Columns: ``rank``,
    ``controller``, ``runs``, ``failed``, ``score`` with ``score_low``, ``score_high``, and per
    metric ``m`` the mean ``m`` over the completed runs with ``m_low``, ``m_high`` (its 95 %
    interval, resampled within the test sets) and ``m_missing`` (completed runs where it is not
    finite)."""
    table = []
    for name, group in rows.groupby("controller", sort=False):
        row = {"controller": name, "runs": len(group), "failed": int((group["outcome"] != "completed").sum())}
        completed = group["outcome"] == "completed"
        reported = [metric for metric, _ in present_metrics(rows)]
        for metric in reported if primary in reported else [primary, *reported]:  # e.g. one output's y2.iae
            values = per_run(group, metric)
            row[metric], row[f"{metric}_low"], row[f"{metric}_high"] = stratified_bootstrap(values, group["set"], seed)
            row[f"{metric}_missing"] = int((completed & values.isna()).sum())
        table.append(row)
    frame = pd.DataFrame(table).merge(relative_scores(rows, primary, seed), on="controller", how="left")
    frame = frame.sort_values(["failed", "score", primary], kind="stable").reset_index(drop=True)
    frame.insert(0, "rank", np.arange(1, len(frame) + 1))
    return frame


def rankings(rows: pd.DataFrame, primary: str, seed: int) -> list[dict]:
    """The ranking of every tuning seed and choice (``constrained``, ``unconstrained``), in that
    order: ``{tuning_seed, choice, table}``."""
    out = []
    for choice in ("constrained", "unconstrained"):
        for tuning_seed in sorted(rows["tuning_seed"].unique()):
            chosen = rows[(rows["choice"] == choice) & (rows["tuning_seed"] == tuning_seed)]
            if len(chosen):
                out.append({"tuning_seed": int(tuning_seed), "choice": choice, "table": ranking(chosen, primary, seed)})
    return out


def per_set(rows: pd.DataFrame, metric: str, seed: int = 0) -> pd.DataFrame:
    """Mean ``metric``, its 95 % bootstrap interval over the set's runs, and failed runs per
    controller and test set (columns ``controller``, ``set``, ``family``, ``magnitude``, ``group``
    where present, ``mean``, ``low``, ``high``, ``failed``, ``runs``)."""
    keys = [k for k in ("controller", "set", "family", "magnitude", "group") if k in rows]
    frame = rows[keys].copy()
    frame["value"] = per_run(rows, metric)
    frame["failed"] = (rows["outcome"] != "completed").astype(int)
    out = []
    for key, group in frame.groupby(keys, sort=False, dropna=False):
        mean, low, high = stratified_bootstrap(group["value"], np.zeros(len(group)), seed)
        out.append(
            {
                **dict(zip(keys, key)),
                "mean": mean,
                "low": low,
                "high": high,
                "failed": int(group["failed"].sum()),
                "runs": len(group),
            }
        )
    return pd.DataFrame(out)


def winner(rows: pd.DataFrame, metric: str, seed: int) -> dict:
    """The winner of ``rows`` (one tuning seed and choice, any set of test sets): the controller
    with the lowest score of ``metric`` among those with the fewest failures, if its paired interval
    against every other controller lies above 1 (each other is worse); else ``None`` with the
    controllers it cannot be told from (``tied``)."""
    table = ranking(rows, metric, seed)
    leader = table.iloc[0]["controller"]
    tied = []
    for _, row in table.iloc[1:].iterrows():
        if int(row["failed"]) > int(table.iloc[0]["failed"]):
            continue  # more failures: it loses whatever its mean
        pair = paired_comparison(rows, metric, leader, row["controller"], seed)
        if not pair["low"] > 1.0:
            tied.append(row["controller"])
    return {"leader": leader, "winner": None if tied else leader, "tied": tied}


def groups_of(rows: pd.DataFrame) -> list[tuple[str, pd.Series]]:
    """The groups of test sets the verdict names a winner for: every set, interpolation,
    extrapolation, then each family: ``(label, mask of the rows)``."""
    out = [("all test sets", pd.Series(True, index=rows.index))]
    for group in ("interpolation", "extrapolation"):
        mask = rows["group"] == group
        if mask.any():
            out.append((group, mask))
    for family in dict.fromkeys(rows["family"]):
        out.append((f"family: {family}", rows["family"] == family))
    return out


def group_winners(rows: pd.DataFrame, metric: str, seed: int) -> list[dict]:
    """Per group of :func:`groups_of` and tuning seed (constrained choice): its :func:`winner`; and
    ``verdict``: the winner if the same controller wins with every tuning seed, else ``None``."""
    constrained = rows[rows["choice"] == "constrained"]
    out = []
    for label, mask in groups_of(constrained):
        per_seed = {}
        for tuning_seed in sorted(constrained["tuning_seed"].unique()):
            chosen = constrained[mask & (constrained["tuning_seed"] == tuning_seed)]
            per_seed[int(tuning_seed)] = winner(chosen, metric, seed)
        winners = {w["winner"] for w in per_seed.values()}
        out.append({"group": label, "per_seed": per_seed, "verdict": winners.pop() if len(winners) == 1 else None})
    return out


def deployability(rows: pd.DataFrame, limits, failure: float) -> pd.DataFrame:
    """Per controller and tuning seed (constrained choice): ``failed`` (test runs that diverged or
    raised), each limit's value over the completed test runs (its statistic over the runs of its
    metric, combined over inputs by its ``across``), and ``deployable``: no failed run and every
    limit holds."""
    constrained = rows[rows["choice"] == "constrained"]
    out = []
    for (name, tuning_seed), group in constrained.groupby(["controller", "tuning_seed"], sort=False):
        completed = group[group["outcome"] == "completed"].reset_index(drop=True)
        row = {"controller": name, "tuning_seed": int(tuning_seed), "failed": int(len(group) - len(completed))}
        holds = [row["failed"] == 0]
        for limit in limits:
            value = statistic(run_values(completed, limit, failure), limit.statistic) if len(completed) else math.nan
            row[limit.label] = value
            holds.append(bool(value <= limit.max))
        row["deployable"] = all(holds)
        out.append(row)
    return pd.DataFrame(out)


def _number(value: float) -> str:
    return "n/a" if value is None or not np.isfinite(value) else f"{value:.3g}"


def _seeds(seeds) -> str:
    seeds = sorted(seeds)
    return f"seed{'s' if len(seeds) > 1 else ''} {', '.join(map(str, seeds))}"


def verdict(
    rows: pd.DataFrame,
    primary: str,
    seed: int,
    limits,
    failure: float,
    transient: str | None = "rmse_transient",
) -> list[str]:
    """The report's plain-words verdict, every number from the tables: who leads on ``primary``
    with each tuning seed and what holds across the seeds, the winner of each group of test sets
    (or none), the paired comparisons with the leader, deployability under ``limits``, each
    controller's best and worst test sets, failures, and what the limits and the transient change."""
    sentences = []
    label = metric_label(primary)
    constrained = rows[rows["choice"] == "constrained"]
    seeds = sorted(int(s) for s in constrained["tuning_seed"].unique())
    tables = {s: ranking(constrained[constrained["tuning_seed"] == s], primary, seed) for s in seeds}
    leaders = {s: t.iloc[0]["controller"] for s, t in tables.items()}
    if len(set(leaders.values())) == 1:
        leader = leaders[seeds[0]]
        means = ", ".join(_number(tables[s].iloc[0][primary]) for s in seeds)
        sentences.append(
            f"With the limits of tuning, {leader} has the lowest {label} with every tuning seed "
            f"(every test set weighing equally; its mean, {_seeds(seeds)}: {means})."
        )
    else:
        by: dict[str, list[int]] = {}
        for s, name in leaders.items():
            by.setdefault(name, []).append(s)
        listed = "; ".join(f"{name} with {_seeds(s)}" for name, s in by.items())
        sentences.append(f"No controller leads on {label} with every tuning seed: {listed}.")
        leader = max(by, key=lambda n: len(by[n]))
    # pairwise against the leader, what holds on every seed
    for name in tables[seeds[0]]["controller"]:
        if name == leader:
            continue
        pairs = {
            s: paired_comparison(constrained[constrained["tuning_seed"] == s], primary, leader, name, seed)
            for s in seeds
        }
        ratios = ", ".join(f"{_number(p['ratio'])} [{_number(p['low'])}, {_number(p['high'])}]" for p in pairs.values())
        side = {s: "worse" if p["low"] > 1 else "better" if p["high"] < 1 else "tied" for s, p in pairs.items()}
        if set(side.values()) == {"worse"}:
            how = f"worse than {leader} with every tuning seed"
        elif set(side.values()) == {"better"}:
            how = f"better than {leader} on the runs both completed with every tuning seed"
        elif set(side.values()) == {"tied"}:
            how = f"not distinguishable from {leader} with any tuning seed (every interval contains 1)"
        else:
            by_side = {w: [s for s, v in side.items() if v == w] for w in ("worse", "tied", "better")}
            how = "it depends on the tuning seed: " + ", ".join(
                f"{'not distinguishable' if w == 'tied' else w} with {_seeds(listed)}"
                for w, listed in by_side.items()
                if listed
            )
        p_values = ", ".join(_number(p["wilcoxon_p"]) for p in pairs.values())
        sentences.append(
            f"{name}: {primary} {ratios} times {leader}'s (geometric mean over the test sets of the ratio of set "
            f"means [paired 95 % interval], per tuning seed; "
            f"Wilcoxon p {p_values}): {how}."
        )
    for entry in group_winners(rows, primary, seed):
        if entry["verdict"]:
            sentences.append(f"Winner on {entry['group']}: {entry['verdict']}, with every tuning seed.")
        else:
            per_seed = "; ".join(
                f"seed {s}: " + (w["winner"] or f"no winner ({', '.join([w['leader'], *w['tied']])} overlap)")
                for s, w in entry["per_seed"].items()
            )
            sentences.append(f"No winner on {entry['group']} across the tuning seeds ({per_seed}).")
    if limits:
        table = deployability(rows, limits, failure)
        stated = "; ".join(f"{c.label}" for c in limits)
        for name, group in table.groupby("controller", sort=False):
            ok = group[group["deployable"]]["tuning_seed"].tolist()
            if len(ok) == len(group):
                sentences.append(f"{name} is deployable under the limits ({stated}) with every tuning seed.")
            else:
                broken = [
                    f"{c.label}: up to {_number(group[c.label].max())}" for c in limits if group[c.label].max() > c.max
                ]
                if group["failed"].sum():
                    broken.insert(0, f"{int(group['failed'].sum())} test runs diverged or raised")
                where = f"with {_seeds(ok)} only" if ok else "with no tuning seed"
                sentences.append(f"{name} is deployable {where}; where it is not: {'; '.join(broken)}.")
    sets = per_set(constrained, primary, seed)  # every tuning seed's runs pooled
    sets["relative"] = sets["mean"] / sets.groupby("set")["mean"].transform("min")
    for name, group in sets.groupby("controller", sort=False):
        finite = group.dropna(subset=["relative"])
        if len(finite) and (finite["relative"] == 1.0).all():
            sentences.append(f"{name} has the lowest mean {primary} on every test set (tuning seeds pooled).")
        elif len(finite):
            best, worst = finite.loc[finite["relative"].idxmin()], finite.loc[finite["relative"].idxmax()]
            near = "the lowest" if best["relative"] == 1.0 else f"{_number(best['relative'])} times the lowest"
            sentences.append(
                f"{name} comes closest to the lowest mean {primary} of a test set on {best['set']} "
                f"({_number(best['mean'])}, {near}), and farthest on {worst['set']} ({_number(worst['mean'])}, "
                f"{_number(worst['relative'])} times the lowest)."
            )
        failed = group[group["failed"] > 0]
        if len(failed):
            where = ", ".join(f"{r['set']} ({int(r['failed'])} of {int(r['runs'])})" for _, r in failed.iterrows())
            sentences.append(f"{name} fails (diverges or raises) on: {where}.")
    free = rows[rows["choice"] == "unconstrained"]
    if len(free):
        changed = []
        for s in seeds:
            a = list(tables[s]["controller"])
            b = list(ranking(free[free["tuning_seed"] == s], primary, seed)["controller"])
            if a != b:
                changed.append(f"seed {s}: {' > '.join(b)} without them, {' > '.join(a)} with them")
        sentences.append(
            "Without the limits (the best trials of the same searches, limits ignored) the order is the same "
            "with every tuning seed."
            if not changed
            else "The limits change the order: " + "; ".join(changed) + "."
        )
    if transient and metric_columns(transient, rows.columns):
        order = list(ranking(constrained[constrained["tuning_seed"] == seeds[0]], transient, seed)["controller"])
        after = list(tables[seeds[0]]["controller"])
        sentences.append(
            f"Over the transient (the swing-in from the initial state, before any fault), tuning seed {seeds[0]}: "
            f"{' > '.join(order)}"
            + (
                " — the same order as after the fault."
                if order == after
                else f"; after the fault: {' > '.join(after)}."
            )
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
    """A sentence per controller and tuning seed whose tuned parameters sit at the edge of their
    ranges (``best``: controller -> tuning seed -> parameters)."""
    out = []
    for name, problem in problems.items():
        for tuning_seed, params in best[name].items():
            edge = at_bounds(problem.parameters, params)
            if edge:
                out.append(
                    f"{name} (tuning seed {tuning_seed}): tuned values at the edge of their ranges: {'; '.join(edge)}."
                )
    return out


def pareto_front(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Indices of the points not dominated in (``x``, ``y``), both minimised, sorted by ``x``."""
    order = np.lexsort((y, x))
    front, best_y = [], math.inf
    for i in order:
        if np.isfinite(x[i]) and np.isfinite(y[i]) and y[i] < best_y:
            front.append(i)
            best_y = y[i]
    return np.array(front, dtype=int)
