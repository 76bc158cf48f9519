"""Manifest layout benchmark: schema version 1 against version 2 on 1M rows, in the same run.

Version 1 is what datacur wrote before: [x, y] points (checkpoints, target_point, ...) as float64,
zstd. Version 2 (datacur.manifest.ManifestWriter): the points as float32, zstd. A third row is
version 2's rows with every float column byte-stream-split encoded, the layout version 2 did not
take (smaller, but polars decodes it slower). The rows are bench/run.py's dataset (--frames,
default 50,000) indexed once and tiled with renamed routes to 1M rows; version 1's points are the
float64 values of the measurements files, read again (what the version 1 index stored), version
2's the index's own. Prints per layout the file size, the bytes of the checkpoints column, read
times (warm page cache, best of 5, the layouts interleaved): the whole file with
pyarrow.parquet.read_table and with polars.read_parquet, the checkpoints column alone (pyarrow),
the columns `datacur filter` decides on (polars); the write time (best of --repeat); each row's
ratio to version 1; and how many label-change decisions float32 moves on the dataset's frames.
Usage:
    python bench/layout.py [--frames 50000] [--repeat 3]
"""

from __future__ import annotations

import gzip
import json
import multiprocessing
import os
import time
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor
from functools import partial
from pathlib import Path
from typing import Any

import polars as pl
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
from run import OUT, bench_arguments, make_dataset

from datacur.filters.label_change import label_change_mask
from datacur.indexing import index_dataset
from datacur.manifest import POINT_V1, ManifestWriter, path_expr, read_metadata

ROWS = 1_000_000
READS = 5
#: The point columns and their measurement keys.
POINT_KEYS = {
    "checkpoints": "route",
    **{name: name for name in ("target_point", "target_point_next", "aim_wp")},
}


def file_points(paths: list[str | None]) -> list[dict[str, Any]]:
    """The point values of each measurements file (an empty dict for a row without one)."""
    values: list[dict[str, Any]] = []
    for path in paths:
        if path is None:
            values.append({})
            continue
        with gzip.open(path) as file:
            document = json.load(file)
        values.append({column: document.get(key) for column, key in POINT_KEYS.items()})
    return values


def version_1_points(manifest: Path, table: pa.Table) -> pa.Table:
    """`table` (the version 2 index of the dataset) with its point columns as version 1 stored them:
    the files' float64 values, null where the index has null."""
    frame = pl.from_arrow(table.select(["measurements_path", "valid"]))
    assert isinstance(frame, pl.DataFrame)
    paths = frame.select(
        pl.when(pl.col("valid")).then(path_expr("measurements_path", read_metadata(manifest)))
    ).to_series()
    chunks = [paths[start : start + 2_000].to_list() for start in range(0, len(paths), 2_000)]
    with ProcessPoolExecutor(os.cpu_count(), mp_context=multiprocessing.get_context("spawn")) as pool:
        values = [row for chunk in pool.map(file_points, chunks) for row in chunk]
    for column in POINT_KEYS:
        present = table[column].is_valid().to_pylist()
        arrow_type = pa.list_(POINT_V1) if column == "checkpoints" else POINT_V1
        array = pa.array(
            [row[column] if keep else None for row, keep in zip(values, present, strict=True)], arrow_type
        )
        table = table.set_column(table.schema.get_field_index(column), column, array)
    return table


def tiled(table: pa.Table, rows: int) -> pa.Table:
    """`table` repeated (routes renamed `<route>_copy<k>`) to about `rows` rows."""
    index = table.schema.get_field_index("route")
    copies = [
        table.set_column(index, "route", pc.binary_join_element_wise(table["route"], f"_copy{k}", ""))
        for k in range(max(1, rows // table.num_rows))
    ]
    return pa.concat_tables(copies).combine_chunks()


def _leaves(path: str, arrow_type: pa.DataType) -> Iterable[tuple[str, pa.DataType]]:
    """(Parquet column path, Arrow type) of each leaf column under `path` (lists as `.list.element`,
    struct fields as `.name`, as pyarrow writes nested columns)."""
    if (
        pa.types.is_list(arrow_type)
        or pa.types.is_large_list(arrow_type)
        or pa.types.is_fixed_size_list(arrow_type)
    ):
        yield from _leaves(f"{path}.list.element", arrow_type.value_type)
    elif pa.types.is_struct(arrow_type):
        for child in arrow_type:
            yield from _leaves(f"{path}.{child.name}", child.type)
    elif pa.types.is_map(arrow_type):
        yield from _leaves(f"{path}.key_value.key", arrow_type.key_type)
        yield from _leaves(f"{path}.key_value.value", arrow_type.item_type)
    else:
        yield path, arrow_type


def float_leaf_paths(schema: pa.Schema) -> list[str]:
    """The Parquet paths of every float32 / float64 leaf column of `schema`, nested ones included
    (`checkpoints.list.element.list.element`): what `use_byte_stream_split` takes."""
    return [
        path
        for field in schema
        for path, arrow_type in _leaves(field.name, field.type)
        if pa.types.is_float32(arrow_type) or pa.types.is_float64(arrow_type)
    ]


def write_plain(
    table: pa.Table, path: Path, metadata: dict[str, Any], byte_stream_split: bool = False
) -> None:
    """As datacur's ManifestWriter wrote before version 2: zstd, dictionaries for strings, integers
    and flags except the paths, 20k-row row groups; `byte_stream_split`: every float column so."""
    dictionary = [
        f.name
        for f in table.schema
        if not f.name.endswith("_path")
        and (pa.types.is_string(f.type) or pa.types.is_integer(f.type) or pa.types.is_boolean(f.type))
    ]
    document = json.dumps(metadata).encode()
    with pq.ParquetWriter(
        path,
        table.schema.with_metadata({b"datacur": document}),
        compression="zstd",
        use_dictionary=dictionary,
        use_byte_stream_split=float_leaf_paths(table.schema) if byte_stream_split else False,
    ) as writer:
        writer.write_table(table, 20_000)


def write_version_2(table: pa.Table, path: Path, metadata: dict[str, Any]) -> None:
    with ManifestWriter(path, table.schema) as writer:
        writer.write(table)
        writer.metadata = metadata


def timed(function: Callable[..., object], *args: object) -> float:
    started = time.perf_counter()
    function(*args)
    return time.perf_counter() - started


#: The columns `datacur filter` (paper recipe) loads to decide, read with polars.
FILTER_VIEW = ["root", "route", "frame", "valid", "target_speed", "brake", "checkpoints", "route_status"]
FILTER_VIEW += ["route_score", "num_infractions", "infractions_min_speed_infractions"]

#: What is timed on each file (reads of the whole file, of checkpoints alone, of what the filter reads).
READERS: dict[str, Callable[[Path], object]] = {
    "pyarrow read s": lambda path: pq.read_table(path),
    "polars read s": lambda path: pl.read_parquet(path),
    "checkpoints read s": lambda path: pq.read_table(path, columns=["checkpoints"]),
    "filter view read s": lambda path: pl.read_parquet(path, columns=FILTER_VIEW),
}


def checkpoints_bytes(path: Path) -> int:
    parquet = pq.ParquetFile(path).metadata
    return sum(
        parquet.row_group(g).column(c).total_compressed_size
        for g in range(parquet.num_row_groups)
        for c in range(parquet.num_columns)
        if parquet.row_group(g).column(c).path_in_schema.startswith("checkpoints.")
    )


def main() -> None:
    args = bench_arguments(__doc__)
    OUT.mkdir(exist_ok=True)
    root = make_dataset(args.frames)
    source = OUT / "layout-index.parquet"
    index_dataset([root], source)
    metadata = read_metadata(source)
    new = pq.read_table(source)
    old = version_1_points(source, new)
    old_frame, new_frame = pl.from_arrow(old), pl.from_arrow(new)
    assert isinstance(old_frame, pl.DataFrame) and isinstance(new_frame, pl.DataFrame)
    moved = int((label_change_mask(old_frame) != label_change_mask(new_frame)).sum())
    changes = int(label_change_mask(old_frame).sum())
    del old_frame, new_frame
    layouts: list[tuple[str, pa.Table, Callable[..., None], dict[str, Any]]] = [
        ("version 1: float64 points, zstd", old, write_plain, {**metadata, "schema_version": 1}),
        ("version 2: float32 points, zstd", new, write_version_2, metadata),
        (
            "not taken: float32 points, zstd + byte-stream-split",
            new,
            partial(write_plain, byte_stream_split=True),
            metadata,
        ),
    ]
    results: list[dict[str, Any]] = []
    for number, (name, base, write, document) in enumerate(layouts):
        table = tiled(base, ROWS)
        path = OUT / f"layout-{number}.parquet"
        path.unlink(missing_ok=True)
        seconds = min(timed(write, table, path, document) for _ in range(args.repeat))
        rows = table.num_rows
        del table
        results.append(
            {
                "layout": name,
                "path": path,
                "file MB": path.stat().st_size / 1e6,
                "checkpoints MB": checkpoints_bytes(path) / 1e6,
                "write s": seconds,
            }
        )
    for _ in range(READS):  # interleaved, so drifting machine load hits every layout alike
        for reader, read in READERS.items():
            for result in results:
                seconds = timed(read, result["path"])
                result[reader] = min(result.get(reader, seconds), seconds)
    print(
        f"manifest layout, {rows:,} rows ({new.num_rows:,} indexed frames of {root.name} x {rows // new.num_rows}), "
        f"{os.cpu_count()} cores; reads best of {READS} (warm page cache), writes best of {args.repeat}:"
    )
    keys = ["file MB", "checkpoints MB", *READERS, "write s"]
    width = max(len(r["layout"]) for r in results)
    print(f"| {'layout':{width}} | " + " | ".join(keys) + " |")
    print(f"|{'-' * (width + 2)}|" + "|".join("-" * (len(k) + 2) for k in keys) + "|")
    for number, result in enumerate(results):
        cells = [f"{result[k]:{len(k)}.{1 if k.endswith('MB') else 2}f}" for k in keys]
        print(f"| {result['layout']:{width}} | " + " | ".join(cells) + " |")
        if number:
            ratios = [f"{result[k] / results[0][k]:{len(k) - 1}.2f}x" for k in keys]
            print(f"| {'  (the row above / version 1)':{width}} | " + " | ".join(ratios) + " |")
    print(
        f"label-change decisions on the {new.num_rows:,} indexed frames: {changes:,} label changes with "
        f"float64 points, {moved:,} decisions moved by float32"
    )


if __name__ == "__main__":
    main()
