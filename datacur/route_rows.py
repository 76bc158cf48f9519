"""A manifest's rows by route: where each route's rows are, and reading them one row group at a time.

Manifests are written route by route, so a route's rows are contiguous. Re-indexing copies the rows
of unchanged routes from the previous manifest, and `datacur merge` interleaves the routes of its
shards; both read the rows through `RouteRows`, which holds one row group in memory, not the file.
"""

from __future__ import annotations

import os
from types import TracebackType

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

#: A route's key: (root, route) as the manifest writes them.
RouteKey = tuple[str, str]


class RouteRows:
    """The rows of each route of a manifest, read lazily; use as a context manager (closes the file).

    `slices` maps each (root, route) to its (offset, length) row range; only the `root` and `route`
    columns are read to find them. `take(key)` reads the row groups holding the route's rows,
    keeping the last one: routes asked for in file order read each row group once.
    """

    def __init__(self, path: str | os.PathLike[str]) -> None:
        self.file = pq.ParquetFile(path)
        metadata = self.file.metadata
        sizes = [metadata.row_group(i).num_rows for i in range(metadata.num_row_groups)]
        self._group_starts = np.concatenate([[0], np.cumsum(sizes, dtype=np.int64)])
        self._cached: tuple[int, pa.Table] | None = None
        self.slices = _route_slices(self.file)

    @property
    def num_rows(self) -> int:
        return int(self.file.metadata.num_rows)

    def take(self, key: RouteKey) -> list[pa.Table]:
        """The rows of route `key` (one table per row group it spans; [] for a route without rows)."""
        start, length = self.slices.get(key, (0, 0))
        pieces = []
        group = int(np.searchsorted(self._group_starts, start, side="right")) - 1
        while length > 0:
            table = self._group(group)
            offset = start - int(self._group_starts[group])
            count = min(length, table.num_rows - offset)
            pieces.append(table.slice(offset, count))
            start, length, group = start + count, length - count, group + 1
        return pieces

    def _group(self, index: int) -> pa.Table:
        if self._cached is None or self._cached[0] != index:
            self._cached = (index, self.file.read_row_group(index))
        return self._cached[1]

    def close(self) -> None:
        self._cached = None
        self.file.close()

    def __enter__(self) -> RouteRows:
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


def _route_slices(file: pq.ParquetFile) -> dict[RouteKey, tuple[int, int]]:
    """Per (root, route), its (offset, length) row range: where the key changes from row to row."""
    import pyarrow.compute as pc  # here: ~65 ms of imports a fresh index (nothing to reuse) never needs

    table = file.read(columns=["root", "route"])
    count = table.num_rows
    if count == 0:
        return {}
    roots, routes = (table[name].combine_chunks() for name in ("root", "route"))
    if pa.types.is_dictionary(roots.type):
        roots, routes = roots.dictionary_decode(), routes.dictionary_decode()
    changed = pc.or_(
        pc.not_equal(routes.slice(1), routes.slice(0, count - 1)),
        pc.not_equal(roots.slice(1), roots.slice(0, count - 1)),
    )
    starts = np.concatenate([[0], np.flatnonzero(changed.to_numpy(zero_copy_only=False)) + 1])
    lengths = np.diff(np.append(starts, count))
    keys = zip(roots.take(starts).to_pylist(), routes.take(starts).to_pylist(), strict=True)
    return {key: (int(s), int(n)) for key, s, n in zip(keys, starts, lengths, strict=True)}
