"""Dotted overrides (``controller.gamma=2``, ``faults.0.start=6``): parsed, checked, applied to a
raw scenario mapping before it is validated."""

from __future__ import annotations

import re
import tomllib
from collections.abc import Iterable, Mapping
from typing import Any

from ..controllers import DEFAULT_KIND
from .errors import ScenarioError

MAX_NESTING = 32  # tables and arrays inside each other; the schema's deepest is 3


_KEY_PART = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z|[0-9]+\Z")


def check_nesting(value, label: str, depth: int = 0, where: str = "") -> None:
    """Refuse values nested deeper than ``MAX_NESTING`` (no key of the schema needs more than 3)."""
    if depth > MAX_NESTING:
        raise ScenarioError(f"{label}: {where or 'the file'} is nested more than {MAX_NESTING} deep")
    if isinstance(value, dict):
        for key, item in value.items():
            check_nesting(item, label, depth + 1, f"{where}.{key}" if where else str(key))
    elif isinstance(value, (list, tuple)):
        for item in value:
            check_nesting(item, label, depth + 1, where)


def parse_overrides(items: Iterable[str] | Mapping[str, Any] | None) -> dict[str, Any]:
    """``["sim.T=10", "controller.robust_term=tanh"]`` -> ``{"sim.T": 10.0, ...}``.

    A value is read as a TOML value (``10``, ``1.5``, ``"sat"``, ``[2.0, 3.0]``, ``true``); a bare
    word that is not valid TOML is taken as a string, so ``sim.mode=sampled`` works unquoted.
    """
    if items is None:
        return {}
    if isinstance(items, Mapping):
        out = {}
        for key, value in items.items():
            _check_key(key, key)
            check_nesting(value, f"override {key}")
            out[key] = value
        return out
    if isinstance(items, (str, bytes)) or not isinstance(items, Iterable):
        raise ScenarioError(f"overrides: expected a mapping or a list of 'KEY=VALUE' strings, got {items!r}")
    out = {}
    for item in items:
        if not isinstance(item, str):
            raise ScenarioError(f"--set {item!r}: expected a 'KEY=VALUE' string")
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise ScenarioError(f"--set {item!r}: expected KEY=VALUE, e.g. controller.gamma=2")
        _check_key(key, f"--set {item}")
        text = text.strip()
        try:
            value = tomllib.loads(f"v = {text}")["v"]
        except tomllib.TOMLDecodeError:
            value = text
        except RecursionError:
            raise ScenarioError(f"--set {key}: the value is nested too deeply (at most {MAX_NESTING})") from None
        check_nesting(value, f"--set {key}")
        out[key] = value
    return out


def _check_key(key, label: str) -> None:
    """A dotted key: names (``controller.gamma``) and list indices (``faults.0.start``), ASCII."""
    if not isinstance(key, str) or not key:
        raise ScenarioError(f"{label}: expected a dotted key such as controller.gamma, got {key!r}")
    for part in key.split("."):
        if not _KEY_PART.match(part):
            raise ScenarioError(
                f"{label}: {part!r} in {key!r} is neither a name (letters, digits, _) nor an index (0, 1, ...)"
            )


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


def normalise_key(key: str) -> str:
    """A dotted key in the one form that names its place: list indices without leading zeros
    (``faults.00.value`` is ``faults.0.value``), so that two spellings of one key are seen as one."""
    return ".".join(str(int(part)) if part.isascii() and part.isdigit() else part for part in key.split("."))


def _index(node: list, part: str, where: str, label: str) -> int:
    if not (part.isascii() and part.isdigit()) or int(part) >= len(node):
        raise ScenarioError(f"{label}: override {where}: index {part!r} out of range (0 to {len(node) - 1})")
    return int(part)


def _list_item(node: list, part: str, where: str, label: str):
    return node[_index(node, part, where, label)]


def apply_overrides(raw: dict, overrides: Mapping[str, Any], label: str = "scenario") -> dict:
    """Apply dotted overrides to a raw scenario mapping, in place.

    Setting ``controller.kind`` to another kind starts a fresh ``[controller]`` section of that
    kind (the old kind's keys are not the new one's), and setting ``plant.name`` to another plant a
    fresh ``[plant]`` section (its parameters and initial state); these are applied before the other
    overrides, so ``controller.kind=pid`` and ``controller.kp=50`` work in either order.
    """
    fresh = {"controller.kind": ("controller", "kind", DEFAULT_KIND), "plant.name": ("plant", "name", "two-pendulums")}
    items = sorted(overrides.items(), key=lambda item: item[0] not in fresh)
    for key, value in items:
        if key in fresh:
            section, field, default = fresh[key]
            current = raw[section] if isinstance(raw.get(section), dict) else {}
            if current.get(field, default) != value:
                raw[section] = {}
        _apply_override(raw, key, value, label)
    return raw
