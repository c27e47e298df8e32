"""A self-contained HTML page (images inlined) of the reproduction."""

from __future__ import annotations

import base64
import math
from html import escape
from pathlib import Path

from .claims import ABOUT
from .register import REGISTER

STYLE = """
body { font-family: system-ui, sans-serif; max-width: 1180px; margin: 2em auto; padding: 0 1em; color: #222; }
h1 { font-size: 1.6em; } h2 { margin-top: 2em; border-bottom: 1px solid #ccc; }
table { border-collapse: collapse; margin: 1em 0; font-size: 0.88em; }
th, td { border: 1px solid #ccc; padding: 4px 8px; text-align: left; vertical-align: top; }
th { background: #f2f2f2; } td.num { text-align: right; font-variant-numeric: tabular-nums; }
.holds { background: #e3f4e3; font-weight: bold; } .fails { background: #fbe3e3; font-weight: bold; }
img { max-width: 100%; border: 1px solid #ddd; } .small { font-size: 0.85em; color: #555; }
code { background: #f5f5f5; padding: 0 3px; }
"""


def _fmt(value, digits=4) -> str:
    if value is None:
        return "—"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        if math.isinf(value):
            return "never" if value > 0 else "-inf"
        if math.isnan(value):
            return "—"
        return f"{value:.{digits}g}"
    return escape(str(value))


def _img(path: Path, alt: str) -> str:
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return f'<img alt="{escape(alt)}" src="data:image/png;base64,{data}">'


def _table(headers, rows, numeric=()) -> str:
    head = "".join(f"<th>{escape(h)}</th>" for h in headers)
    body = []
    for row in rows:
        cells = []
        for h, v in zip(headers, row):
            if isinstance(v, tuple):  # (html, css class)
                cells.append(f'<td class="{v[1]}">{v[0]}</td>')
            else:
                cells.append(f'<td class="num">{_fmt(v)}</td>' if h in numeric else f"<td>{_fmt(v)}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    return f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>"


def _claims_table(claims) -> str:
    rows = []
    for c in claims:
        verdict = ("holds", "holds") if c["holds"] else ("does not hold", "fails")
        rows.append((c["case"], c["claim"], c["criterion"], c["measured"], c["detail"], verdict))
    return _table(
        ["case", "the paper claims", "criterion", "measured", "how measured", "verdict"], rows, numeric=("measured",)
    )


def _metrics_table(cases) -> str:
    rows: list[tuple] = []
    for name, m in cases.items():
        for out, v in m["outputs"].items():
            rows.append(
                (
                    name,
                    out,
                    v["rmse"],
                    v.get("rmse_before_fault"),
                    v.get("rmse_after_fault"),
                    v["rmse_last_quarter"],
                    v.get("peak_after_fault"),
                    v.get("recovery_time"),
                    v["iae"],
                )
            )
    t1 = _table(
        [
            "case",
            "output",
            "rmse",
            "rmse before T_f",
            "rmse after T_f",
            "rmse last quarter",
            "peak |e| after T_f",
            "recovery [s]",
            "iae",
        ],
        rows,
        numeric=(
            "rmse",
            "rmse before T_f",
            "rmse after T_f",
            "rmse last quarter",
            "peak |e| after T_f",
            "recovery [s]",
            "iae",
        ),
    )
    rows = []
    for name, m in cases.items():
        for inp, v in m["inputs"].items():
            rows.append(
                (
                    name,
                    inp,
                    v["u_peak"],
                    v.get("u_peak_after_fault"),
                    v["ua_peak"],
                    v["u_rms"],
                    v["chattering"],
                    v["eps_hat_final"],
                )
            )
        rows.append((name, "bounded", m["bounded"], None, None, None, None, None))
    t2 = _table(
        ["case", "input", "u peak", "u peak after T_f", "u^f peak", "u rms", "chattering [N·m/s]", "eps_hat(T)"],
        rows,
        numeric=("u peak", "u peak after T_f", "u^f peak", "u rms", "chattering [N·m/s]", "eps_hat(T)"),
    )
    return t1 + t2


def _comparison_table(rows, lead) -> str:
    headers = [
        *lead,
        "bounded",
        "rmse",
        "rmse last quarter",
        "peak |e| after T_f",
        "recovery [s]",
        "u peak",
        "chattering [N·m/s]",
    ]
    keys = ["bounded", "rmse", "rmse_last_quarter", "peak_after_fault", "recovery_time", "u_peak", "chattering"]
    body = [tuple(r[k] for k in lead) + tuple(r[k] for k in keys) for r in rows]
    return _table(headers, body, numeric=headers[len(lead) + 1 :])


def _register_table(alternatives) -> str:
    by_id: dict[str, list] = {}
    for a in alternatives:
        by_id.setdefault(a["id"], []).append(a)
    rows = []
    for amb in REGISTER:
        outcome = []
        for a in by_id.get(amb.id, []):
            if a["bounded"]:
                outcome.append(
                    f"<b>{escape(a['label'])}</b> ({escape(a['case'])}): rmse {_fmt(a['rmse'])}, "
                    f"peak after T_f {_fmt(a['peak_after_fault'])}, u peak {_fmt(a['u_peak'])}"
                )
            else:
                outcome.append(
                    f"<b>{escape(a['label'])}</b> ({escape(a['case'])}): diverged at {_fmt(a['diverged_at'])} s"
                )
        if amb.note:
            outcome.append(f"<span class=small>{escape(amb.note)}</span>")
        rows.append((amb.id, amb.seed, amb.reading, amb.alternative, ("<br>".join(outcome) or "—", "")))
    return _table(["id", "the paper", "our default", "alternatives (configuration)", "outcome"], rows)


def _discussion(summary) -> str:
    cases = summary["cases"]
    variants = summary["robust_variants"]
    chat = {n: max(v["chattering"] for v in m["inputs"].values()) for n, m in cases.items()}
    lines = []
    claims = summary["claims"]
    held = sum(c["holds"] for c in claims)
    lines.append(
        f"Of the {len(claims)} checks of the paper's claims, {held} hold and {len(claims) - held} do not, "
        "with the criteria fixed in the table above (about X: at most "
        f"{ABOUT:g}&nbsp;X; within X: at most X)."
    )
    parts = []
    for n in cases:
        alts = ", ".join(f"{escape(v['robust_term'])} {_fmt(v['chattering'], 3)}" for v in variants if v["case"] == n)
        parts.append(f"{escape(n)}: sign {chat[n]:.3g}, {alts} N·m/s")
    lines.append(
        "The faithful robust term <code>sign(s) eps_hat</code> of eq. (15) switches between "
        "&plusmn;eps_hat whenever s changes sign within a step of dt = 0.01 s, and eps_hat only grows (17): "
        "the commanded torque chatters. Chattering (total variation of u per second, worst input) — "
        + "; ".join(parts)
        + ". A boundary layer only helps once it is wide enough for the gain "
        "eps_hat / width to stay small against 1/dt: a width of 0.05 still chatters. The smooth laws "
        '(<code>controller.robust_term = "sat"</code> or <code>"tanh"</code>, width '
        "<code>controller.boundary_width</code>, default 2) are offered as options; the paper presets keep "
        "<code>sign</code>."
    )
    ideal = summary.get("ideal_torque") or {}
    if ideal:
        need = "; ".join(f"{escape(n)}: {v:.3g} N·m" for n, v in ideal.items())
        lines.append(
            "The torque claims cannot hold for a controller that tracks closely on eq. (38) with Table 4 values: "
            "tracking y_d = sin t exactly, with no disturbance, needs a commanded torque of up to "
            + need
            + " (inverse dynamics along the reference, through the faults of Tables 5-6; the drift 0.7 t alone "
            "asks for 14 N·m at t = 20 s). The paper's 3 N·m and 5 N·m are below these bounds."
        )
    lines.append(
        "eps_hat grows monotonically by eq. (17) (eta |s| is never negative) and nothing in the law lets it "
        "decrease, so with persistent disturbance and faults the switching amplitude keeps growing over the "
        "run; see eps_hat(T) in the metrics table."
    )
    lines.append(
        "Assumption-level caveat: the paper's stability proof (28)-(37) gives V' &le; -e<sup>T</sup>Qe only "
        "for the continuous-time law with a bounded disturbance; the Gaussian disturbance of A6 is unbounded, "
        "and the sign law at a finite step is not the continuous law. Where our measurements disagree with "
        "the paper's figures, we do not tune to agree: the register lists every reading we had to choose."
    )
    return "".join(f"<p>{line}</p>" for line in lines)


def _sweep_section(out: Path, sweep) -> str:
    if sweep is None:
        return "<p>The sweep was not rerun (<code>--no-sweep</code>); see docs/reproduction.md.</p>"
    best = sweep["best"]
    rows = []
    for p, row in zip(sweep["poles"], sweep["objective"]):
        rows.append((p, *row))
    table = _table(
        ["p \\ q", *[f"q = {q:g}" for q in sweep["q_scales"]]], rows, numeric=[f"q = {q:g}" for q in sweep["q_scales"]]
    )
    return (
        f"<p>{escape(sweep['method'])}. Chosen: pole p = {best['pole']:g}, so <code>K = {best['K']}</code>, "
        f"and <code>Q = {best['Q']:g} I</code>. Empty cells diverged.</p>"
        + _img(out / "kq_sensitivity.png", "K Q sensitivity map")
        + table
    )


def render_report(out: Path, results: dict, summary: dict) -> str:
    env = summary["environment"]
    figures = "".join(
        f"<h3>{escape(name)}</h3><p class=small>{escape(r.scenario.description)}</p>"
        + _img(out / name / "figure.png", f"{name} figure")
        for name, r in results.items()
    )
    sc = next(iter(results.values())).scenario
    ctrl = sc.controller
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>fuzzyftc: reproduction of the DAFFTTC paper</title>
<style>{STYLE}</style></head><body>
<h1>Reproduction: fuzzy fault-tolerant control of two inverted pendulums</h1>
<p>Bounemeur, Chemachema and Bouzina, "Fuzzy Fault-Tolerant Control Applied on Two Inverted Pendulums with
Nonaffine Nonlinear Actuator Failures": the three simulation cases of Section 4, rerun by fuzzyftc
{escape(env["fuzzyftc"])} with the paper presets (<code>paper-case1..3</code>): K = {ctrl.K}, Q = {ctrl.Q!r},
gamma = {ctrl.gamma:g}, eta = {ctrl.eta:g}, delta0 = {ctrl.delta0:g}, robust term \
<code>{escape(ctrl.robust_term)}</code>,
T = {sc.sim.T:g} s, dt = {sc.sim.dt:g} s, mode {escape(sc.sim.mode)}.</p>

<h2 id="claims">The paper's claims beside our measurements</h2>
{_claims_table(summary["claims"])}

<h2 id="discussion">Discussion</h2>
{_discussion(summary)}

<h2 id="metrics">Metrics</h2>
{_metrics_table(summary["cases"])}

<h2 id="figures">Figures (panels A-H as in the paper's Figs. 3-5)</h2>
{figures}

<h2 id="robust">Robust term: sign (faithful) against sat and tanh</h2>
{_comparison_table(summary["robust_variants"], ["case", "robust_term"])}

<h2 id="gains">Choosing K and Q (A2)</h2>
{_sweep_section(out, summary["sweep"])}

<h2 id="studies">Tuned: the claims and the baselines</h2>
<p>These runs use untuned gains the paper never gave. Whether any DAFFTTC gains meet the claims above
(<code>fuzzyftc study studies/claims.toml --out DIR</code>), and how DAFFTTC ranks against tuned baselines on faults
none was tuned on (<code>fuzzyftc study studies/default.toml --out DIR</code>): the measured results are in
<code>docs/study.md</code> (the documentation's "Comparative studies" page).</p>

<h2 id="register">Ambiguity register</h2>
{_register_table(summary["alternatives"])}

<h2 id="environment">Environment</h2>
<p class=small>{escape(", ".join(f"{k} {v}" for k, v in env.items()))}. Rerun: \
<code>fuzzyftc reproduce --out DIR</code>;
each case folder holds its resolved <code>scenario.toml</code>, which reruns to the identical result.</p>
</body></html>
"""
