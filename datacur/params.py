"""Plugin parameters: one way to declare, parse and check them, for scanners, filters and analyzers.

A plugin declares a tuple of `Param`; a user writes `NAME:key=value,key=value` on the command line
(`--filter`, `--analyzer`, and a scanner's parameters in Python). `parse_spec` splits such a spec,
`parse_params` turns the raw strings (or typed values from Python) into checked, typed values over
the declared defaults. Every message names the plugin kind, the plugin and the parameter.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from datacur.errors import PluginError

#: Parameter kinds a plugin can declare.
KINDS = ("float", "int", "bool", "str", "list[str]", "list[int]", "list[float]")

_TRUE = frozenset({"true", "yes", "on", "1"})
_FALSE = frozenset({"false", "no", "off", "0"})


@dataclass(frozen=True)
class Param:
    """One typed plugin parameter.

    `minimum` / `maximum` are inclusive bounds (`maximum` is exclusive with `exclusive_maximum`);
    `choices` is a closed set of accepted values (for `str` parameters). Bounds and choices apply
    to each item of a list parameter.
    """

    name: str
    kind: str
    default: Any
    help: str = ""
    minimum: float | None = None
    maximum: float | None = None
    exclusive_maximum: bool = False
    choices: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"parameter {self.name!r}: kind {self.kind!r} is not one of {', '.join(KINDS)}")

    def describe_default(self) -> str:
        """The default as a user would type it (lists comma-separated, `none` when empty)."""
        if isinstance(self.default, list | tuple):
            return ",".join(map(str, self.default)) or "none"
        return str(self.default)

    def describe(self) -> str:
        """`name (kind, default D): help`, as `--list-filters` prints it."""
        return f"{self.name} ({self.kind}, default {self.describe_default()}): {self.help}"


def normalise_key(key: str) -> str:
    """Parameter keys accept `-` for `_` (`keep-random` is `keep_random`)."""
    return key.strip().replace("-", "_")


def defaults(params: Sequence[Param]) -> dict[str, Any]:
    """Each parameter's default value (lists copied)."""
    return {param.name: _copy(param.default) for param in params}


def parse_params(
    params: Sequence[Param], raw: Mapping[str, Any], label: str, kind: str = "plugin"
) -> dict[str, Any]:
    """Typed values for every parameter: `raw` (strings or typed values) over the defaults.

    PluginError for unknown keys and bad values, naming the plugin (`kind` `label`) and its keys.
    """
    index = {param.name: param for param in params}
    values = defaults(params)
    for key, value in raw.items():
        name = normalise_key(key)
        if name not in index:
            known = ", ".join(index) if index else "none"
            raise PluginError(f"{kind} {label!r} has no parameter {key!r} (parameters: {known})")
        values[name] = coerce(index[name], value, f"{kind} {label!r}")
    return values


def _copy(value: Any) -> Any:
    return list(value) if isinstance(value, list | tuple) else value


def coerce(param: Param, value: Any, owner: str = "plugin") -> Any:
    """`value` (a string, a list of strings from a spec, or a typed value) as `param`'s type, checked.

    `owner` names the plugin in messages (`filter 'towns'`).
    """
    where = f"{owner} parameter {param.name}"
    if param.kind.startswith("list["):
        items = value.split(",") if isinstance(value, str) else value
        if not isinstance(items, list | tuple):
            raise PluginError(f"{where}: expected a list, got {value!r}")
        if any(isinstance(item, str) and not item.strip() for item in items):
            raise PluginError(f"{where}: empty list item in {value!r}")
        return [_checked(param, _scalar(param.kind[5:-1], item, where), where) for item in items]
    if isinstance(value, list | tuple):
        if len(value) != 1:
            raise PluginError(f"{where}: expected one value, got {','.join(map(str, value))!r}")
        value = value[0]
    return _checked(param, _scalar(param.kind, value, where), where)


def _expected_range(param: Param) -> str:
    """`a number in [0, 1)`, `an integer >= 1`, ...: what a bounded parameter accepts."""
    what = "an integer" if param.kind.endswith("int") or param.kind.endswith("int]") else "a number"
    low, high = param.minimum, param.maximum
    close = ")" if param.exclusive_maximum else "]"
    if low is not None and high is not None:
        return f"{what} in [{low:g}, {high:g}{close}"
    if low is not None:
        return f"{what} >= {low:g}"
    return f"{what} {'<' if param.exclusive_maximum else '<='} {high:g}"


def _checked(param: Param, value: Any, where: str) -> Any:
    if param.choices is not None and value not in param.choices:
        raise PluginError(f"{where}: expected one of {', '.join(param.choices)}, got {value!r}")
    problem = None
    if param.minimum is not None and value < param.minimum:
        problem = f"below the minimum {param.minimum:g}"
    elif param.maximum is not None and value > param.maximum:
        problem = f"above the maximum {param.maximum:g}"
    elif param.maximum is not None and param.exclusive_maximum and value == param.maximum:
        problem = f"the maximum {param.maximum:g} is excluded"
    if problem is not None:
        raise PluginError(f"{where}: expected {_expected_range(param)}, got {value!r} ({problem})")
    return value


def _scalar(kind: str, value: Any, where: str) -> Any:
    if kind == "str":
        if not isinstance(value, str):
            raise PluginError(f"{where}: expected a string, got {value!r}")
        return value.strip()
    if kind == "bool":
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.strip().lower() in _TRUE | _FALSE:
            return value.strip().lower() in _TRUE
        raise PluginError(f"{where}: expected true or false, got {value!r}")
    if isinstance(value, bool):
        raise PluginError(f"{where}: expected a number, got {value!r}")
    if kind == "int":
        if isinstance(value, int):
            return value
        if isinstance(value, str):
            try:
                return int(value.strip())
            except ValueError:
                pass
        digits = re.fullmatch(r"[A-Za-z_]+(\d+)", value.strip()) if isinstance(value, str) else None
        hint = f" (did you mean {int(digits.group(1))}?)" if digits else ""  # val_towns=Town13: 13
        raise PluginError(f"{where}: expected an integer, got {value!r}{hint}")
    try:  # float
        number = float(value.strip()) if isinstance(value, str) else float(value)
    except (TypeError, ValueError):
        raise PluginError(f"{where}: expected a number, got {value!r}") from None
    if not math.isfinite(number):
        raise PluginError(f"{where}: expected a finite number, got {value!r}")
    return number


def parse_spec(spec: str, kind: str = "plugin") -> tuple[str, dict[str, str | list[str]]]:
    """`NAME[:key=value,...]` as (name, raw parameters); PluginError if malformed.

    A comma-separated item without `=` continues the previous key's value as a list:
    `towns:exclude=Town12,Town13` gives exclude=[Town12, Town13].
    """
    name, _, rest = spec.partition(":")
    name = name.strip()
    if not name:
        raise PluginError(f"bad {kind} spec {spec!r}: no name; expected NAME[:key=value,...]")
    raw: dict[str, list[str]] = {}
    key = None
    for item in rest.split(",") if rest.strip() else []:
        if "=" in item:
            key, _, value = item.partition("=")
            key = normalise_key(key)
            if not key:
                raise PluginError(f"bad {kind} spec {spec!r}: empty parameter name in {item!r}")
            if key in raw:
                raise PluginError(f"bad {kind} spec {spec!r}: parameter {key!r} given twice")
            raw[key] = [value.strip()]
        elif key is None or not item.strip():
            raise PluginError(
                f"bad {kind} spec {spec!r}: {item.strip()!r} is not key=value; "
                "expected key=value items after NAME:"
            )
        else:
            raw[key].append(item.strip())
    return name, {k: v[0] if len(v) == 1 else v for k, v in raw.items()}
