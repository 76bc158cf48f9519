"""One plugin path for built-ins and third parties: Python entry points, one group per extension point.

A plugin is an object registered under one of the groups below in a package's metadata, e.g. in
pyproject.toml::

    [project.entry-points."datacur.filters"]
    my-filter = "my_package.filters:FILTER"

datacur's own scanners, filters and analyzers are registered exactly this way. This module is the
one a plugin author imports: it lists every extension point (`EXTENSION_POINTS`) and re-exports
the types a plugin is built from, each declaring its parameters with `Param` (datacur.params).
`load_plugin` is typed per group and checks what it loads, so a third-party plugin is checked too.
"""

from __future__ import annotations

import importlib
from functools import cache
from importlib.metadata import EntryPoint, entry_points
from typing import TYPE_CHECKING, Any, Final, Literal, overload

from datacur._version import __version__
from datacur.errors import PluginError
from datacur.wording import did_you_mean

__all__ = [
    "ANALYZERS",
    "EXTENSION_POINTS",
    "FILTERS",
    "SCANNERS",
    "Analyzer",
    "Filter",
    "FilterResult",
    "LabelTable",
    "Param",
    "RouteScan",
    "Scanner",
    "load_plugin",
    "plugin_names",
    "unknown_plugin_message",
]

SCANNERS: Final = "datacur.scanners"
FILTERS: Final = "datacur.filters"
ANALYZERS: Final = "datacur.analyzers"

Group = Literal["datacur.scanners", "datacur.filters", "datacur.analyzers"]

#: Every extension point: group -> what a plugin of it is and does (one line each).
EXTENSION_POINTS: Final[dict[str, str]] = {
    SCANNERS: "a `Scanner` (protocol): reads one dataset layout's route folders into manifest rows "
    "(`datacur index --format NAME`)",
    FILTERS: "a `Filter`: decides per manifest row whether to keep it and why "
    "(`datacur filter --filter NAME[:key=value,...]`)",
    ANALYZERS: "an `Analyzer`: class statistics and weights over a `LabelTable`, optionally per-row "
    "columns (`datacur weights --analyzer NAME[:key=value,...]`)",
}

_KIND = {SCANNERS: "scanner", FILTERS: "filter", ANALYZERS: "analyzer"}

#: The plugin API's types -> the module defining each. Imported on use (like `datacur`'s API), so
#: loading a scanner does not import polars.
_API = {
    "Scanner": "datacur.scanners",
    "RouteScan": "datacur.scanners",
    "Filter": "datacur.filters.base",
    "FilterResult": "datacur.filters.base",
    "Analyzer": "datacur.analyzers.base",
    "LabelTable": "datacur.class_weights",
    "Param": "datacur.params",
}
#: The type each group's plugins are.
_TYPE = {SCANNERS: "Scanner", FILTERS: "Filter", ANALYZERS: "Analyzer"}

if TYPE_CHECKING:  # the real types for type checkers; at run time `__getattr__` imports on use
    from datacur.analyzers.base import Analyzer as Analyzer
    from datacur.class_weights import LabelTable as LabelTable
    from datacur.filters.base import Filter as Filter
    from datacur.filters.base import FilterResult as FilterResult
    from datacur.params import Param as Param
    from datacur.scanners import RouteScan as RouteScan
    from datacur.scanners import Scanner as Scanner


def __getattr__(name: str) -> Any:
    if name in _API:
        return getattr(importlib.import_module(_API[name]), name)
    raise AttributeError(f"module 'datacur.plugins' has no attribute {name!r}")


@cache
def _entry_points(group: str) -> dict[str, EntryPoint]:
    return {ep.name: ep for ep in entry_points(group=group)}


def plugin_names(group: str) -> list[str]:
    """Sorted names of the plugins registered in `group`."""
    return sorted(_entry_points(group))


def plugin_version(group: str, name: str) -> str | None:
    """The version of the package that provides plugin `name` of `group`: datacur's own for the
    built-ins (read from no package metadata), None for an unknown name or one without a package."""
    entry = _entry_points(group).get(name)
    if entry is None:
        return None
    if entry.module.startswith("datacur."):
        return __version__
    return entry.dist.version if entry.dist is not None else None


def only_builtins(group: str) -> bool:
    """True when every plugin registered in `group` is datacur's own (defined in a `datacur.`
    module), i.e. no third-party plugin of that group can run in this process."""
    return all(ep.module.startswith("datacur.") for ep in _entry_points(group).values())


@overload
def load_plugin(group: Literal["datacur.scanners"], name: str) -> Scanner: ...
@overload
def load_plugin(group: Literal["datacur.filters"], name: str) -> Filter: ...
@overload
def load_plugin(group: Literal["datacur.analyzers"], name: str) -> Analyzer: ...
def load_plugin(group: Group, name: str) -> Scanner | Filter | Analyzer:
    """The plugin registered as `name` in `group`; unknown names get a did-you-mean.

    PluginError when it fails to load or is not what its group takes (a `Filter`, an `Analyzer`,
    an object with the `Scanner` protocol's attributes and methods).
    """
    found = _entry_points(group)
    kind = _KIND.get(group, "plugin")
    if name not in found:
        raise PluginError(unknown_plugin_message(group, name))
    try:
        plugin = found[name].load()
    except Exception as error:  # a broken third-party plugin must not look like a datacur crash
        raise PluginError(f"{kind} {name!r} failed to load: {error}") from error
    expected: type[Scanner | Filter | Analyzer] = __getattr__(_TYPE[group])
    if not isinstance(plugin, expected):
        raise PluginError(
            f"{kind} {name!r} ({found[name].value}) is a {type(plugin).__name__}, not a "
            f"{expected.__module__}.{expected.__name__}; see docs/plugins.md"
        )
    return plugin


def unknown_plugin_message(group: str, name: str) -> str:
    """`unknown filter 'x'` plus the closest known name and the full list."""
    known = plugin_names(group)
    kind = _KIND.get(group, "plugin")
    hint = did_you_mean(name, known)
    listing = ", ".join(known) if known else "none installed"
    return f"unknown {kind} {name!r}.{hint} Known {kind}s: {listing}."
