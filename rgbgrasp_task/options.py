"""Options given as text (`KEY=VALUE` on a command line) and nested overrides of frozen config
dataclasses by dotted keys (`trainer.steps=300`), so every part's settings reach the command
line without being declared again by hand."""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Iterable, Mapping
from typing import Any


def parse_option(text: str) -> tuple[str, Any]:
    """`"KEY=VALUE"` -> (KEY, VALUE parsed as JSON, or kept as a string when it is not JSON)."""
    key, sep, value = text.partition("=")
    if not sep or not key.strip():
        raise ValueError(f"option {text!r} is not KEY=VALUE")
    try:
        parsed = json.loads(value)
    except json.JSONDecodeError:
        parsed = value
    return key.strip(), parsed


def parse_options(texts: Iterable[str]) -> dict[str, Any]:
    """Several `KEY=VALUE` options as a dict (a later KEY wins)."""
    return dict(parse_option(t) for t in texts)


def replace_nested(config: Any, overrides: Mapping[str, Any]) -> Any:
    """A copy of the (frozen) dataclass `config` with dotted-key fields replaced:
    `replace_nested(nerf_config, {"trainer.steps": 300, "loss.rank_weight": 0.0})`.

    A list value for a tuple field becomes a tuple. Raises ValueError naming the unknown field.
    """
    grouped: dict[str, dict[str, Any]] = {}
    direct: dict[str, Any] = {}
    for key, value in overrides.items():
        head, _, rest = key.partition(".")
        if rest:
            grouped.setdefault(head, {})[rest] = value
        else:
            direct[head] = value
    fields = {f.name: f for f in dataclasses.fields(config)}
    changes: dict[str, Any] = {}
    for name in [*direct, *grouped]:
        if name not in fields:
            raise ValueError(
                f"{type(config).__name__} has no field {name!r}; fields: {', '.join(fields)}"
            )
    for name, value in direct.items():
        current = getattr(config, name)
        if isinstance(current, tuple) and isinstance(value, list):
            value = tuple(value)
        changes[name] = value
    for name, sub in grouped.items():
        inner = changes.get(name, getattr(config, name))
        if not dataclasses.is_dataclass(inner):
            raise ValueError(f"{type(config).__name__}.{name} is not a config with fields")
        changes[name] = replace_nested(inner, sub)
    return dataclasses.replace(config, **changes)
