"""datacur.plugins: every extension point listed, each plugin loaded as its group's type."""

import pytest

from datacur import plugins
from datacur.analyzers.base import Analyzer
from datacur.filters.base import Filter
from datacur.scanners import Scanner

GROUPS = {plugins.SCANNERS: Scanner, plugins.FILTERS: Filter, plugins.ANALYZERS: Analyzer}


@pytest.mark.parametrize("group", GROUPS)
def test_every_built_in_loads_as_its_groups_type(group):
    names = plugins.plugin_names(group)
    assert names
    for name in names:
        plugin = plugins.load_plugin(group, name)
        assert isinstance(plugin, GROUPS[group]) and plugin.name == name
        assert all(param.help for param in plugin.params)


def test_extension_points_and_reexported_types():
    assert set(plugins.EXTENSION_POINTS) == set(GROUPS)
    assert plugins.Filter is Filter and plugins.Analyzer is Analyzer and plugins.Scanner is Scanner
    for name in plugins._API:
        assert getattr(plugins, name) is not None
    with pytest.raises(AttributeError):
        plugins.Nothing  # noqa: B018


def test_built_in_scanners_with_parameters_can_be_configured():
    """`datacur index --format NAME:k=v` passes parameters through `configure` (datacur.indexing)."""
    for name in plugins.plugin_names(plugins.SCANNERS):
        scanner = plugins.load_plugin(plugins.SCANNERS, name)
        assert scanner.params == () or callable(getattr(scanner, "configure", None)), name
