"""Reading small gzip-JSON files fast, turning every way they can be broken into an error kind.

The hot path of `datacur index`: one call per frame. It uses os.open/os.read (about 3x cheaper
than open() for a 1 KB file), ISA-L's gzip inflate (faster than zlib), and hands back the file's
size and mtime from fstat so that scanners can fingerprint a route without stat-ing it again.
"""

from __future__ import annotations

import os
import zlib
from collections.abc import Callable

import msgspec
import orjson
from isal import isal_zlib

GZIP_MAGIC = b"\x1f\x8b"


class FrameFileError(Exception):
    """A frame file could not be read; `kind` is a short word for the manifest's `error_kind`."""

    def __init__(self, kind: str, message: str):
        super().__init__(message)
        self.kind = kind


def read_file(path: str | os.PathLike) -> tuple[bytes, int, int]:
    """The bytes of a file, with its size and mtime (ns) as fstat saw them when it was opened."""
    fd = os.open(path, os.O_RDONLY)
    try:
        stat = os.fstat(fd)
        data = os.read(fd, stat.st_size + 1)  # one byte more than the size: a short read means EOF
        if len(data) > stat.st_size:  # the file grew since fstat
            chunks = [data]
            while chunk := os.read(fd, 1 << 20):
                chunks.append(chunk)
            data = b"".join(chunks)
    finally:
        os.close(fd)
    return data, stat.st_size, stat.st_mtime_ns


def gunzip(raw: bytes) -> bytes:
    """Decompress a whole gzip file; FrameFileError empty_file / bad_gzip / truncated_gzip."""
    if not raw:
        raise FrameFileError("empty_file", "empty file")
    try:
        return isal_zlib.decompress(raw, wbits=31)
    except isal_zlib.error:
        pass
    # Rare path: ISA-L says only "incomplete or truncated stream"; zlib tells the cases apart.
    if raw[:2] != GZIP_MAGIC:
        raise FrameFileError("bad_gzip", "not a gzip file (no gzip header)")
    decompressor = zlib.decompressobj(wbits=31)
    try:
        data = decompressor.decompress(raw)
    except zlib.error as error:
        raise FrameFileError("bad_gzip", f"corrupt gzip data ({error})") from None
    if not decompressor.eof:
        raise FrameFileError("truncated_gzip", f"truncated gzip ({len(raw)} bytes, stream incomplete)")
    return data


def read_gzip_json(path: str | os.PathLike, decode: Callable[[bytes], object] = orjson.loads):
    """Parse a .json.gz file; FrameFileError(kind) if it is missing, unreadable, empty, not gzip,
    truncated or bad JSON (see decode_gzip_json)."""
    try:
        raw, _, _ = read_file(path)
    except FileNotFoundError:
        raise FrameFileError("missing_file", "file not found") from None
    except OSError as error:
        raise FrameFileError("unreadable", f"cannot read: {error.strerror or error}") from None
    return decode_gzip_json(raw, decode)


def decode_gzip_json(raw: bytes, decode: Callable[[bytes], object] = orjson.loads):
    """Decompress and parse the bytes of a .json.gz file; FrameFileError(kind) if they are broken.

    `decode` may be a msgspec typed decoder: its ValidationError (valid JSON of the wrong shape)
    becomes kind `bad_fields`.
    """
    data = gunzip(raw)
    try:
        return decode(data)
    except msgspec.ValidationError as error:
        raise FrameFileError("bad_fields", f"unexpected JSON ({error})") from None
    except (orjson.JSONDecodeError, msgspec.DecodeError) as error:
        raise FrameFileError("bad_json", f"bad JSON ({error})") from None
