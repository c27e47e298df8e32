"""The paper's claims, attainable or not: tune DAFFTTC on the three paper cases to meet as many of
the 16 checks of ``fuzzyftc reproduce`` (:data:`fuzzyftc.report.claims.CLAIMS`) as possible.

A claims file is TOML with one ``[claims]`` table::

    [claims]
    name = "claims"
    trials = 1500                    # candidates; each runs the three paper cases
    sampler = "tpe"
    batch = 16
    seed = 1
    set = {}                         # overrides shared by the three cases
    quick = { trials = 16 }
    [[claims.parameters]]
    key = "controller.gamma"
    low = 0.05
    high = 50.0
    log = true

Each candidate runs ``paper-case1``, ``-2`` and ``-3`` with its values; on the worker, every check
of that case is evaluated on the full trajectory (:func:`measure_claims`). The objective, minimised,
is the number of checks that fail plus ``r / (1 + r)`` with ``r`` the mean tracking RMSE over the
cases: among candidates that meet as many checks, the one that tracks best. Every trial records
which checks it met, so the report can say which checks some gains met and which none did; for the
torque checks it gives the inverse-dynamics bound (:func:`fuzzyftc.report.claims.ideal_command`):
the torque that exact tracking of the reference needs whatever the controller.
"""

from __future__ import annotations

import copy
import json
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydantic import Field, model_validator

from ..report.claims import CLAIMS
from ..scenarios.loader import ScenarioError, apply_overrides, load_scenario, validate_scenario
from ..studies import PAPER_CASES
from ..tuning.problem import TuningProblem
from ..tuning.spec import Objective, Parameter, Table, TuneOptions, TuningError, read_toml_file, validate

CHECKS = [f"check{j + 1:02d}" for j in range(len(CLAIMS))]


def measure_claims(result) -> dict:
    """Per check of this run's paper case: ``checkNN`` (met or not) and ``checkNN_value`` (what was
    measured); a check that cannot be evaluated (a diverged run's NaNs) is not met."""
    out: dict[str, bool | float] = {}
    for name, claim in zip(CHECKS, CLAIMS):
        if claim.case != result.scenario.name:
            continue
        try:
            with np.errstate(all="ignore"):
                value, holds, _ = claim.evaluate(result)
            out[name], out[f"{name}_value"] = bool(holds), float(value)
        except (ArithmeticError, ValueError, TypeError):
            out[name], out[f"{name}_value"] = False, math.nan
    return out


def score_claims(rows) -> tuple[list[float], dict]:
    """``failed checks + r / (1 + r)`` (``r`` the mean worst-output RMSE; ``inf`` if a run did not
    complete counts as 1), and per check whether it was met."""
    from .stats import per_run

    met = {name: bool(rows[name].fillna(False).astype(bool).any()) if name in rows else False for name in CHECKS}
    rmse = per_run(rows, "rmse")
    r = float(rmse.mean()) if rmse.notna().all() else math.inf
    tracking = r / (1.0 + r) if math.isfinite(r) else 1.0
    failed = len(CHECKS) - sum(met.values())
    attrs: dict[str, bool | float] = {name: met[name] for name in CHECKS}
    attrs.update({f"{name}_value": float(first_value(rows, f"{name}_value")) for name in CHECKS})
    attrs.update(
        {
            "checks_met": len(CHECKS) - failed,
            "rmse": r,
            "runs": int(len(rows)),
            "failed_runs": int((rows["outcome"] != "completed").sum()),
        }
    )
    return [failed + tracking], attrs


def first_value(rows, column) -> float:
    """The first non-null value of ``column`` in ``rows`` (the one run whose case has that check), or NaN."""
    if column not in rows:
        return math.nan
    values = rows[column].dropna()
    return float(values.iloc[0]) if len(values) else math.nan


class QuickClaims(Table):
    trials: int = Field(ge=1, description="trials of a quick run")


class ClaimsSection(Table):
    """The ``[claims]`` table."""

    name: str = Field("claims", min_length=1, description="the study's name")
    description: str = Field("", description="one line about it")
    set: dict = Field(default_factory=dict, description="overrides shared by the three paper cases")
    trials: int = Field(ge=1, le=1_000_000, description="candidates to evaluate")
    sampler: str = Field("tpe", description="tpe, cmaes, pso or random")
    batch: int = Field(16, ge=1, le=1024, description="candidates per batch")
    population: int | None = Field(None, ge=2, description="population of cmaes and pso")
    seed: int = Field(0, ge=0, le=2**32 - 1, description="seed of the sampler")
    chunk: int = Field(8, ge=1, description="runs per Dask task")
    parameters: list[Parameter] = Field(min_length=1, description="the DAFFTTC parameters to tune")
    quick: QuickClaims | None = Field(None, description="what --quick changes")

    @model_validator(mode="after")
    def _sampler(self):
        if self.sampler not in ("tpe", "cmaes", "pso", "random"):
            raise ValueError(f"sampler = {self.sampler!r}: allowed: tpe, cmaes, pso, random (one objective)")
        keys = [p.key for p in self.parameters]
        if len(set(keys)) != len(keys):
            raise ValueError(f"claims.parameters: a key is given twice in {keys}")
        return self


class ClaimsFile(Table):
    claims: ClaimsSection


def read_claims_file(path, quick: bool = False) -> ClaimsSection:
    spec = validate(ClaimsFile, read_toml_file(path, "claims"), str(path)).claims
    if quick and spec.quick is not None:
        spec = spec.model_copy(update={"trials": spec.quick.trials})
    return spec


@dataclass
class ClaimsPlan:
    """The claims study: one tuning problem over the three paper cases."""

    spec: ClaimsSection
    problem: TuningProblem

    @property
    def trials(self) -> int:
        return self.spec.trials

    @property
    def chunk(self) -> int:
        return self.spec.chunk

    def describe(self) -> str:
        return (
            f"claims study {self.spec.name}: DAFFTTC, {len(self.problem.parameters)} parameters, {self.trials} "
            f"trials x 3 paper cases, against the {len(CHECKS)} checks of fuzzyftc reproduce"
        )

    def execute(self, storage: str, evaluator, *, resume: bool = False, on_controller=None, on_batch=None):
        from ..tuning.tuner import run_tuning

        if on_controller:
            on_controller("daffttc")
        return run_tuning(self.problem, storage, evaluator, self.trials, resume=resume, on_batch=on_batch)

    def write(self, study, out: Path, wall_seconds: float) -> dict:
        return write_claims(self, study, out, wall_seconds)

    def closing(self, summary: dict) -> list[str]:
        return [
            f"best gains meet {summary['best_met']} of {len(CHECKS)} checks "
            f"({', '.join(summary['best_checks'])}); met by some trial: {len(summary['met_by_any'])}; "
            f"met by none: {', '.join(summary['met_by_none']) or 'none'}"
        ]


def plan_claims(spec: ClaimsSection, folder: Path, label: str) -> ClaimsPlan:
    """The tuning problem of a claims file: the three paper cases, DAFFTTC, the given parameters."""
    runs = []
    for case in PAPER_CASES:
        try:
            raw = json.loads(load_scenario(case).model_dump_json())
            raw = apply_overrides(raw, {"controller.kind": "daffttc", **copy.deepcopy(spec.set)}, f"{label}: set")
        except ScenarioError as exc:
            raise TuningError(str(exc)) from None
        raw["name"] = case  # the checks are chosen by the case's name
        runs.append(raw)
    options = TuneOptions(
        sampler=spec.sampler,
        batch=spec.batch,
        population=spec.population,
        seed=spec.seed,
        chunk=spec.chunk,
        objectives=[Objective(name="failed checks + r/(1+r)", metric="rmse")],
    )
    problem = TuningProblem(
        name=spec.name,
        base=runs[2],
        runs=runs,
        parameters=list(spec.parameters),
        options=options,
        measure=measure_claims,
        score=score_claims,
        identity_extra={"score": "failed checks + r/(1+r)"},
    )
    problem.check()
    return ClaimsPlan(spec, problem)


def write_claims(plan: ClaimsPlan, study, out: Path, wall_seconds: float) -> dict:
    """``best/<case>.toml``, ``trials.csv``, ``summary.json`` and ``report.html`` of a claims study."""
    from html import escape

    from ..campaigns.storage import write_atomic
    from ..metrics import to_json_ready
    from ..report.claims import evaluate_claims, ideal_command
    from ..report.html import STYLE, _claims_table, _fmt, _table
    from ..scenarios import dump_scenario
    from ..simulation import simulate_batch
    from ..tuning.files import trials_frame
    from ..tuning.tuner import completed_trials, select_trial, trial_scores

    best = select_trial(study)
    trials = completed_trials(study)
    (out / "best").mkdir(parents=True, exist_ok=True)
    scenarios = {}
    for raw in plan.problem.runs:
        scenario = validate_scenario(apply_overrides(copy.deepcopy(raw), dict(best.params), raw["name"]), raw["name"])
        scenarios[raw["name"]] = scenario
        write_atomic(
            out / "best" / f"{raw['name']}.toml",
            (
                f"# fuzzyftc study {plan.spec.name}: the gains that met the most checks\n" + dump_scenario(scenario)
            ).encode(),
        )
    results = dict(zip(scenarios, simulate_batch(list(scenarios.values()), keep="full")))
    claims = evaluate_claims(results)
    counts = {name: sum(bool(trial_scores(t).get(name)) for t in trials) for name in CHECKS}
    met_by_any = [n for n in CHECKS if counts[n]]
    bound = {}
    for name, result in results.items():
        ideal = ideal_command(result)
        if ideal is not None:
            bound[name] = float(np.abs(ideal).max())
    checks_table = []
    for name, claim, row in zip(CHECKS, CLAIMS, claims):
        checks_table.append(
            {
                "check": name,
                "case": claim.case,
                "claim": claim.text,
                "criterion": claim.criterion,
                "best_measured": row["measured"],
                "best_holds": row["holds"],
                "trials_meeting": counts[name],
                "detail": row["detail"],
            }
        )
    jointly = max((int(trial_scores(t).get("checks_met", 0)) for t in trials), default=0)
    summary = {
        "study": plan.spec.name,
        "trials": len(trials),
        "seed": plan.spec.seed,
        "sampler": plan.spec.sampler,
        "best_trial": best.number,
        "best_value": best.values[0],
        "best_params": best.params,
        "best_met": int(sum(r["holds"] for r in claims)),
        "most_met_by_a_trial": jointly,
        "best_checks": [c["check"] for c in checks_table if c["best_holds"]],
        "met_by_any": met_by_any,
        "met_by_none": [n for n in CHECKS if not counts[n]],
        "checks": checks_table,
        "inverse_dynamics_peak": bound,
        "simulated_runs": 3 * len(trials),
        "seconds": {"total": wall_seconds},
    }
    write_atomic(out / "trials.csv", trials_frame(study).to_csv(index=False, float_format="%.8g").encode())
    write_atomic(out / "summary.json", (json.dumps(to_json_ready(summary), indent=2) + "\n").encode())
    rows = [
        (
            c["check"],
            c["case"],
            c["claim"],
            c["criterion"],
            c["best_measured"],
            ("holds", "holds") if c["best_holds"] else ("does not hold", "fails"),
            f"{c['trials_meeting']} of {len(trials)}",
        )
        for c in checks_table
    ]
    table = _table(
        ["check", "case", "the paper claims", "criterion", "best gains: measured", "best gains", "trials meeting it"],
        rows,
        numeric=("best gains: measured",),
    )
    params = _table(["parameter", "best value"], [(k, _fmt(v)) for k, v in best.params.items()])
    none = ", ".join(summary["met_by_none"]) or "none"
    html = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>fuzzyftc claims study</title><style>{STYLE}</style></head><body>
<h1>The paper's claims, attainable or not</h1>
<p>{len(trials)} DAFFTTC gain sets (sampler {escape(plan.spec.sampler)}, seed {plan.spec.seed}), each run on the three
paper cases and scored by the number of the {len(CHECKS)} checks of <code>fuzzyftc reproduce</code> it fails \
(ties broken
by tracking RMSE). The best gains meet <b>{summary["best_met"]} of {len(CHECKS)}</b>; {len(met_by_any)} checks were met
by at least one trial; met by none: {escape(none)}. Exact tracking of the reference needs a torque of up to
{escape(", ".join(f"{k}: {v:.3g} N·m" for k, v in bound.items()))} (inverse dynamics through the faults, no
disturbance), whatever the controller.</p>
<h2>The checks</h2>{table}
<h2>Best gains (trial {best.number})</h2>{params}
<h2>The best gains, checked as <code>fuzzyftc reproduce</code> checks them</h2>{_claims_table(claims)}
<p>Wall time: {wall_seconds:.0f} s.</p>
</body></html>
"""
    write_atomic(out / "report.html", html.encode("utf-8"))
    return summary
