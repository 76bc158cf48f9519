"""Built-in filters, one module per plugin, each registered in the `datacur.filters` entry-point group.

The protocol (`Filter`, `Param`, `FilterResult`) is in datacur.filters.base; the chain that runs
filters is datacur.filtering. Load filters by name with datacur.plugins.load_plugin.
"""
