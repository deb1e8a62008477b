"""One strict loader for every configuration: sidecar camera, synth settings, training configs.

Settings are frozen dataclasses; their annotations are the schema (pydantic validates them): ints
are ints, tuples have their length, choices are ``Literal[...]``, ranges are ``Annotated`` bounds,
cross-field rules live in ``__post_init__``. Unknown keys and bad values raise :class:`ConfigError`
with one line naming the key, the value and what was expected, before any data is read.
"""

from __future__ import annotations

import dataclasses
import typing
from typing import Annotated, Any, TypeVar

import yaml
from annotated_types import Ge, Gt, Le
from pydantic import AllowInfNan, ConfigDict, Strict, TypeAdapter, ValidationError

T = TypeVar("T")

# Field types for the settings dataclasses. Ints and bools are strict (1.7 is not an int, "ture" not a bool).
Int = Annotated[int, Strict()]
PositiveInt = Annotated[int, Strict(), Gt(0)]
NonNegativeInt = Annotated[int, Strict(), Ge(0)]
Bool = Annotated[bool, Strict()]
Float = Annotated[float, AllowInfNan(False)]
PositiveFloat = Annotated[float, AllowInfNan(False), Gt(0)]
NonNegativeFloat = Annotated[float, AllowInfNan(False), Ge(0)]
Fraction = Annotated[float, AllowInfNan(False), Ge(0), Le(1)]
# Put on every settings dataclass: unknown keys are errors.
STRICT = ConfigDict(extra="forbid")


class ConfigError(ValueError):
    """A bad setting; the message names where it came from, the key, the value and what was expected."""


_adapters: dict[type, TypeAdapter] = {}


def _adapter(cls: type) -> TypeAdapter:
    if cls not in _adapters:
        _adapters[cls] = TypeAdapter(cls)
    return _adapters[cls]


_PHRASES = (("Input should be a valid integer", "expected an integer"), ("Input should be a valid boolean", "expected true or false"),
            ("Input should be a valid number", "expected a number"), ("Input should be greater than", "expected a value greater than"),
            ("Input should be less than", "expected a value less than"), ("Input should be", "expected"),
            ("Tuple should have", "expected"), (" items after validation, not", " items, got"), ("Value error, ", ""))


def _expected(msg: str) -> str:
    for old, new in _PHRASES:
        msg = msg.replace(old, new)
    return msg


def _value_at(raw: Any, path: list[str]) -> Any:
    for part in path:
        raw = raw[int(part)] if isinstance(raw, (list, tuple)) else raw[part]
    return raw


def _known_keys(cls: type, path: list[str]) -> list[str]:
    """Field names of the dataclass reached from ``cls`` along ``path`` (list indices skipped)."""
    for part in path:
        if part.isdigit():
            continue
        hint = typing.get_type_hints(cls).get(part)
        inner = [a for a in (typing.get_args(hint) or (hint,)) if dataclasses.is_dataclass(a)]
        if not inner:
            return []
        cls = inner[0]
    return [f.name for f in dataclasses.fields(cls)] if dataclasses.is_dataclass(cls) else []


def _one_line(err: ValidationError, cls: type, raw: dict[str, Any], where: str) -> str:
    errors = err.errors(include_url=False)
    first = errors[0]
    loc = [str(p) for p in first["loc"] if not str(p).startswith(("tuple[", "function-"))]
    while loc and loc[-1].isdigit() and len(loc) > 1:  # an item of a list: name the list, show it whole
        loc = loc[:-1]
    key = ".".join(loc)
    if first["type"] in ("unexpected_keyword_argument", "extra_forbidden"):
        text = f"unknown key {key!r}; expected one of {_known_keys(cls, loc[:-1])}"
    elif first["type"] == "value_error":  # a __post_init__ rule: its message names the setting itself
        text = _expected(first["msg"])
    elif first["type"] == "missing":
        item = str(first["loc"][-1]).isdigit()
        text = f"{key}={_value_at(raw, loc)!r}: expected more items" if item else f"{key}: missing; it has no default"
    elif key:
        try:
            value = _value_at(raw, loc)
        except (KeyError, IndexError, TypeError, ValueError):
            value = first.get("input")
        text = f"{key}={value!r}: {_expected(first['msg'])}"
    else:
        text = _expected(first["msg"])
    more = f" (and {len(errors) - 1} more)" if len(errors) > 1 else ""
    return f"{where}: {text}{more}"


def load(cls: type[T], raw: dict[str, Any], where: str) -> T:
    """A frozen dataclass ``cls`` from a (possibly partial) mapping, validated by its annotations."""
    if not isinstance(raw, dict):
        raise ConfigError(f"{where}: expected a mapping of settings, got {raw!r}")
    try:
        return _adapter(cls).validate_python(raw)
    except ValidationError as e:
        raise ConfigError(_one_line(e, cls, raw, where)) from None


def merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """``over`` on top of ``base``, recursing into mappings."""
    out = dict(base)
    for k, v in over.items():
        out[k] = merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def parse_overrides(items: list[str] | tuple[str, ...]) -> dict[str, Any]:
    """``a.b=1`` strings -> nested mapping, each value parsed as YAML (``1`` int, ``1.5`` float, ``[1, 2]`` list)."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key or any(not p for p in key.split(".")):
            raise ConfigError(f"override {item!r}: expected key=value, e.g. steps=500 or noise.model=none")
        node = out
        parts = key.split(".")
        for p in parts[:-1]:
            node = node.setdefault(p, {})
            if not isinstance(node, dict):
                raise ConfigError(f"override {item!r}: {p} is set to a value and used as a section")
        try:
            node[parts[-1]] = yaml.safe_load(value)
        except yaml.YAMLError:
            node[parts[-1]] = value
    return out
