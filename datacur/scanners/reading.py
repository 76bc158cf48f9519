"""Reading small gzip-JSON files fast, turning every way they can be broken into an error kind."""

from __future__ import annotations

import os
import zlib

import orjson


class FrameFileError(Exception):
    """A frame file could not be read; `kind` is a short word for the manifest's `error_kind`."""

    def __init__(self, kind: str, message: str):
        super().__init__(message)
        self.kind = kind


def read_file(path: str | os.PathLike) -> bytes:
    """The bytes of a file, with plain os.open/os.read: about 3x cheaper than open() for small files."""
    fd = os.open(path, os.O_RDONLY)
    try:
        chunks = [os.read(fd, 1 << 16)]
        while len(chunks[-1]) == 1 << 16:
            chunks.append(os.read(fd, 1 << 20))
    finally:
        os.close(fd)
    return chunks[0] if len(chunks) == 1 else b"".join(chunks)


def read_gzip_json(path: str | os.PathLike):
    """Parse a .json.gz file; FrameFileError(kind) if it is missing, empty, not gzip, truncated or bad JSON."""
    try:
        raw = read_file(path)
    except FileNotFoundError:
        raise FrameFileError("missing_file", "file not found") from None
    except OSError as error:
        raise FrameFileError("unreadable", f"cannot read: {error.strerror or error}") from None
    if not raw:
        raise FrameFileError("empty_file", "empty file")
    decompressor = zlib.decompressobj(wbits=31)  # 31: gzip header and trailer
    try:
        data = decompressor.decompress(raw)
    except zlib.error as error:
        raise FrameFileError("bad_gzip", f"not a valid gzip file ({error})") from None
    if not decompressor.eof:
        raise FrameFileError("truncated_gzip", f"truncated gzip ({len(raw)} bytes, stream incomplete)")
    try:
        return orjson.loads(data)
    except orjson.JSONDecodeError as error:
        raise FrameFileError("bad_json", f"bad JSON ({error})") from None
