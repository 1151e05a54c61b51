"""A learner's config from a protocol's `[learner.config]` table, strictly: keys are checked against a config
dataclass (or a constructor's keyword arguments), values against the declared type and range of each. One
parser, used when a protocol file is loaded (studies.protocols.protocol) and when its learner is made
(studies.run.learners), so a wrong key or value is found before anything runs."""

from __future__ import annotations

import dataclasses
import inspect
import types
import typing
from collections.abc import Callable, Mapping
from typing import Any

Check = tuple[str, Callable[[Any], bool]]  # (what is valid, in words; whether a parsed value is)
UNIT: Check = ("a number in [0, 1]", lambda v: 0 <= v <= 1)
NON_NEGATIVE: Check = ("a number >= 0", lambda v: v >= 0)
POSITIVE: Check = ("a number > 0", lambda v: v > 0)
AT_LEAST_ONE: Check = ("an integer >= 1", lambda v: v >= 1)
NON_POSITIVE: Check = ("a number <= 0", lambda v: v <= 0)
NOT_EMPTY: Check = ("at least one entry", lambda v: len(v) > 0)
EACH_UNIT: Check = ("numbers in [0, 1]", lambda v: all(0 <= x <= 1 for x in v))


class LearnerConfigError(ValueError):
    """A `[learner.config]` key is unknown or missing, or its value has the wrong type or lies out of range."""

    def __init__(self, key: str, problem: str, allowed: str) -> None:
        self.key, self.problem, self.allowed = key, problem, allowed
        super().__init__(f"{key}: {problem} (allowed: {allowed})")


def config_fields(target: Any, skip: tuple[str, ...] = ()) -> dict[str, tuple[Any, Any]]:
    """name -> (type, default) of a config dataclass (an instance's values: factories included) or of a
    constructor's keyword arguments (`inspect.Parameter.empty` where one has no default)."""
    if dataclasses.is_dataclass(target):
        cls = target if isinstance(target, type) else type(target)
        instance = cls() if isinstance(target, type) else target
        hints = typing.get_type_hints(cls)
        return {f.name: (hints[f.name], getattr(instance, f.name)) for f in dataclasses.fields(cls)}
    hints = typing.get_type_hints(target.__init__ if isinstance(target, type) else target)
    params = inspect.signature(target).parameters.values()
    return {p.name: (hints.get(p.name, Any), p.default) for p in params if p.name not in skip}


def parse_config(
    target: Any,
    table: Mapping[str, Any],
    checks: Mapping[type, Mapping[str, Check]] | None = None,
    where: str = "learner.config",
    skip: tuple[str, ...] = (),
) -> Any:
    """`target` (a config dataclass, or a default instance of one) with `table`'s values, nested dataclasses
    from nested tables; for a constructor, the keyword arguments `table` gives. `checks[cls][key]`: a
    range per field. Raises LearnerConfigError naming the key path (`learner.config.perception.threshold`)."""
    if not isinstance(table, Mapping):
        raise LearnerConfigError(where, f"expected a table, got {table!r}", "a table")
    fields = config_fields(target, skip)
    cls = target if isinstance(target, type) else type(target)
    own_checks = (checks or {}).get(cls, {})
    out = {}
    for key, value in table.items():
        if key not in fields:
            raise LearnerConfigError(f"{where}.{key}", "unknown key", ", ".join(sorted(fields)))
        tp, default = fields[key]
        out[key] = _coerce(value, tp, default, checks, f"{where}.{key}")
        if key in own_checks and not own_checks[key][1](out[key]):
            raise LearnerConfigError(f"{where}.{key}", f"out of range: {value!r}", own_checks[key][0])
    for key, (_, default) in fields.items():
        if default is inspect.Parameter.empty and key not in out:
            raise LearnerConfigError(f"{where}.{key}", "missing required key", describe(fields[key][0]))
    if dataclasses.is_dataclass(target):
        return dataclasses.replace(target() if isinstance(target, type) else target, **out)
    return out


def _coerce(value: Any, tp: Any, default: Any, checks: Any, where: str) -> Any:
    """`value` as type `tp` (TOML arrays become tuples where `tp` says so), or LearnerConfigError."""
    if dataclasses.is_dataclass(tp):
        return parse_config(default if dataclasses.is_dataclass(default) else tp, value, checks, where)
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    wrong = LearnerConfigError(where, f"expected {describe(tp)}, got {value!r}", describe(tp))
    if origin in (types.UnionType, typing.Union):  # `X | None`: TOML has no null, so X
        return _coerce(value, next(a for a in args if a is not type(None)), default, checks, where)
    if tp is Any:
        return value
    if tp is bool or tp is str:
        if not isinstance(value, tp):
            raise wrong
        return value
    if tp is int or tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float) or tp is int and not isinstance(value, int):
            raise wrong
        return tp(value)
    if origin in (tuple, list):
        if not isinstance(value, list | tuple):
            raise wrong
        if origin is list or args[-1:] == (Ellipsis,):
            element_types = [args[0]] * len(value)
        elif len(args) == len(value):
            element_types = list(args)
        else:
            raise wrong
        return origin(
            _coerce(v, t, None, checks, f"{where}[{i}]")
            for i, (v, t) in enumerate(zip(value, element_types, strict=True))
        )
    if origin in (dict, Mapping):
        if not isinstance(value, Mapping):
            raise wrong
        return {k: _coerce(v, args[1], None, checks, f"{where}.{k}") for k, v in value.items()}
    raise TypeError(f"{where}: config type {tp!r} has no parser")  # a config field this module cannot read


def describe(tp: Any) -> str:
    """A config type in words, as the docs and errors say it."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if dataclasses.is_dataclass(tp):
        return f"a table of {', '.join(f.name for f in dataclasses.fields(tp))}"
    if origin in (types.UnionType, typing.Union):
        return describe(next(a for a in args if a is not type(None)))
    simple = {bool: "true or false", int: "an integer", float: "a number", str: "a string", Any: "any value"}
    if tp in simple:
        return simple[tp]
    if origin is list or origin is tuple and args[-1:] == (Ellipsis,):
        return f"an array of ({describe(args[0])})"
    if origin is tuple:
        return f"an array [{', '.join(describe(a) for a in args)}]"
    if origin in (dict, Mapping):
        return f"a table of ({describe(args[1])})"
    return str(tp)
