"""A Parquet file's footer read in plain Python: its key-value metadata and its schema's bytes.

`datacur index` decides whether anything changed since its manifest was written before it imports
pyarrow: with numpy, its import was about half of a re-index that changes nothing (0.40 -> 0.19 s
on the 50k-frame bench set, docs/performance.md).
That needs two things of the manifest's footer: the `datacur` metadata, and whether its columns are
still those it was written with. The footer is a Thrift FileMetaData in the compact protocol
(parquet.thrift in apache/parquet-format); this module walks it, keeps field 5 (key_value_metadata)
and the bytes of field 2 (the schema elements: every column's name, type and nesting), and skips the
rest (the row groups' column chunks and statistics) without building objects for them.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import dataclass

MAGIC = b"PAR1"
#: A footer written with Parquet modular encryption ends with this instead; it cannot be read here.
ENCRYPTED_MAGIC = b"PARE"

# Thrift compact protocol type ids (the low nibble of a field header, or of a list header).
_TRUE, _FALSE, _BYTE, _I16, _I32, _I64, _DOUBLE, _BINARY, _LIST, _SET, _MAP, _STRUCT = range(1, 13)
_VARINTS = frozenset({_I16, _I32, _I64})
_SCHEMA_FIELD = 2
_KEY_VALUE_FIELD = 5


class FooterError(ValueError):
    """The file is not a Parquet file this reader understands (no magic, a truncated or encrypted footer)."""


@dataclass(frozen=True)
class Footer:
    """What `read_footer` keeps of a Parquet footer."""

    #: The file's key-value metadata (e.g. b"datacur", b"ARROW:schema"); a key without a value maps to b"".
    key_value: dict[bytes, bytes]
    #: A digest of the serialized schema elements: equal for files whose columns, types and nesting
    #: are equal when written by the same Parquet writer (`schema_digest` of an empty file of them).
    schema_digest: str


def read_footer(path: str | os.PathLike[str]) -> Footer:
    """The footer of the Parquet file at `path`; FooterError if it is not one, OSError if unreadable."""
    with open(path, "rb") as file:
        size = file.seek(0, os.SEEK_END)
        if size < 12:
            raise FooterError("too short for a Parquet file")
        file.seek(size - 8)
        tail = file.read(8)
        length = int.from_bytes(tail[:4], "little")
        if tail[4:] == ENCRYPTED_MAGIC:
            raise FooterError("its footer is encrypted")
        if tail[4:] != MAGIC:
            raise FooterError("no Parquet magic bytes at its end")
        if length > size - 12:
            raise FooterError(f"footer length {length:,} past the file's start")
        file.seek(size - 8 - length)
        data = file.read(length)
    if len(data) != length:
        raise FooterError("truncated footer")
    return parse_footer(data)


def parse_footer(data: bytes) -> Footer:
    """The Footer of a serialized FileMetaData (the `length` bytes before a file's last 8)."""
    reader = _Reader(data)
    key_value: dict[bytes, bytes] = {}
    schema = b""
    try:
        field = 0
        while True:
            header = reader.byte()
            kind = header & 0x0F
            if kind == 0:  # STOP: the end of FileMetaData
                break
            delta = header >> 4
            field = field + delta if delta else reader.zigzag()
            if field == _SCHEMA_FIELD and kind == _LIST:
                start = reader.position
                reader.skip(kind)
                schema = data[start : reader.position]
            elif field == _KEY_VALUE_FIELD and kind == _LIST:
                key_value = reader.key_values()
            else:
                reader.skip(kind)
    except IndexError:
        raise FooterError("truncated footer") from None
    except RecursionError:  # structs nested thousands deep: damaged bytes, not a writer's footer
        raise FooterError("malformed footer") from None
    if not schema:
        raise FooterError("its footer has no schema")
    return Footer(key_value, hashlib.blake2b(schema, digest_size=16).hexdigest())


class _Reader:
    """A cursor over Thrift compact protocol bytes; IndexError when it runs past their end."""

    def __init__(self, data: bytes) -> None:
        self.data = data
        self.position = 0

    def byte(self) -> int:
        value = self.data[self.position]
        self.position += 1
        return value

    def varint(self) -> int:
        value, self.position = _varint(self.data, self.position)
        return value

    def zigzag(self) -> int:
        value = self.varint()
        return (value >> 1) ^ -(value & 1)

    def binary(self) -> bytes:
        length = self.varint()
        end = self.position + length
        if end > len(self.data):
            raise IndexError
        value = self.data[self.position : end]
        self.position = end
        return value

    def list_header(self) -> tuple[int, int]:
        """(element type, element count) of a list or set."""
        header = self.byte()
        count = header >> 4
        return header & 0x0F, self.varint() if count == 15 else count

    def skip(self, kind: int) -> None:
        """Move past one value of type `kind`."""
        self.position = _skip(self.data, self.position, kind)
        if self.position > len(self.data):
            raise IndexError

    def key_values(self) -> dict[bytes, bytes]:
        """A list<KeyValue> (field 1: key, field 2: value, both binary)."""
        element, count = self.list_header()
        if element != _STRUCT:
            raise FooterError("malformed key-value metadata in the footer")
        pairs: dict[bytes, bytes] = {}
        for _ in range(count):
            key, value, field = b"", b"", 0
            while True:
                header = self.byte()
                kind = header & 0x0F
                if kind == 0:
                    break
                delta = header >> 4
                field = field + delta if delta else self.zigzag()
                if field in (1, 2) and kind == _BINARY:
                    if field == 1:
                        key = self.binary()
                    else:
                        value = self.binary()
                else:
                    self.skip(kind)
            pairs[key] = value
        return pairs


def _varint_end(data: bytes, position: int) -> int:
    """The position after the varint at `position`."""
    while data[position] & 0x80:
        position += 1
    return position + 1


def _varint(data: bytes, position: int) -> tuple[int, int]:
    """(value, the position after it) of the unsigned varint at `position`."""
    value = shift = 0
    while True:
        byte = data[position]
        position += 1
        value |= (byte & 0x7F) << shift
        if byte < 0x80:
            return value, position
        shift += 7


def _skip(data: bytes, position: int, kind: int) -> int:
    """The position after the value of type `kind` at `position` (IndexError past the end).

    The row groups (every column chunk's metadata and statistics) are most of a footer, and all of
    it is skipped: the loop over a struct's fields handles the scalar types inline.
    """
    if kind == _STRUCT:
        while True:
            header = data[position]
            position += 1
            field_kind = header & 0x0F
            if field_kind == 0:
                return position
            if header < 0x10:  # a long-form field id (a zigzag varint) follows
                position = _varint_end(data, position)
            if field_kind in _VARINTS:
                position = _varint_end(data, position)
            elif field_kind == _BINARY:
                length, position = _varint(data, position)
                position += length
            elif field_kind > _FALSE:
                position = _skip(data, position, field_kind)
    if kind in (_TRUE, _FALSE):  # a boolean field's value is its type
        return position
    if kind == _BYTE:
        return position + 1
    if kind in _VARINTS:
        return _varint_end(data, position)
    if kind == _DOUBLE:
        return position + 8
    if kind == _BINARY:
        length, position = _varint(data, position)
        return position + length
    if kind in (_LIST, _SET):
        header = data[position]
        element, count = header & 0x0F, header >> 4
        position += 1
        if count == 15:
            count, position = _varint(data, position)
        if element in (_TRUE, _FALSE, _BYTE):  # in a list a boolean takes one byte
            return position + count
        if element == _DOUBLE:
            return position + 8 * count
        for _ in range(count):
            position = _skip(data, position, element)
        return position
    if kind == _MAP:
        count, position = _varint(data, position)
        if count:
            types = data[position]
            position += 1
            for _ in range(count):
                position = _skip(data, position, types >> 4)
                position = _skip(data, position, types & 0x0F)
        return position
    raise FooterError(f"unknown Thrift type {kind} in the footer")
