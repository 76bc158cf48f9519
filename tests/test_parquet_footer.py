"""datacur.parquet_footer reads a Parquet footer's key-value metadata exactly as pyarrow does, and
its schema digest tells apart files whose columns differ, from the footer alone."""

import contextlib
import io

import polars as pl
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from datacur.manifest import SCHEMA_DIGEST_KEY, ManifestWriter, schema_digest
from datacur.parquet_footer import FooterError, parse_footer, read_footer


def table(rows: int = 50) -> pa.Table:
    return pa.table(
        {
            "frame": pa.array(range(rows), pa.int64()),
            "valid": pa.array([i % 3 != 0 for i in range(rows)]),
            "speed": pa.array([i * 0.5 if i % 7 else None for i in range(rows)], pa.float64()),
            "route": pa.array([f"S/Town12_Rep0_{i // 10}" for i in range(rows)]),
            "checkpoints": pa.array(
                [[[float(i), 1.0]] * (i % 4) for i in range(rows)], pa.list_(pa.list_(pa.float32(), 2))
            ),
            "point": pa.array([[1.0, float(i)] for i in range(rows)], pa.list_(pa.float32(), 2)),
            "kind": pa.array(["a", "b", None, "c", "a"] * (rows // 5), pa.string()).dictionary_encode(),
        }
    )


def same_as_pyarrow(path) -> None:
    assert read_footer(path).key_value == (pq.read_metadata(path).metadata or {})


def test_key_value_metadata_as_pyarrow_reads_it(tmp_path):
    path = tmp_path / "t.parquet"
    metadata = {b"datacur": b'{"a": 1}', b"empty": b"", b"\xff\x00binary": bytes(range(256)) * 40}
    pq.write_table(table().replace_schema_metadata(metadata), path, row_group_size=7)
    same_as_pyarrow(path)
    assert read_footer(path).key_value[b"\xff\x00binary"] == bytes(range(256)) * 40


@settings(max_examples=25, deadline=None)
@given(
    rows=st.integers(0, 120),
    group=st.integers(1, 50),
    statistics=st.booleans(),
    dictionary=st.booleans(),
    compression=st.sampled_from(["zstd", "snappy", "none"]),
    value=st.binary(max_size=300),
)
def test_any_pyarrow_layout(tmp_path_factory, rows, group, statistics, dictionary, compression, value):
    path = tmp_path_factory.mktemp("footer") / "t.parquet"
    data = table(rows - rows % 5).replace_schema_metadata({b"k": value})
    pq.write_table(
        data,
        path,
        row_group_size=group,
        write_statistics=statistics,
        use_dictionary=dictionary,
        compression=compression,
    )
    same_as_pyarrow(path)


def test_polars_written_files(tmp_path):
    path = tmp_path / "p.parquet"
    pl.from_arrow(table()).write_parquet(path, row_group_size=9, statistics=True)
    same_as_pyarrow(path)
    pl.DataFrame({"x": []}, schema={"x": pl.Float64}).write_parquet(path)  # no rows, no row groups
    same_as_pyarrow(path)


def test_datacur_manifests_of_both_writers(tmp_path, make_dataset):
    from datacur.filtering import filter_manifest_file
    from datacur.indexing import index_dataset

    indexed = tmp_path / "m.parquet"
    index_dataset([make_dataset(routes=3)], indexed, workers=1)
    filtered = filter_manifest_file(indexed, tmp_path / "f.parquet").path  # polars' sink
    for path in (indexed, filtered):
        same_as_pyarrow(path)
        assert b"datacur" in read_footer(path).key_value


def test_the_schema_digest_follows_the_columns_not_the_rows(tmp_path):
    one, two, other = tmp_path / "1.parquet", tmp_path / "2.parquet", tmp_path / "3.parquet"
    pq.write_table(table(50), one)
    pq.write_table(table(100), two, row_group_size=10)
    pq.write_table(table(50).drop_columns(["speed"]), other)
    assert read_footer(one).schema_digest == read_footer(two).schema_digest
    assert read_footer(one).schema_digest != read_footer(other).schema_digest
    pq.write_table(table(50).cast(table().schema.set(2, pa.field("speed", pa.float32()))), other)
    assert read_footer(one).schema_digest != read_footer(other).schema_digest


def test_manifest_writer_records_the_digest_it_writes(tmp_path):
    path = tmp_path / "m.parquet"
    data = table().cast(table().schema.set(6, pa.field("kind", pa.string())))
    with ManifestWriter(path, data.schema) as writer:
        writer.write(data)
        writer.metadata = {"schema_version": 2, "lineage": [], "routes": []}
    footer = read_footer(path)
    assert footer.key_value[SCHEMA_DIGEST_KEY] == footer.schema_digest.encode()
    assert schema_digest(data.schema) == footer.schema_digest


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (b"", "too short"),
        (b"not a parquet file at all", "no Parquet magic"),
        (b"PAR1" + b"\x00" * 20 + (5).to_bytes(4, "little") + b"PARE", "encrypted"),
        (b"PAR1" + b"\x00" * 4 + (10**6).to_bytes(4, "little") + b"PAR1", "past the file's start"),
    ],
)
def test_not_a_parquet_file(tmp_path, content, message):
    path = tmp_path / "bad.parquet"
    path.write_bytes(content)
    with pytest.raises(FooterError, match=message):
        read_footer(path)


def test_a_cut_or_damaged_footer_is_an_error_not_a_crash(tmp_path):
    buffer = io.BytesIO()
    pq.write_table(table(), buffer, row_group_size=10)
    data = buffer.getvalue()
    length = int.from_bytes(data[-8:-4], "little")
    footer = data[-8 - length : -8]
    parse_footer(footer)  # the whole footer reads
    for cut in range(0, length, max(1, length // 40)):
        with pytest.raises(FooterError):
            parse_footer(footer[:cut])
    for position in range(0, length, max(1, length // 60)):
        damaged = bytearray(footer)
        damaged[position] ^= 0xFF
        # a damaged footer may also read (a changed value): it must not raise anything else
        with contextlib.suppress(FooterError):
            parse_footer(bytes(damaged))
