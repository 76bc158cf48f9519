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


def damaged_parquet(subject: str, error: Exception) -> ManifestError:
    """The error for Parquet data whose footer reads but whose pages do not (a decoding error of
    polars or pyarrow): `subject` names what cannot be read (a manifest's rows, when the caller
    knows the file; else "a Parquet file")."""
    reason = str(error).splitlines()[0] if str(error) else type(error).__name__
    return ManifestError(
        f"{subject} cannot be read ({reason}); the file is damaged: "
        "re-create it (datacur index, or the command that wrote it)"
    )
