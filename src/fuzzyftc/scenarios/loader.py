"""Scenario files: presets, TOML loading, dotted overrides and the resolved dump."""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path
from typing import Any, Iterable, Mapping

import tomli_w
from pydantic import BaseModel, ValidationError

from ..controllers import DEFAULT_KIND, get_controller
from .model import Scenario


class ScenarioError(Exception):
    """A scenario that cannot be loaded: the message names the file, the key and what is allowed."""


def preset_names() -> list[str]:
    """Names of the scenarios shipped with fuzzyftc (``paper-case1`` ...)."""
    folder = resources.files("fuzzyftc.scenarios") / "presets"
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def _read_source(name_or_path: str | Path) -> tuple[str, str]:
    """``(label, text)`` of a preset name or a file path."""
    name = str(name_or_path)
    if name in preset_names():
        text = (resources.files("fuzzyftc.scenarios") / "presets" / f"{name}.toml").read_text("utf-8")
        return name, text
    path = Path(name)
    if path.is_file():
        return str(path), path.read_text("utf-8")
    if path.exists():
        raise ScenarioError(f"{name}: not a file")
    raise ScenarioError(f"{name!r}: no such preset or file; presets: {', '.join(preset_names())}")


def parse_overrides(items: Iterable[str] | Mapping[str, Any] | None) -> dict[str, Any]:
    """``["sim.T=10", "controller.robust_term=tanh"]`` -> ``{"sim.T": 10.0, ...}``.

    A value is read as a TOML value (``10``, ``1.5``, ``"sat"``, ``[2.0, 3.0]``, ``true``); a bare
    word that is not valid TOML is taken as a string, so ``sim.mode=sampled`` works unquoted.
    """
    if items is None:
        return {}
    if isinstance(items, Mapping):
        return dict(items)
    out = {}
    for item in items:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ScenarioError(f"--set {item!r}: expected KEY=VALUE, e.g. controller.gamma=2")
        text = text.strip()
        try:
            value = tomllib.loads(f"v = {text}")["v"]
        except tomllib.TOMLDecodeError:
            value = text
        out[key] = value
    return out


def _apply_override(raw: dict, key: str, value: Any, label: str) -> None:
    parts = key.split(".")
    node: Any = raw
    for depth, part in enumerate(parts[:-1]):
        where = ".".join(parts[: depth + 1])
        if isinstance(node, list):
            node = _list_item(node, part, where, label)
        elif isinstance(node, dict):
            node = node.setdefault(part, {})
        else:
            raise ScenarioError(f"{label}: override {key}: {'.'.join(parts[:depth])} is a value, not a table")
        if not isinstance(node, (dict, list)):
            raise ScenarioError(f"{label}: override {key}: {where} is a value, not a table")
    last = parts[-1]
    if isinstance(node, list):
        index = _index(node, last, key, label)
        node[index] = value
    else:
        node[last] = value


def _index(node: list, part: str, where: str, label: str) -> int:
    if not part.isdigit() or int(part) >= len(node):
        raise ScenarioError(f"{label}: override {where}: index {part!r} out of range (0 to {len(node) - 1})")
    return int(part)


def _list_item(node: list, part: str, where: str, label: str):
    return node[_index(node, part, where, label)]


def _format_location(loc: tuple) -> str:
    out = ""
    for part in loc:
        out += f"[{part}]" if isinstance(part, int) else (f".{part}" if out else str(part))
    return out


def _section_model(model: type[BaseModel], part, raw) -> type[BaseModel] | None:
    """The model of field ``part`` of ``model`` (the named kind's section for ``controller``)."""
    if model is Scenario and part == "controller":
        kind = raw.get("kind", DEFAULT_KIND) if isinstance(raw, Mapping) else DEFAULT_KIND
        try:
            return get_controller(kind).Config
        except (KeyError, TypeError):
            return None
    field = model.model_fields.get(part)
    if field is None:
        return None
    annotation = field.annotation
    args = getattr(annotation, "__args__", ()) or (annotation,)
    for arg in args:  # list[Section] and Section | None
        for candidate in (getattr(arg, "__args__", ()) or (arg,)):
            if isinstance(candidate, type) and issubclass(candidate, BaseModel):
                return candidate
    return None


def _allowed_keys(loc: tuple, raw) -> tuple[list[str], str]:
    """Field names of the section at ``loc`` and what names it (for 'unknown key' messages)."""
    model: type[BaseModel] | None = Scenario
    node = raw
    what = ""
    for part in loc[:-1]:
        node = node[part] if isinstance(node, (Mapping, list)) and _has(node, part) else None
        if isinstance(part, int):
            continue
        if model is Scenario and part == "controller":
            kind = node.get("kind", DEFAULT_KIND) if isinstance(node, Mapping) else DEFAULT_KIND
            what = f" of controller kind {kind!r}"
        model = _section_model(model, part, node)
        if model is None:
            return [], ""
    return list(model.model_fields), what


def _has(node, part) -> bool:
    if isinstance(node, Mapping):
        return part in node
    return isinstance(part, int) and 0 <= part < len(node)


def format_validation_error(label: str, exc: ValidationError, raw=None) -> str:
    """One line per problem, naming the key, the bad value and what is allowed."""
    lines = []
    for err in exc.errors(include_url=False):
        loc = tuple(err["loc"])
        where = _format_location(loc)
        msg = err["msg"].removeprefix("Value error, ")
        if err["type"] == "extra_forbidden":
            allowed, what = _allowed_keys(loc, raw or {})
            lines.append(f"{label}: unknown key {where!r}{what}"
                         + (f"; allowed here: {', '.join(allowed)}" if allowed else ""))
        elif not loc or isinstance(err.get("input"), dict):
            lines.append(f"{label}: {(where + ': ') if where else ''}{msg}")
        else:
            lines.append(f"{label}: {where} = {err.get('input')!r}: {msg}")
    return "\n".join(lines)


def load_scenario(name_or_path: str | Path, overrides: Iterable[str] | Mapping[str, Any] | None = None) -> Scenario:
    """Load a preset (``"paper-case3"``) or a TOML file, apply dotted overrides, validate.

    Parameters
    ----------
    name_or_path : str or Path
        A name from :func:`preset_names` or the path of a scenario file.
    overrides : mapping or list of "KEY=VALUE", optional
        Dotted keys into the scenario (``{"controller.gamma": 3.0}``, ``["faults.0.start=6"]``).

    Raises
    ------
    ScenarioError
        For a missing file or preset, a TOML syntax error, an unknown key, or any invalid value.
    """
    label, raw = read_scenario(name_or_path, overrides)
    return validate_scenario(raw, label)


def read_scenario(name_or_path: str | Path,
                  overrides: Iterable[str] | Mapping[str, Any] | None = None) -> tuple[str, dict[str, Any]]:
    """``(label, raw)``: a preset or TOML file as a mapping with the overrides applied, not yet
    validated (what :func:`load_scenario` validates; an editor keeps it to change it further).

    Raises
    ------
    ScenarioError
        For a missing file or preset, a TOML syntax error or an override into a value.
    """
    label, text = _read_source(name_or_path)
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(f"{label}: TOML syntax error: {exc}") from None
    apply_overrides(raw, parse_overrides(overrides), label)
    return label, raw


def apply_overrides(raw: dict, overrides: Mapping[str, Any], label: str = "scenario") -> dict:
    """Apply dotted overrides to a raw scenario mapping, in place.

    Setting ``controller.kind`` to another kind starts a fresh ``[controller]`` section of that
    kind (the old kind's keys are not the new one's); it is applied before the other overrides,
    so ``controller.kind=pid`` and ``controller.kp=50`` work in either order.
    """
    items = sorted(overrides.items(), key=lambda item: item[0] != "controller.kind")
    for key, value in items:
        if key == "controller.kind":
            current = raw.get("controller") if isinstance(raw.get("controller"), dict) else {}
            if current.get("kind", DEFAULT_KIND) != value:
                raw["controller"] = {}
        _apply_override(raw, key, value, label)
    return raw


def validate_scenario(raw: Mapping[str, Any], label: str = "scenario") -> Scenario:
    """Validate a scenario given as a mapping (as read from TOML)."""
    try:
        return Scenario.model_validate(raw)
    except ValidationError as exc:
        raise ScenarioError(format_validation_error(label, exc, raw)) from None


def scenario_to_dict(scenario: Scenario) -> dict[str, Any]:
    return scenario.model_dump(mode="python", exclude_none=True)


def dump_scenario(scenario: Scenario) -> str:
    """The fully resolved scenario as TOML; loading it back reruns to the identical result."""
    return tomli_w.dumps(scenario_to_dict(scenario))
