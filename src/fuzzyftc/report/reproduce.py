"""``fuzzyftc reproduce``: the three paper cases, the register's alternatives, the K, Q study, the report."""

from __future__ import annotations

import json
import platform
from pathlib import Path

from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

from ..metrics import to_json_ready
from ..outputs import atomic_folder, write_run
from ..scenarios import load_scenario
from ..simulation import simulate_batch
from ..studies import PAPER_CASES, gain_sweep
from .claims import evaluate_claims, ideal_command
from .register import REGISTER

ROBUST_VARIANTS = (
    ("sat, width 2", {"controller.robust_term": "sat", "controller.boundary_width": 2.0}),
    ("tanh, width 2", {"controller.robust_term": "tanh", "controller.boundary_width": 2.0}),
    ("tanh, width 0.5", {"controller.robust_term": "tanh", "controller.boundary_width": 0.5}),
    ("tanh, width 0.05", {"controller.robust_term": "tanh", "controller.boundary_width": 0.05}),
)


def _summary(result) -> dict:
    """The few numbers of a run that the report's comparison tables show."""
    m = result.metrics()
    outs = m["outputs"].values()
    ins = m["inputs"].values()
    return {
        "bounded": m["bounded"],
        "diverged_at": m["diverged_at"],
        "rmse": max(v["rmse"] for v in outs),
        "rmse_last_quarter": max(v["rmse_last_quarter"] for v in outs),
        "peak_after_fault": max((v.get("peak_after_fault", float("nan")) for v in outs), default=None),
        "recovery_time": max((v.get("recovery_time", float("nan")) for v in outs), default=None),
        "u_peak": max(v["u_peak"] for v in ins),
        "chattering": max(v["chattering"] for v in ins),
    }


def reproduce(out_dir, console: Console | None = None, sweep: bool = True) -> Path:
    """Run everything the report shows and write ``out_dir/report.html``; returns its path."""
    console = console or Console()
    target = Path(out_dir)
    with atomic_folder(target) as staging:  # all or nothing: an interrupt leaves the previous report
        _reproduce_into(staging, console, sweep)
    return target / "report.html"


def _reproduce_into(out: Path, console: Console, sweep: bool) -> Path:
    from ..plotting import plot_sensitivity
    from .html import render_report

    cases = {name: load_scenario(name) for name in PAPER_CASES}
    variants = [(case, label, load_scenario(case, ov)) for case in PAPER_CASES for label, ov in ROBUST_VARIANTS]
    alternatives = [(amb.id, alt, load_scenario(alt.case, alt.overrides)) for amb in REGISTER for alt in amb.runs]
    n_sweep = 0
    if sweep:
        from ..studies import DEFAULT_POLES, DEFAULT_Q_SCALES

        n_sweep = len(DEFAULT_POLES) * len(DEFAULT_Q_SCALES) * len(PAPER_CASES)

    columns = (TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn())
    with Progress(*columns, console=console, transient=False) as progress:
        task = progress.add_task("paper cases", total=len(cases))
        advance = lambda n: progress.advance(task, n)
        results = dict(zip(cases, simulate_batch(list(cases.values()), progress=advance)))
        progress.update(task, description="writing the paper cases")
        for name, result in results.items():
            write_run(result, out / name)
        task = progress.add_task(
            "robust-term variants and register alternatives", total=len(variants) + len(alternatives)
        )
        advance = lambda n: progress.advance(task, n)
        extra = simulate_batch(
            [v[2] for v in variants] + [a[2] for a in alternatives], keep="metrics", progress=advance
        )
        sweep_result = None
        if sweep:
            task = progress.add_task("K, Q sensitivity study (A2)", total=n_sweep)
            sweep_result = gain_sweep(progress=lambda n: progress.advance(task, n))

    variant_rows = [
        {"case": case, "robust_term": label, **_summary(r)}
        for (case, label, _), r in zip(variants, extra[: len(variants)])
    ]
    alternative_rows = [
        {"id": amb_id, "label": alt.label, "case": alt.case, **_summary(r)}
        for (amb_id, alt, _), r in zip(alternatives, extra[len(variants) :])
    ]
    claims = evaluate_claims(results)
    ideal = {}
    for name, result in results.items():
        u_ideal = ideal_command(result)
        if u_ideal is not None:
            ideal[name] = float(abs(u_ideal).max())
    sweep_dict = None
    if sweep_result is not None:
        sweep_dict = sweep_result.to_dict()
        plot_sensitivity(
            sweep_result.poles,
            sweep_result.q_scales,
            sweep_result.objective,
            out / "kq_sensitivity.png",
            "pole p (K = [p², 2p])",
            "Q = q I",
            "mean tracking RMSE over the three paper cases [rad]",
        )
    summary = {
        "cases": {name: r.metrics() for name, r in results.items()},
        "claims": claims,
        "ideal_torque": ideal,
        "robust_variants": variant_rows,
        "alternatives": alternative_rows,
        "sweep": sweep_dict,
        "environment": _environment(),
    }
    (out / "summary.json").write_text(json.dumps(to_json_ready(summary), indent=2) + "\n")
    path = out / "report.html"
    path.write_text(render_report(out, results, summary), encoding="utf-8")
    return path


def _environment() -> dict:
    import numba
    import numpy
    import scipy

    from .. import __version__

    return {
        "fuzzyftc": __version__,
        "python": platform.python_version(),
        "numpy": numpy.__version__,
        "scipy": scipy.__version__,
        "numba": numba.__version__,
        "machine": platform.machine(),
        "system": platform.system(),
    }
