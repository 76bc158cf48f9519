"""One plugin path for built-ins and third parties: Python entry points.

A plugin is an object registered under one of the groups below in a package's metadata, e.g. in
pyproject.toml::

    [project.entry-points."datacur.filters"]
    my-filter = "my_package.filters:MyFilter"

datacur's own scanners, filters and analyzers are registered exactly this way.
"""

from __future__ import annotations

import difflib
from functools import cache
from importlib.metadata import EntryPoint, entry_points
from typing import Any

from datacur.errors import PluginError

SCANNERS = "datacur.scanners"
FILTERS = "datacur.filters"
ANALYZERS = "datacur.analyzers"

_KIND = {SCANNERS: "scanner", FILTERS: "filter", ANALYZERS: "analyzer"}


@cache
def _entry_points(group: str) -> dict[str, EntryPoint]:
    return {ep.name: ep for ep in entry_points(group=group)}


def plugin_names(group: str) -> list[str]:
    """Sorted names of the plugins registered in `group`."""
    return sorted(_entry_points(group))


def load_plugin(group: str, name: str) -> Any:
    """The plugin object registered as `name` in `group`; unknown names get a did-you-mean.

    Typed `Any`: an entry point can name any object, and the caller uses it through the protocol of
    its group (`Scanner`, `Filter`, `Analyzer`).
    """
    found = _entry_points(group)
    if name not in found:
        raise PluginError(unknown_plugin_message(group, name))
    try:
        return found[name].load()
    except Exception as error:  # a broken third-party plugin must not look like a datacur crash
        raise PluginError(f"{_KIND.get(group, 'plugin')} {name!r} failed to load: {error}") from error


def unknown_plugin_message(group: str, name: str) -> str:
    """`unknown filter 'x'` plus the closest known name and the full list."""
    known = plugin_names(group)
    kind = _KIND.get(group, "plugin")
    close = difflib.get_close_matches(name, known, n=1)
    hint = f" Did you mean {close[0]!r}?" if close else ""
    listing = ", ".join(known) if known else "none installed"
    return f"unknown {kind} {name!r}.{hint} Known {kind}s: {listing}."
