"""``DIR/report.html``: what a campaign found, queried from its Parquet parts with DuckDB.

Sections: the campaign and its outcome (runs completed, diverged, raised); the rates of
divergence, of errors and of never recovering against each axis, per controller; every metric
against each axis as the median with 25-75 % and 10-90 % bands, per controller, over the runs
that completed (a random axis is cut into deciles); heat maps over two grid axes of the headline
metric's median and of the divergence rate; the runs that raised, those that diverged and the
five worst completed runs of each controller, each with the command that reproduces it.

"Per controller" groups by the axis named ``controller.kind`` or ``controller`` when the campaign
has one; otherwise every run is one group. Quantiles skip non-finite values (a recovery time of
``inf``: never recovered), which the rate table counts instead.
"""

from __future__ import annotations

import shlex
from collections.abc import Callable
from html import escape
from pathlib import Path

from ..controllers import DEFAULT_KIND
from ..metrics import YES_OR_NO
from ..report.html import STYLE, _fmt, _img, _table
from .plan import CampaignPlan, plan_from_manifest
from .spec import CampaignError
from .storage import RUN_COLUMNS, STATUS_COLUMNS, ResultStore, read_manifest, write_atomic

REPORT_LOCK = ".fuzzyftc-report-lock"  # two reports of one folder at once: the second is refused

QUANTILES = (0.1, 0.25, 0.5, 0.75, 0.9)
BINS = 10  # a random axis is cut into this many quantile bins
WORST = 15
WORST_PER_GROUP = 5
MAX_HEAT_MAP_PAIRS = 3


def _q(name: str) -> str:
    """A quoted SQL identifier (axis keys and metrics have dots)."""
    return '"' + name.replace('"', '""') + '"'


class _Campaign:
    """The queries over one results folder."""

    def __init__(self, out: Path, con):
        self.out = out
        self.manifest = read_manifest(out)
        self.plan: CampaignPlan = plan_from_manifest(self.manifest)
        self.con = con
        verified, self.rejected = ResultStore(out).verify(self.plan)  # only the parts that verify are read
        parts = sorted(verified.items())
        if not parts:
            raise CampaignError(f"{out}: no results yet (no part that verifies); run the campaign first")
        con.read_parquet([str(p) for _, p in parts], union_by_name=True).create_view("runs")
        types = dict(con.execute("SELECT column_name, column_type FROM (DESCRIBE runs)").fetchall())
        leading = {*RUN_COLUMNS, *self.plan.axis_keys, *STATUS_COLUMNS}
        yes_or_no = {c for c in types if c.rsplit(".", 1)[-1] in YES_OR_NO}
        self.metrics = [c for c, t in types.items() if c not in leading | yes_or_no and t == "DOUBLE"]
        self.recovered = [c for c in types if c in yes_or_no and c not in leading]
        spec = self.plan.spec
        keys = self.plan.axis_keys
        self.group = next((k for k in keys if k in ("controller.kind", "controller")), None)
        shared_controller = self.plan._shared.get("controller", {})
        self.single_group = (
            shared_controller.get("kind", DEFAULT_KIND) if isinstance(shared_controller, dict) else DEFAULT_KIND
        )
        first_output = self.metrics[0].split(".")[0] if self.metrics else "y1"
        default = f"{first_output}.rmse_after_fault"
        self.headline = spec.metric or (default if default in self.metrics else f"{first_output}.rmse")
        if self.headline not in self.metrics:
            raise CampaignError(
                f"campaign.metric = {self.headline!r}: not a metric of these results; "
                f"they have: {', '.join(self.metrics)}"
            )
        if self.headline in self.metrics:  # the headline metric's panel first
            self.metrics.remove(self.headline)
            self.metrics.insert(0, self.headline)

    def group_sql(self) -> str:
        if self.group is None:
            return "'" + self.single_group.replace("'", "''") + "'"
        return f"CAST({_q(self.group)} AS VARCHAR)"

    def axes(self):
        """``(key, kind, order)`` of every axis but the group: kind ``numeric``, ``category`` or
        ``binned``; ``order`` the categories in file order."""
        out = []
        kinds = self.plan.axis_kinds()
        for axis, columns in zip(self.plan.spec.grid, self.plan.grid_columns):
            if axis.key == self.group:
                continue
            numeric = kinds[axis.key] in ("int", "float")
            out.append(
                (
                    axis.key,
                    "numeric" if numeric else "category",
                    None if numeric else [str(v) for v in dict.fromkeys(columns)],
                    axis.scale == "log",
                )
            )
        for axis in self.plan.spec.random:
            if axis.key == self.group:
                continue
            if axis.distribution == "choice":
                numeric = kinds[axis.key] in ("int", "float")
                out.append(
                    (
                        axis.key,
                        "numeric" if numeric else "category",
                        None if numeric else [str(v) for v in dict.fromkeys(axis.values)],
                        False,
                    )
                )
            else:
                out.append((axis.key, "binned", None, axis.distribution == "loguniform"))
        return out

    def source(self, key: str, kind: str) -> str:
        """A subquery with ``x`` (the axis, or its bin's mean) and ``g`` (the group) on every run."""
        group = self.group_sql()
        if kind == "binned":
            return (
                f"(SELECT avg({_q(key)}) OVER (PARTITION BY bin) AS x, {group} AS g, * FROM "
                f"(SELECT ntile({BINS}) OVER (ORDER BY {_q(key)}) AS bin, * FROM runs))"
            )
        x = f"CAST({_q(key)} AS VARCHAR)" if kind == "category" else _q(key)
        return f"(SELECT {x} AS x, {group} AS g, * FROM runs)"

    def outcome(self) -> dict:
        row = self.con.execute(
            "SELECT count(*), count(*) FILTER (WHERE bounded), count(*) FILTER (WHERE diverged_at IS NOT NULL), "
            "count(*) FILTER (WHERE error IS NOT NULL) FROM runs"
        ).fetchone()
        return dict(zip(("runs", "completed", "diverged", "raised"), row))

    def rates(self, key: str | None, kind: str | None):
        never = "".join(
            f", avg(CASE WHEN NOT {_q(c)} THEN 1.0 ELSE 0.0 END) FILTER (WHERE bounded) "
            f"AS {_q('never ' + c.removesuffix('.recovered'))}"
            for c in self.recovered
        )
        source = self.source(key, kind) if key and kind else f"(SELECT NULL AS x, {self.group_sql()} AS g, * FROM runs)"
        return self.con.execute(
            f"SELECT x, g, count(*) AS runs, avg(CASE WHEN diverged_at IS NOT NULL THEN 1.0 ELSE 0.0 END) AS diverged, "
            f"avg(CASE WHEN error IS NOT NULL THEN 1.0 ELSE 0.0 END) AS raised{never} "
            f"FROM {source} GROUP BY x, g ORDER BY g, x"
        ).df()

    def bands(self, key: str, kind: str):
        import pandas as pd

        quantiles = "[" + ", ".join(map(str, QUANTILES)) + "]"
        select = ", ".join(
            f"quantile_cont({_q(m)}, {quantiles}) FILTER (WHERE isfinite({_q(m)})) AS {_q(m)}" for m in self.metrics
        )
        frame = self.con.execute(
            f'SELECT x, g AS "group", {select} FROM {self.source(key, kind)} WHERE bounded GROUP BY x, g ORDER BY g, x'
        ).df()
        columns = {}
        for m in self.metrics:
            values = frame.pop(m)
            for j, q in enumerate(QUANTILES):
                columns[f"{m}|q{round(q * 100)}"] = [
                    float(v[j]) if hasattr(v, "__len__") and len(v) else float("nan") for v in values
                ]
        return pd.concat([frame, pd.DataFrame(columns, index=frame.index)], axis=1)

    def heat(self, row_key: str, col_key: str, group_value):
        """Median of the headline metric (completed runs) and the divergence rate on a grid of two
        axes, for one group (``None``: the group axis is one of the two)."""
        where = "" if group_value is None else f"WHERE g = '{str(group_value).replace(chr(39), chr(39) * 2)}'"
        h = _q(self.headline)
        return self.con.execute(
            f"SELECT CAST({_q(row_key)} AS VARCHAR) AS r, CAST({_q(col_key)} AS VARCHAR) AS c, "
            f"median({h}) FILTER (WHERE bounded AND isfinite({h})) AS m, "
            f"avg(CASE WHEN diverged_at IS NOT NULL THEN 1.0 ELSE 0.0 END) AS d "
            f"FROM (SELECT {self.group_sql()} AS g, * FROM runs) {where} GROUP BY r, c"
        ).df()

    def recovery(self, key: str, kind: str):
        """Per axis value ``x`` and group ``g``: the share of completed runs whose output came back
        into its band (``share|<output>``, of the runs where recovery is defined) and the median
        recovery time of those that did (``median|<output>``)."""
        select = "".join(
            f", avg(CASE WHEN {_q(c)} THEN 1.0 ELSE 0.0 END) FILTER (WHERE bounded AND {_q(c)} IS NOT NULL) "
            f"AS {_q('share|' + c.removesuffix('.recovered'))}, "
            f"median({_q(c.removesuffix('.recovered') + '.recovery_time')}) FILTER (WHERE bounded AND {_q(c)}) "
            f"AS {_q('median|' + c.removesuffix('.recovered'))}"
            for c in self.recovered
        )
        return self.con.execute(f"SELECT x, g{select} FROM {self.source(key, kind)} GROUP BY x, g ORDER BY g, x").df()

    def worst(self, condition: str, order: str, per_group: int | None = None):
        """The first runs by ``order`` that meet ``condition`` (``per_group``: that many per
        controller), and how many meet it."""
        keys = ", ".join(_q(k) for k in self.plan.axis_keys)
        columns = f"run, {keys + ', ' if keys else ''}diverged_at, error, {_q(self.headline)}"
        source = f"(SELECT {self.group_sql()} AS g, * FROM runs) WHERE {condition}"
        if per_group:
            query = (
                f"SELECT {columns} FROM {source} QUALIFY row_number() OVER (PARTITION BY g ORDER BY {order}) "
                f"<= {per_group} ORDER BY g, {order}"
            )
        else:
            query = f"SELECT {columns} FROM {source} ORDER BY {order} LIMIT {WORST}"
        total = self.con.execute(f"SELECT count(*) FROM {source}").fetchone()[0]
        return self.con.execute(query).df(), total


def _command(out: Path, run: int) -> str:
    """The shell command that reruns run ``run``, as HTML (the folder's name is the user's)."""
    return escape(f"fuzzyftc campaign scenario {shlex.quote(str(out))} {run} > run.toml && fuzzyftc run run.toml")


def _percent(value) -> str:
    return "—" if value is None or value != value else f"{100 * value:.1f} %"


def _axes_table(plan: CampaignPlan) -> str:
    rows = []
    for j, axis in enumerate(plan.spec.grid):
        values = plan.grid_columns[j]
        shown = ", ".join(map(str, values[:12])) + (f", ... ({len(values)} values)" if len(values) > 12 else "")
        rows.append(("grid", escape(axis.key), escape(shown)))
    for draw in plan.spec.random:
        params = {k: v for k, v in draw.model_dump().items() if k not in ("key", "distribution") and v is not None}
        rows.append(
            (
                "random",
                escape(draw.key),
                escape(f"{draw.distribution}(" + ", ".join(f"{k}={v}" for k, v in params.items()) + ")"),
            )
        )
    return (
        _table(["axis", "key", "values"], [tuple((r, "") for r in row) for row in rows])
        if rows
        else "<p>No axes: every run is the base scenario with its own seed.</p>"
    )


def _rates_table(frame, key: str | None, campaign: _Campaign) -> str:
    never = [c for c in frame.columns if c.startswith("never ")]
    headers = (
        ([key] if key else [])
        + ["controller", "runs", "diverged", "raised"]
        + [f"never recovered ({c.removeprefix('never ')})" for c in never]
    )
    rows = []
    for record in frame.to_dict("records"):
        x = record["x"]
        cells = [(_fmt(x) if not isinstance(x, str) else escape(x), "")] if key else []
        cells += [
            (escape(str(record["g"])), ""),
            (str(record["runs"]), "num"),
            (_percent(record["diverged"]), "num"),
            (_percent(record["raised"]), "num"),
        ]
        cells += [(_percent(record[c]), "num") for c in never]
        rows.append(tuple(cells))
    return _table(headers, rows)


def _worst_table(out: Path, campaign: _Campaign, frame) -> str:
    keys = campaign.plan.axis_keys
    headers = ["run", *keys, "diverged at [s]", campaign.headline, "error", "reproduce"]
    rows = []
    for record in frame.to_dict("records"):
        error = record["error"]
        rows.append(
            tuple(
                [(str(record["run"]), "num")]
                + [(_fmt(record[k]) if not isinstance(record[k], str) else escape(record[k]), "") for k in keys]
                + [
                    (_fmt(record["diverged_at"]), "num"),
                    (_fmt(record[campaign.headline]), "num"),
                    (escape(error) if isinstance(error, str) else "", "small"),
                    (f"<code>{_command(out, int(record['run']))}</code>", ""),
                ]
            )
        )
    return _table(headers, rows)


def _ordered(frame, key_order):
    """Rows in the file's order of a categorical axis (``x``), group by group."""
    if key_order is None:
        return frame
    frame = frame.copy()
    frame["_order"] = [key_order.index(v) if v in key_order else len(key_order) for v in frame["x"]]
    return frame.sort_values(["group" if "group" in frame else "g", "_order"]).drop(columns="_order")


def write_report(out: str | Path, warn: Callable[[str], None] | None = None) -> Path:
    """Write ``DIR/report.html`` (and its figures in ``DIR/figures/``) from the parts of a campaign's
    results that verify; ``warn`` is called with a line for each entry of ``results/`` that does
    not (it is left out, and the report says so). Everything user-controlled in the HTML (names,
    keys, values, the folder's path) is escaped."""
    from ..outputs import folder_lock

    out = Path(out)
    if out.is_symlink():
        raise CampaignError(f"{out}: is a symbolic link; give the campaign's folder itself")
    read_manifest(out)  # a campaign's folder, before anything is written into it
    with folder_lock(out, "writes the report of", REPORT_LOCK):
        return _write_report(out, warn)


def _write_report(out: Path, warn: Callable[[str], None] | None) -> Path:
    import duckdb

    from ..outputs import atomic_folder
    from .figures import plot_bands, plot_heat_maps

    with duckdb.connect() as con, atomic_folder(out / "figures", "the report's figures in") as figures:
        campaign = _Campaign(out, con)
        for name, reason in campaign.rejected.items():
            if warn:
                warn(f"{out}/results/{name}: left out of the report: {reason}")
        plan, manifest = campaign.plan, campaign.manifest
        outcome = campaign.outcome()
        body = [
            f"<h1>Campaign {escape(plan.spec.name)}</h1>",
            f"<p>{escape(plan.spec.description)}</p>" if plan.spec.description else "",
        ]
        done = outcome["runs"]
        body.append(
            _table(
                ["base", "runs", "done", "completed", "diverged", "raised", "seed", "replications", "campaign hash"],
                [
                    (
                        (escape(plan.base_label), ""),
                        (f"{plan.n_runs:,}", "num"),
                        (f"{done:,}" + ("" if done == plan.n_runs else " (incomplete: continue with --resume)"), "num"),
                        (f"{outcome['completed']:,}", "num"),
                        (f"{outcome['diverged']:,} ({_percent(outcome['diverged'] / done)})", "num"),
                        (f"{outcome['raised']:,}", "num"),
                        (str(plan.spec.seed), "num"),
                        (str(plan.spec.replications), "num"),
                        (f"<code>{plan.hash[:12]}</code>", ""),
                    )
                ],
            )
        )
        body.append(_axes_table(plan))
        if campaign.rejected:
            body.append(
                f"<p class='small'>Left out ({len(campaign.rejected)} entries of <code>results/</code> that do "
                "not verify against the campaign's record; <code>--resume</code> computes their chunks again): "
                + "; ".join(
                    f"<code>{escape(name)}</code>: {escape(reason)}" for name, reason in campaign.rejected.items()
                )
                + "</p>"
            )
        body.append(
            f"<p class='small'>Headline metric (worst runs, heat maps): <code>{escape(campaign.headline)}"
            f"</code>. Bands and medians are over the runs that completed; non-finite values (a recovery "
            f"time that never came) are left out of them and counted in the rate tables. Versions: "
            f"{escape(', '.join(f'{k} {v}' for k, v in manifest['versions'].items()))}.</p>"
        )

        body.append("<h2>Divergence, errors and recovery</h2>")
        body.append(_rates_table(campaign.rates(None, None), None, campaign))
        axes = campaign.axes()
        for key, kind, order, _ in axes:
            frame = _ordered(campaign.rates(key, kind), order)
            body.append(f"<h3>against {escape(key)}{' (deciles of the draws)' if kind == 'binned' else ''}</h3>")
            body.append(_rates_table(frame, key, campaign))

        body.append("<h2>Metrics against each axis</h2>")
        body.append(
            "<p class='small'>Median (line), 25-75 % (dark band) and 10-90 % (light band) of the runs "
            "that completed, per controller.</p>"
        )
        for j, (key, kind, order, log_x) in enumerate(axes):
            bands = _ordered(campaign.bands(key, kind), order)
            if bands.empty:
                body.append(f"<p>{escape(key)}: no run completed.</p>")
                continue
            path = figures / f"metrics-{j}.png"
            plot_bands(
                bands,
                campaign.metrics,
                key,
                path,
                categorical=kind == "category",
                log_x=log_x,
                title=f"{plan.spec.name}: metrics against {key}",
            )
            body.append(f"<h3>{escape(key)}</h3>{_img(path, f'metrics against {key}')}")
        if not axes:
            body.append("<p>No axis besides the controller.</p>")

        body.append("<h2>Recovery after the fault</h2>")
        body.append(_recovery_maps(campaign, axes, figures, plot_heat_maps))

        body.append("<h2>Heat maps over two axes</h2>")
        body.append(_heat_maps(campaign, figures, plot_heat_maps))

        body.append("<h2>The worst runs</h2>")
        body.append("<p class='small'>Each reruns alone, to the same metrics, with the command beside it.</p>")
        h = _q(campaign.headline)
        for title, condition, order, per_group in (
            ("Runs that raised", "error IS NOT NULL", "run", None),
            ("Runs that diverged (earliest first)", "diverged_at IS NOT NULL", "diverged_at, run", None),
            (
                f"Completed runs with the largest {campaign.headline}",
                f"bounded AND {h} IS NOT NULL",
                f"{h} DESC, run",
                WORST_PER_GROUP,
            ),
        ):
            frame, total = campaign.worst(condition, order, per_group)
            if not total:
                body.append(f"<h3>{escape(title)}: none</h3>")
                continue
            shown = (
                f" (the {per_group} worst per controller)"
                if per_group
                else f" (the first {WORST} shown)"
                if total > WORST
                else ""
            )
            body.append(f"<h3>{escape(title)}: {total:,}{shown}</h3>")
            body.append(_worst_table(out, campaign, frame))
    html = (
        f"<!doctype html>\n<html lang='en'><head><meta charset='utf-8'><title>fuzzyftc campaign "
        f"{escape(plan.spec.name)}</title><style>{STYLE}</style></head><body>{''.join(body)}</body></html>\n"
    )
    path = out / "report.html"
    write_atomic(path, html.encode("utf-8"))  # replaces a link or an old report, never writes through one
    return path


def _heat_maps(campaign: _Campaign, figures: Path, plot_heat_maps) -> str:
    plan = campaign.plan
    grid = [(axis.key, [str(v) for v in dict.fromkeys(cols)]) for axis, cols in zip(plan.spec.grid, plan.grid_columns)]
    others = [(k, v) for k, v in grid if k != campaign.group]
    group_axis = next(((k, v) for k, v in grid if k == campaign.group), None)
    if len(others) >= 2:
        pairs = [(a, b, True) for j, a in enumerate(others) for b in others[j + 1 :]][:MAX_HEAT_MAP_PAIRS]
    elif len(others) == 1 and group_axis is not None:
        pairs = [(others[0], group_axis, False)]
    else:
        return "<p>Heat maps need two grid axes.</p>"
    groups = [str(g) for g in (group_axis[1] if group_axis else [campaign.single_group])]
    html = []
    for n, ((row_key, rows), (col_key, cols), per_group) in enumerate(pairs):
        for g, group in enumerate(groups if per_group else [None]):
            frame = campaign.heat(row_key, col_key, group)
            cells = {(r, c): (m, d) for r, c, m, d in frame.itertuples(index=False)}
            median = [[_value(cells.get((r, c), (None, None))[0]) for c in cols] for r in rows]
            diverged = [[_value(cells.get((r, c), (None, None))[1]) for c in cols] for r in rows]
            caption = "" if group is None else f" ({group})"
            path = figures / f"heat-{n}-{g}.png"
            plot_heat_maps(
                [
                    (f"median {campaign.headline}{caption}", rows, cols, median, "{:.3g}", "viridis", None),
                    (f"divergence rate{caption}", rows, cols, diverged, "{:.0%}", "Reds", (0.0, 1.0)),
                ],
                row_key,
                col_key,
                path,
                title=f"{plan.spec.name}: {row_key} x {col_key}{caption}",
            )
            html.append(_img(path, f"heat map {row_key} x {col_key}{caption}"))
    return "".join(html)


def _recovery_maps(campaign: _Campaign, axes, figures: Path, plot_heat_maps) -> str:
    """One figure per axis: controllers (rows) against the axis' values (columns), the share of
    completed runs that recovered and the median recovery time of those that did, per output."""
    if not campaign.recovered:
        return "<p>No recovery metric: the scenario defines no fault time (<code>[metrics] fault_time</code>).</p>"
    html = [
        "<p class='small'>Recovered: after the fault the tracking error comes back inside its band and stays "
        "there to the end of the run (the band is each run's <code>recovery_band</code>, set by the scenario's "
        "<code>[metrics]</code>). Shares are of the completed runs; median recovery times are over the runs "
        "that recovered (blank: none did).</p>"
    ]
    outputs = [c.removesuffix(".recovered") for c in campaign.recovered]
    for j, (key, kind, order, _) in enumerate(axes):
        frame = campaign.recovery(key, kind)
        if frame.empty:
            continue
        columns = order or sorted(x for x in set(frame["x"]) if x == x)
        groups = list(dict.fromkeys(str(g) for g in frame["g"]))
        frame["g"] = frame["g"].astype(str)
        labels = [f"{x:.3g}" if isinstance(x, float) else str(x) for x in columns]
        suffix = " (deciles of the draws)" if kind == "binned" else ""
        html.append(f"<h3>against {escape(key)}{escape(suffix)}</h3>")
        for n, name in enumerate(outputs):
            share, median = (
                frame.pivot(index="g", columns="x", values=f"{what}|{name}")
                .reindex(index=groups, columns=columns)
                .to_numpy(dtype=float)
                for what in ("share", "median")
            )
            path = figures / f"recovery-{j}-{n}.png"
            plot_heat_maps(
                [
                    (f"{name}: share recovered", groups, labels, share, "{:.0%}", "Greens", (0.0, 1.0)),
                    (f"{name}: median recovery time [s]", groups, labels, median, "{:.3g}", "viridis_r", None),
                ],
                "controller",
                key + suffix,
                path,
                title=f"{campaign.plan.spec.name}: recovery of {name} against {key}",
            )
            html.append(_img(path, f"recovery of {name} against {key}"))
    if len(html) == 1:
        html.append("<p>No axis besides the controller.</p>")
    return "".join(html)


def _value(v) -> float:
    return float("nan") if v is None or v != v else float(v)
