"""The config schema machinery: field declarations, strict checks, TOML rendering.

Domain-free: it works on any frozen dataclass tree. A field declared with :func:`opt` carries its
doc and range; a ``Literal`` hint lists its choices. Building rejects unknown keys, wrong types
and out-of-range values with a :class:`ConfigError` naming the key; rendering writes each key
with its doc, range and default.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import types
import typing
from collections.abc import Mapping
from dataclasses import field
from typing import Any, Literal

from graspd.checks import Bound, is_number, out_of_range
from graspd.errors import ConfigError


def opt(default: Any, doc: str, lo: float | None = None, hi: float | None = None) -> Any:
    """A config field with its one-line doc and its allowed range (a ``Literal`` hint: choices)."""
    meta = {"doc": doc, "lo": lo, "hi": hi}
    if isinstance(default, list | dict):
        return field(default_factory=lambda: type(default)(default), metadata=meta)
    return field(default=default, metadata=meta)


def choices_of(hint: Any) -> tuple[Any, ...] | None:
    """The values a ``Literal`` or a string-enum hint allows, or None for any other hint."""
    if isinstance(hint, type) and issubclass(hint, enum.StrEnum):
        return tuple(m.value for m in hint)
    return typing.get_args(hint) if typing.get_origin(hint) is Literal else None


def check_value(key: str, f: dataclasses.Field[Any], hint: Any, value: Any) -> Any:
    """Type- and range-check one value; return it converted to the field's type."""
    origin = typing.get_origin(hint)
    if hint is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"config: {key} must be true or false, not {value!r}")
    elif hint is int:
        if not (is_number(value) and isinstance(value, int)):
            raise ConfigError(f"config: {key} must be an integer, not {value!r}")
    elif hint is float:
        if not is_number(value):
            raise ConfigError(f"config: {key} must be a number, not {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(f"config: {key} must be finite, not {value!r}")
    elif hint is str or choices_of(hint) is not None:
        if not isinstance(value, str):
            raise ConfigError(f"config: {key} must be a string, not {value!r}")
    elif origin is list:
        if not isinstance(value, list):
            raise ConfigError(f"config: {key} must be a list, not {value!r}")
        (inner,) = typing.get_args(hint)
        value = [check_value(f"{key}[{i}]", f, inner, v) for i, v in enumerate(value)]
    elif origin is dict:
        if not isinstance(value, dict):
            raise ConfigError(f"config: {key} must be a table, not {value!r}")
    elif isinstance(hint, types.UnionType | typing._UnionGenericAlias):  # type: ignore[attr-defined]
        # Only "X | None" is used; TOML has no null, so a present value is an X.
        (inner,) = [a for a in typing.get_args(hint) if a is not type(None)]
        value = check_value(key, f, inner, value)
    lo, hi, choices = f.metadata.get("lo"), f.metadata.get("hi"), choices_of(hint)
    if choices is not None and value not in choices:
        raise ConfigError(f"config: {key} = {value!r} is not one of {', '.join(choices)}")
    if isinstance(hint, type) and issubclass(hint, enum.StrEnum):
        value = hint(value)
    side = out_of_range(value, lo, hi)
    if side is Bound.BELOW:
        raise ConfigError(f"config: {key} = {value!r} is below its minimum {lo:g}")
    if side is Bound.ABOVE:
        raise ConfigError(f"config: {key} = {value!r} is above its maximum {hi:g}")
    return value


def build(cls: type[Any], table: Mapping[str, Any], where: str = "",
          moved: Mapping[str, str] | None = None) -> Any:
    """Build a section dataclass from a TOML table, rejecting unknown keys.

    ``moved`` maps old dotted keys to their new names, so an old file gets told where to go.
    """
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    kwargs: dict[str, Any] = {}
    for key, value in table.items():
        if key not in fields:
            new = (moved or {}).get(f"{where}{key}")
            if new is not None:
                raise ConfigError(f"config: {where}{key} moved to {new}")
            raise ConfigError(f"config: unknown key {where}{key}")
        hint = hints[key]
        if dataclasses.is_dataclass(hint):
            if not isinstance(value, dict):
                raise ConfigError(f"config: [{where}{key}] must be a table")
            kwargs[key] = build(hint, value, f"{where}{key}.", moved)  # type: ignore[arg-type]
        else:
            kwargs[key] = check_value(f"{where}{key}", fields[key], hint, value)
    obj = cls(**kwargs)
    validate = getattr(obj, "validate", None)
    if validate is not None:
        validate()
    return obj


def _toml_value(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, list):
        return "[" + ", ".join(_toml_value(v) for v in value) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k} = {_toml_value(v)}" for k, v in value.items()) + "}"
    return str(value)


def render(obj: Any, name: str) -> list[str]:
    """``obj`` (a dataclass tree) as commented TOML lines under ``[name]``, nested tables after."""
    lines = [f"[{name}]"]
    nested = []
    hints = typing.get_type_hints(type(obj))
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if dataclasses.is_dataclass(value):
            nested.append((value, f"{name}.{f.name}"))
            continue
        doc = f.metadata.get("doc", "")
        rng = ""
        choices = choices_of(hints[f.name])
        if choices:
            rng = f" ({' | '.join(choices)})"
        elif f.metadata.get("lo") is not None or f.metadata.get("hi") is not None:
            lo, hi = f.metadata.get("lo"), f.metadata.get("hi")
            rng = f" [{'' if lo is None else f'{lo:g}'}..{'' if hi is None else f'{hi:g}'}]"
        lines.append(f"# {doc}{rng}")
        lines.append(f"{f.name} = {_toml_value(value)}")
    lines.append("")
    for value, sub in nested:
        lines += render(value, sub)
    return lines
