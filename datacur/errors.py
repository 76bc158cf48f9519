"""The one exception hierarchy. The CLI turns any of these into a one-line message and exit 1."""


class DatacurError(Exception):
    """Base of every error datacur raises on purpose; the message says what to do."""


class ManifestError(DatacurError):
    """A file is not a datacur manifest, has an unknown schema version, or lacks needed columns."""


class ScanError(DatacurError):
    """A dataset root cannot be indexed (nothing found, unknown format, unreadable)."""


class PluginError(DatacurError):
    """An unknown plugin name or a bad plugin parameter."""


class OutputError(DatacurError):
    """An output file cannot be written."""
