"""Reading small gzip-JSON files fast, turning every way they can be broken into an error kind.

The hot path of `datacur index`: one call per frame. It uses os.open/os.read (about 3x cheaper
than open() for a 1 KB file), libdeflate's whole-buffer gzip inflate (`deflate`; 42-44% less time
than zlib, 24-36% less than ISA-L on the synthetic frame files), and hands back the file's size
and mtime from fstat so that scanners can fingerprint a route without stat-ing it again.

Non-finite numbers: PDM-Lite writes measurements with `ujson.dump`, which (like Python's
`json.dump`) writes a NaN or infinite float as `NaN`, `Infinity` or `-Infinity`. Those are not JSON
and the fast decoders (orjson, msgspec) reject them, so a document they reject is parsed again with
Python's `json` (which reads them) when it contains one of those words; normal files never take
that path.
"""

from __future__ import annotations

import json
import os
import zlib
from collections.abc import Callable
from typing import Any

import deflate
import msgspec
import orjson

GZIP_MAGIC = b"\x1f\x8b"
#: Words Python's json.dump and ujson.dump write for non-finite floats (`-Infinity` contains `Infinity`).
NON_FINITE_WORDS = (b"NaN", b"Infinity")


class FrameFileError(Exception):
    """A frame file could not be read; `kind` is a short word for the manifest's `error_kind`."""

    def __init__(self, kind: str, message: str) -> None:
        super().__init__(message)
        self.kind = kind


#: How frame files are opened: O_NONBLOCK, so that a FIFO where a file should be reads as empty
#: (an empty_file error) instead of blocking the index until a writer comes; regular files are
#: read as without it.
READ_FLAGS = os.O_RDONLY | os.O_NONBLOCK


def read_file(path: str | os.PathLike[str], dir_fd: int | None = None) -> tuple[bytes, int, int]:
    """The bytes of a file, with its size and mtime (ns) as fstat saw them when it was opened
    (`path` relative to the open folder `dir_fd`, if given)."""
    fd = os.open(path, READ_FLAGS, dir_fd=dir_fd)
    try:
        stat = os.fstat(fd)
        data = read_to_end(fd, stat.st_size + 1)  # one byte more than the size: it grew if filled
    finally:
        os.close(fd)
    return data, stat.st_size, stat.st_mtime_ns


def read_to_end(fd: int, first: int) -> bytes:
    """The bytes of the open file `fd` from where it stands to its end: one read of `first` bytes,
    and more reads only when that one came back full (a short read of a regular file is its end)."""
    data = os.read(fd, first)
    if len(data) < first:
        return data
    chunks = [data]
    while chunk := os.read(fd, 1 << 20):
        chunks.append(chunk)
    return b"".join(chunks)


class Folder:
    """An open folder whose files are read by name (`os.open(name, dir_fd=...)`): the kernel resolves
    one name, not the whole path, per file. A context manager; a folder that cannot be opened makes
    every read raise the OSError of the open (a missing folder: FileNotFoundError)."""

    def __init__(self, path: str) -> None:
        self.path = path
        self.fd: int | None = None
        self.error: OSError | None = None

    def __enter__(self) -> Folder:
        try:
            self.fd = os.open(self.path, os.O_RDONLY | os.O_DIRECTORY)
        except OSError as error:
            self.error = error
        return self

    def __exit__(self, *exc: object) -> None:
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None

    def read(self, name: str) -> bytes:
        """The bytes of file `name`, read to its end without an fstat (about 40% cheaper than
        `read_file` for a 1 KB file: one open, one or two reads, one close)."""
        fd = os.open(name, READ_FLAGS, dir_fd=self._open_fd())
        try:
            return read_to_end(fd, READ_CHUNK)
        finally:
            os.close(fd)

    def read_stat(self, name: str) -> tuple[bytes, int, int]:
        """`read_file` of file `name`: its bytes, size and mtime (ns) from an fstat."""
        return read_file(name, dir_fd=self._open_fd())

    def _open_fd(self) -> int:
        """The folder's descriptor; the error of its open if that failed (or outside the block)."""
        if self.fd is None:
            raise self.error or OSError(f"{self.path}: folder not open")
        return self.fd


#: Deflate expands a byte to at most 1032 (RFC 1951: a 258-byte match per 2 bits, after the block header).
MAX_DEFLATE_RATIO = 1032
#: First read of `Folder.read`: frame files are ~1-20 KB; a larger one takes a few more reads.
READ_CHUNK = 1 << 16


def gunzip(raw: bytes) -> bytes | bytearray:
    """Decompress a whole gzip file; FrameFileError empty_file / bad_gzip / truncated_gzip."""
    if not raw:
        raise FrameFileError("empty_file", "empty file")
    # libdeflate inflates into a buffer of the size the gzip trailer gives (checked with the CRC).
    # A trailer of 0 (an empty file's, or a broken one's: the wrapper returns nothing without
    # inflating) or of more than deflate can expand these bytes to goes the checking way below.
    size = int.from_bytes(raw[-4:], "little")
    if 0 < size <= MAX_DEFLATE_RATIO * len(raw):
        try:
            return deflate.gzip_decompress(raw, size)
        except (deflate.DeflateError, ValueError):
            pass
    # Rare path: libdeflate says only "Decompression failed"; zlib tells the cases apart.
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


def read_gzip_json(
    path: str | os.PathLike[str],
    decode: Callable[[bytes | bytearray], Any] = orjson.loads,
    non_finite: Callable[[Any], Any] | None = None,
) -> Any:
    """Parse a .json.gz file; FrameFileError(kind) if it is missing, unreadable, empty, not gzip,
    truncated or bad JSON (see decode_gzip_json). The result is what `decode` (or `non_finite`) gives:
    free-form JSON with the default decoder, hence `Any`."""
    try:
        raw, _, _ = read_file(path)
    except FileNotFoundError:
        raise FrameFileError("missing_file", "file not found") from None
    except OSError as error:
        raise FrameFileError("unreadable", f"cannot read: {error.strerror or error}") from None
    return decode_gzip_json(raw, decode, non_finite)


def decode_gzip_json(
    raw: bytes,
    decode: Callable[[bytes | bytearray], Any] = orjson.loads,
    non_finite: Callable[[Any], Any] | None = None,
) -> Any:
    """Decompress and parse the bytes of a .json.gz file; FrameFileError(kind) if they are broken.

    `decode` may be a msgspec typed decoder: its ValidationError (valid JSON of the wrong shape)
    becomes kind `bad_fields`. `NaN` / `Infinity` / `-Infinity` are read as floats (decode_json).
    """
    return decode_json(gunzip(raw), decode, non_finite)


def decode_json(
    data: bytes | bytearray,
    decode: Callable[[bytes | bytearray], Any] = orjson.loads,
    non_finite: Callable[[Any], Any] | None = None,
) -> Any:
    """Parse JSON `data` with `decode`, also when it holds `NaN`, `Infinity` or `-Infinity`.

    A document that `decode` rejects and that contains one of those words is parsed again with
    Python's json, which reads them as floats. That document is then handed to `non_finite`,
    which returns the result (it may check values and raise FrameFileError, e.g. kind
    `non_finite`); without it, the document is returned as it is, or, when `decode` is the
    `decode` method of a `msgspec.json.Decoder`, converted to that decoder's type. A
    msgspec.ValidationError from either is kind `bad_fields`. Normal documents are parsed once, by
    `decode`. FrameFileError bad_json if the data is not JSON either way.
    """
    try:
        return decode(data)
    except msgspec.ValidationError as error:
        raise FrameFileError("bad_fields", f"unexpected JSON ({error})") from None
    except (orjson.JSONDecodeError, msgspec.DecodeError) as error:
        if not any(word in data for word in NON_FINITE_WORDS):
            raise FrameFileError("bad_json", f"bad JSON ({error})") from None
        first_error = error
    try:
        document = json.loads(data)
    except (ValueError, RecursionError):  # UnicodeDecodeError is a ValueError
        raise FrameFileError("bad_json", f"bad JSON ({first_error})") from None
    decoder = getattr(decode, "__self__", None)
    try:
        if non_finite is not None:
            return non_finite(document)
        if isinstance(decoder, msgspec.json.Decoder):
            return msgspec.convert(document, decoder.type)
    except msgspec.ValidationError as error:
        raise FrameFileError("bad_fields", f"unexpected JSON ({error})") from None
    return document
