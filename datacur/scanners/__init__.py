"""Scanners turn raw route folders into manifest rows. One module per format, registered as an
entry point in the `datacur.scanners` group (see docs/plugins.md)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

from datacur.params import Param

if TYPE_CHECKING:  # route discovery and fingerprints (a re-index that changes nothing) run without pyarrow
    import pyarrow as pa


@dataclass
class RouteScan:
    """What a scanner read from one route folder: its frame rows and its entry of the routes table."""

    table: pa.Table
    info: dict[str, Any] = field(default_factory=dict)


@runtime_checkable
class Scanner(Protocol):
    """The interface of a scanner plugin. Instances must be picklable (they run in worker processes).

    `params` declares the scanner's parameters like a filter's or an analyzer's (datacur.params);
    a class that subclasses `Scanner` inherits the empty default. No built-in scanner has any yet,
    and `datacur index` does not pass any: the declaration is there so that a scanner that needs
    options (an HDF5 layout, a Roach dataset) declares them the one way datacur knows.

    A scanner may also have `scan_routes(routes) -> list[RouteScan]`, `scan_route` of each
    (root, route folder) pair at once (docs/plugins.md); index workers call it for a batch of
    routes when it is there (the PDM-Lite scanner builds one table for several short routes).
    """

    name: str
    fps: float
    params: tuple[Param, ...] = ()

    def detect(self, root: Path) -> bool:
        """True when `root` looks like a dataset of this format (cheap: a few directory listings)."""

    def find_routes(self, root: Path) -> list[Path]:
        """Every route folder below `root`, at any depth, sorted; includes empty and unreadable ones."""

    def schema(self) -> pa.Schema:
        """The Arrow schema of the rows `scan_route` returns (the manifest's columns)."""

    def fingerprint(self, route_dir: Path) -> str:
        """A string that changes whenever a file of the route that the scan reads changes."""

    def scan_route(self, root: Path, route_dir: Path) -> RouteScan:
        """Read one route folder. Never raises for bad data: bad frames become invalid rows."""
