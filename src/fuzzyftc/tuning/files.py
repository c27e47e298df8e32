"""From a tuning file to a :class:`TuningProblem`, and what a tuning run writes.

``DIR/tuning.db``
    the Optuna study (SQLite; ``--storage URL`` puts it in any database Optuna supports);
``DIR/best.toml``
    the base scenario (with ``tune.set``) and the chosen candidate's values, fully resolved:
    ``fuzzyftc run DIR/best.toml`` runs it;
``DIR/trials.csv``
    one row per trial: number, state, objectives, parameters, monitors, runs and failed runs;
``DIR/pareto.csv``
    with two or more objectives, the trials of the Pareto front.

Each file is written whole or not at all (:func:`fuzzyftc.campaigns.storage.write_atomic`).
"""

from __future__ import annotations

import copy
from collections.abc import Sequence
from pathlib import Path

from ..campaigns.storage import write_atomic
from ..scenarios import ScenarioError, dump_scenario
from ..scenarios.loader import apply_overrides, parse_toml, read_source
from .problem import TuningProblem
from .spec import ScenarioSet, TuneSection, TuningError, read_tune_file


def read_base(source: str, folder: Path, label: str) -> tuple[str, dict]:
    """``(label, raw)`` of a preset or a scenario file (a path relative to ``folder`` first)."""
    candidate = folder / source
    if not Path(source).is_absolute() and candidate.is_file():
        source = str(candidate)
    try:
        name, text = read_source(source)
        return name, parse_toml(text, name)
    except ScenarioError as exc:
        raise TuningError(f"{label}: base = {source!r}: {exc}") from None


def expand_sets(base: dict, sets: Sequence[ScenarioSet], label: str) -> list[dict]:
    """The runs of ``sets``: each set's overrides on ``base``, once per seed, named ``set-seed-N``."""
    if not sets:
        raw = copy.deepcopy(base)
        raw.setdefault("name", "base")
        return [raw]
    runs = []
    for entry in sets:
        shared = apply_overrides(copy.deepcopy(base), copy.deepcopy(entry.set), f"{label}: scenarios {entry.name}")
        for seed in entry.seeds or [shared.get("seed", 0)]:
            raw = copy.deepcopy(shared)
            raw["seed"] = seed
            raw["name"] = f"{entry.name}-seed-{seed}"
            runs.append(raw)
    return runs


def problem_from_spec(spec: TuneSection, folder: Path, label: str, modules: tuple[str, ...] = ()) -> TuningProblem:
    base_label, base = read_base(spec.base, folder, label)
    try:
        shared = apply_overrides(copy.deepcopy(base), copy.deepcopy(spec.set), f"{label}: tune.set")
    except ScenarioError as exc:
        raise TuningError(str(exc)) from None
    problem = TuningProblem(
        name=spec.name,
        base=shared,
        runs=expand_sets(shared, spec.scenarios, label),
        parameters=list(spec.parameters),
        options=_options_only(spec),
        modules=tuple(modules),
    )
    problem.check()
    return problem


def _options_only(spec: TuneSection):
    """The search options of a tuning file without its name, base and trial count (they are not
    part of what a trial's value depends on, so a resumed run may change ``trials``)."""
    from .spec import TuneOptions

    return TuneOptions.model_validate({k: getattr(spec, k) for k in TuneOptions.model_fields})


def load_problem(path: str | Path, modules: tuple[str, ...] = ()) -> tuple[TuningProblem, TuneSection]:
    """Read a tuning file and check its parameters and metrics against its runs."""
    spec, folder = read_tune_file(path)
    return problem_from_spec(spec, folder, str(path), modules), spec


def trials_frame(study):
    """One row per trial: ``number``, ``state``, the objectives by label (as scored; ``told`` the
    values a penalised sampler saw, where they differ), ``params_<key>``, the recorded attributes
    (monitors, constraints' values by label, ``runs``, ``failed_runs``) and, with constraints,
    ``feasible``."""
    import pandas as pd

    from .problem import VIOLATIONS, feasible
    from .tuner import objective_values, trial_scores

    labels = study.user_attrs.get("objectives") or [f"value{j}" for j in range(len(study.directions))]
    rows = []
    for t in study.get_trials(deepcopy=False):
        row: dict = {"number": t.number, "state": t.state.name}
        scored = objective_values(study, t) if t.values else [None] * len(labels)
        for label, value in zip(labels, scored):
            row[label] = value
        if t.values and list(t.values) != scored:
            row["told"] = list(t.values)
        row.update({f"params_{k}": v for k, v in t.params.items()})
        scores = trial_scores(t)
        row.update({k: v for k, v in scores.items() if k not in row and k != VIOLATIONS})
        if scores.get(VIOLATIONS):
            row["feasible"] = feasible(scores)
        rows.append(row)
    return pd.DataFrame(rows)


def write_outputs(problem: TuningProblem, study, out: Path) -> Path:
    """Write ``best.toml``, ``trials.csv`` and (several objectives) ``pareto.csv`` into ``out``;
    returns the path of ``best.toml``."""
    from .tuner import objective_values, pareto_trials, select_trial

    chosen = select_trial(study)
    scenario = problem.candidate_scenario(chosen.params, name=f"{problem.name}-best")
    values = objective_values(study, chosen)
    header = (
        f"# fuzzyftc tune: trial {chosen.number} of study {problem.name!r}; "
        + ", ".join(f"{label} = {value:.6g}" for label, value in zip(problem.objective_labels, values))
        + "\n"
    )
    write_atomic(out / "best.toml", (header + dump_scenario(scenario)).encode())
    frame = trials_frame(study)
    write_atomic(out / "trials.csv", frame.to_csv(index=False, float_format="%.10g").encode())
    if len(study.directions) > 1:
        front = {t.number for t in pareto_trials(study)}
        write_atomic(
            out / "pareto.csv", frame[frame["number"].isin(front)].to_csv(index=False, float_format="%.10g").encode()
        )
    return out / "best.toml"
