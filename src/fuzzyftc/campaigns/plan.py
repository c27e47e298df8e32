"""Expanding a campaign into runs, and building run ``i``'s scenario.

Runs are numbered ``i = 0 .. n_runs - 1``, grid point major, replication minor:
``point, replication = divmod(i, replications)``, and the point enumerates the cross product of
the grid axes with the first axis varying slowest (as :func:`itertools.product`).

Seeding: run ``i``'s stream is ``SeedSequence(seed, spawn_key=(i,))``, the ``i``-th child of
``SeedSequence(seed).spawn``; it depends on the campaign's seed and the run's index only, never
on chunking, worker count or completion order. Its first child draws the random axes (in file
order), its second gives the run's scenario ``seed`` (63 bits), from which the engine draws the
disturbance and the noise.

Run ``i``'s scenario is the base scenario (a raw mapping as read from TOML) with ``set``, then the
run's grid values and draws applied as overrides
(:func:`fuzzyftc.scenarios.loader.apply_overrides`), its ``seed`` and ``name``, validated
(:func:`~fuzzyftc.scenarios.loader.validate_scenario`). Because validation costs about a
millisecond, a tenth of a run of ``paper-case3``, a campaign without random axes validates each
grid point once and gives each of its runs a copy with its own seed and name: ``seed`` and
``name`` are checked by nothing but their type, so the copy equals the validated run
(``tests/test_campaigns.py`` compares the two).
"""

from __future__ import annotations

import copy
import functools
import math
import tomllib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..scenarios.loader import ScenarioError, apply_overrides, read_source, validate_scenario
from .spec import CampaignError, CampaignSection, _scalar_kind, digest, read_campaign


@dataclass(frozen=True)
class RunPoint:
    """What makes run ``run`` what it is: its grid point, replication, seed and axis values."""

    run: int
    point: int
    replication: int
    seed: int
    values: dict[str, Any]  # axis key -> the value applied to the scenario


def run_streams(seed: int, run: int) -> tuple[np.random.Generator, int]:
    """``(generator of the random axes, scenario seed)`` of run ``run``."""
    draws, scenario = np.random.SeedSequence(seed, spawn_key=(run,)).spawn(2)
    return np.random.default_rng(draws), int(scenario.generate_state(1, np.uint64)[0] >> np.uint64(1))


class CampaignPlan:
    """A validated campaign, expanded: its runs, their chunks and their scenarios.

    Parameters
    ----------
    spec : CampaignSection
        The ``[campaign]`` table.
    base : dict
        The base scenario as read from TOML (before ``spec.set``).
    base_label : str
        Where the base came from (a preset name or a path), for messages.
    modules : tuple of str
        Modules or ``.py`` files that register plants or controllers, imported where runs are built.
    module_records : list of dict, optional
        What identifies each module's code (:func:`fuzzyftc.modules.module_record`: its name and the
        SHA-256 of its source), part of the campaign's identity; default: read from ``modules``. A
        plan rebuilt from a results folder has the records and no modules: nothing recorded in a
        folder is imported.
    """

    def __init__(
        self,
        spec: CampaignSection,
        base: dict,
        base_label: str,
        modules: tuple[str, ...] = (),
        module_records: list[dict] | None = None,
    ):
        from ..modules import module_record

        self.spec = spec
        self.base = base
        self.base_label = base_label
        self.modules = tuple(modules)
        if module_records is None:
            try:
                module_records = [module_record(m) for m in self.modules]
            except OSError as exc:
                raise CampaignError(f"--module {exc.filename}: cannot be read ({exc.strerror or exc})") from None
        self.module_records = module_records
        self.grid_points = [axis.points() for axis in spec.grid]
        self.grid_columns = [axis.column_values() for axis in spec.grid]
        self.shape = tuple(len(p) for p in self.grid_points)
        self.n_points = math.prod(self.shape)
        self.n_runs = self.n_points * spec.replications
        self.n_chunks = -(-self.n_runs // spec.chunk)
        self.hash = digest(self.identity())
        self._shared = apply_overrides(copy.deepcopy(base), spec.set, f"{base_label} (campaign.set)")

    # a plan is the same plan wherever it is unpickled: the per-process caches key on its hash
    def __hash__(self):
        return hash(self.hash)

    def __eq__(self, other):
        return isinstance(other, CampaignPlan) and other.hash == self.hash

    def identity(self) -> dict:
        """Everything the results depend on (the modules' code included); its SHA-256 is the campaign hash."""
        return {"campaign": self.spec.model_dump(mode="json"), "base": self.base, "modules": self.module_records}

    @property
    def axis_keys(self) -> list[str]:
        """The dotted keys of the grid axes, then of the random axes: the axis columns of the results."""
        return [a.key for a in self.spec.grid] + [a.key for a in self.spec.random]

    def axis_kinds(self) -> dict[str, str]:
        """The column type of each axis: ``int``, ``float``, ``str``, ``bool`` or ``label`` (text)."""
        kinds = {axis.key: _scalar_kind(values) for axis, values in zip(self.spec.grid, self.grid_columns)}
        for axis in self.spec.random:
            kinds[axis.key] = _scalar_kind(axis.choices()) if axis.distribution == "choice" else "float"
        return kinds

    def chunk_runs(self, chunk: int) -> range:
        """The runs of chunk ``chunk``."""
        size = self.spec.chunk
        return range(chunk * size, min((chunk + 1) * size, self.n_runs))

    def grid_index(self, point: int) -> tuple[int, ...]:
        """Index into each grid axis of grid point ``point`` (first axis slowest)."""
        index = []
        for size in reversed(self.shape):
            point, j = divmod(point, size)
            index.append(j)
        return tuple(reversed(index))

    def run_point(self, run: int) -> RunPoint:
        """Run ``run``'s grid point, replication, seed and axis values."""
        if not 0 <= run < self.n_runs:
            raise CampaignError(f"run {run}: out of range; this campaign has runs 0 to {self.n_runs - 1}")
        point, replication = divmod(run, self.spec.replications)
        values = {
            axis.key: self.grid_points[j][k] for j, (axis, k) in enumerate(zip(self.spec.grid, self.grid_index(point)))
        }
        rng, seed = run_streams(self.spec.seed, run)
        for axis in self.spec.random:
            values[axis.key] = axis.draw(rng)
        return RunPoint(run, point, replication, seed, values)

    def columns(self, point: RunPoint) -> dict[str, Any]:
        """The axis columns of a run's row: grid values (or their labels) and draws."""
        index = self.grid_index(point.point)
        row = {axis.key: self.grid_columns[j][index[j]] for j, axis in enumerate(self.spec.grid)}
        row.update({axis.key: point.values[axis.key] for axis in self.spec.random})
        return row

    def run_name(self, run: int) -> str:
        """The scenario name of run ``run``: ``<campaign>-run-<run>``."""
        return f"{self.spec.name}-run-{run}"

    def raw_scenario(self, point: RunPoint) -> dict:
        """Run ``point``'s scenario as a raw mapping, before validation."""
        raw = copy.deepcopy(self._shared)
        apply_overrides(raw, copy.deepcopy(point.values), self._label(point.run))
        raw["seed"] = point.seed
        raw["name"] = self.run_name(point.run)
        return raw

    def scenario(self, point: RunPoint):
        """Run ``point``'s validated scenario (raises :class:`ScenarioError`)."""
        if self.spec.random:
            return validate_scenario(self.raw_scenario(point), self._label(point.run))
        return _grid_point_scenario(self, point.point).model_copy(
            update={"seed": point.seed, "name": self.run_name(point.run)}
        )

    def _label(self, run: int) -> str:
        return f"{self.spec.name} run {run}"

    def check(self) -> None:
        """Validate the scenario at the first grid point, then each grid value in turn (the other
        axes at their first values), then each random axis at its checked values
        (:meth:`RandomAxis.checked_values`: both ends of a range, every choice), so that a bad key
        or value is refused before any run; then the campaign's ``metric`` against the metrics
        those runs report. Raises :class:`CampaignError` naming the axis."""
        first = {axis.key: points[0] for axis, points in zip(self.spec.grid, self.grid_points)}
        first.update({axis.key: axis.representative() for axis in self.spec.random})
        scenarios = [self._check(first, "campaign")]
        for j, (axis, points) in enumerate(zip(self.spec.grid, self.grid_points)):
            for value in points[1:]:
                scenarios.append(
                    self._check({**first, axis.key: value}, f"campaign.grid[{j}] ({axis.key} = {value!r})")
                )
        for j, draw in enumerate(self.spec.random):
            for what, value in draw.checked_values()[1:]:
                label = f"campaign.random[{j}] ({draw.key} = {value!r}, {what})"
                scenarios.append(self._check({**first, draw.key: value}, label))
        if self.spec.metric is not None:
            from ..metrics import available_metrics

            reported = set().union(*(available_metrics(scenario, numeric=True) for scenario in scenarios))
            if self.spec.metric not in reported:
                raise CampaignError(
                    f"campaign.metric = {self.spec.metric!r}: not a metric these runs report; they report "
                    f"{', '.join(sorted(reported))}"
                )

    def _check(self, values: dict, label: str):
        raw = copy.deepcopy(self._shared)
        try:
            apply_overrides(raw, copy.deepcopy(values), label)
            return validate_scenario(raw, label)
        except ScenarioError as exc:
            raise CampaignError(str(exc)) from None


@functools.lru_cache(maxsize=256)
def _grid_point_scenario(plan: CampaignPlan, point: int):
    """The validated scenario of grid point ``point`` (seed and name of its first run); pure in
    ``(plan, point)``, so each process validates a grid point once."""
    return validate_scenario(
        plan.raw_scenario(plan.run_point(point * plan.spec.replications)), f"{plan.spec.name} grid point {point}"
    )


def load_plan(path: str | Path, modules: tuple[str, ...] = ()) -> CampaignPlan:
    """Read a campaign file, load its base scenario and check its axes against it."""
    spec, folder = read_campaign(path)
    source = spec.base
    candidate = folder / source
    if not Path(source).is_absolute() and candidate.is_file():
        source = str(candidate)
    try:
        label, text = read_source(source)
        base = tomllib.loads(text)
    except ScenarioError as exc:
        raise CampaignError(f"{path}: campaign.base = {spec.base!r}: {exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise CampaignError(f"{path}: campaign.base = {spec.base!r}: TOML syntax error: {exc}") from None
    plan = CampaignPlan(spec, base, label, modules)
    plan.check()
    return plan


def plan_from_manifest(manifest: dict) -> CampaignPlan:
    """The plan a results folder was made with, from its manifest (as :func:`.storage.read_manifest`
    returns it, validated); its modules are recorded, never imported. Raises :class:`CampaignError`
    for a manifest whose identity is not a campaign or does not give its campaign hash."""
    from .spec import parse_campaign

    identity = manifest["identity"]
    spec = parse_campaign({"campaign": identity["campaign"]}, "manifest.json: identity")
    try:
        plan = CampaignPlan(spec, identity["base"], manifest["base_label"], (), list(identity["modules"]))
    except ScenarioError as exc:
        raise CampaignError(f"manifest.json: identity.base: {exc}") from None
    if plan.hash != manifest["campaign_hash"]:
        raise CampaignError(
            f"manifest.json: campaign_hash {manifest['campaign_hash'][:12]} is not the hash of its identity "
            f"({plan.hash[:12]}): the manifest was edited or damaged; refusing to read this folder"
        )
    return plan
