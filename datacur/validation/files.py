"""Per-file checks, run in worker processes: the file exists, is not empty, starts with the magic
bytes of its type, and (deep) decodes. Imports only the standard library and the gzip/JSON reader
of the scanners (no polars), so spawned workers start fast.

A fast check opens each file and reads its first 8 bytes, nothing else. A deep check reads the
whole file: gzip is inflated (and JSON parsed for `.json.gz`) with the scanners' reader, a PNG's
chunks are walked (IHDR with its CRC and a size, then chunks to IEND), a JPEG's marker segments up
to the image data and its end marker, a LAS/LAZ public header's size fields against the file.
"""

from __future__ import annotations

import os
import struct
import zlib
from collections.abc import Callable, Sequence

from datacur.scanners.reading import READ_FLAGS, FrameFileError, decode_json, gunzip, read_to_end
from datacur.scanners.walk import disk_path

#: File suffix -> the bytes every such file starts with (several: any of them).
MAGIC: dict[str, tuple[bytes, ...]] = {
    ".jpg": (b"\xff\xd8\xff",),
    ".jpeg": (b"\xff\xd8\xff",),
    ".png": (b"\x89PNG\r\n\x1a\n",),
    ".laz": (b"LASF",),
    ".las": (b"LASF",),
    ".gz": (b"\x1f\x8b",),
    ".h5": (b"\x89HDF\r\n\x1a\n",),
    ".hdf5": (b"\x89HDF\r\n\x1a\n",),
    ".npz": (b"PK\x03\x04", b"PK\x05\x06"),  # a zip archive (PK\x05\x06: one without members)
}
#: Bytes read by the fast check.
HEADER_BYTES = 8

#: (index into the task's paths, problem kind, message) for each file with a problem.
FileProblem = tuple[int, str, str]
#: A task for a worker: paths of files with one suffix, as the manifest writes them (walk.disk_path
#: gives the path on disk), that suffix, and whether to decode the files.
FileTask = tuple[Sequence[str], str, bool]


def suffix_of(path: str) -> str:
    """The suffix that decides a file's checks: the last one, lower case (`.gz` for `.json.gz`)."""
    name = path.rsplit("/", 1)[-1]
    dot = name.rfind(".")
    return name[dot:].lower() if dot > 0 else ""


def check_files(task: FileTask) -> list[FileProblem]:
    """Worker: the problems of the files in `task`; files without one are not listed.

    The fast check is the hot loop of `datacur validate`: three system calls per file (open, read 8
    bytes, close) and a prefix test; anything else happens only for a file with a problem.
    """
    paths, suffix, deep = task
    problems: list[FileProblem] = []
    if deep:
        for index, text in enumerate(paths):
            problem = check_file(disk_path(text), True)
            if problem is not None:
                problems.append((index, *problem))
        return problems
    magic = MAGIC.get(suffix, (b"",))
    read, close, open_file, flags = os.read, os.close, os.open, READ_FLAGS
    for index, text in enumerate(paths):
        path = disk_path(text) if "\\" in text else text
        try:
            fd = open_file(path, flags)
        except OSError:
            problem = check_file(path)  # says which problem
        else:
            try:
                head = read(fd, HEADER_BYTES)
            except OSError:
                head = b""
            finally:
                close(fd)
            if head and head.startswith(magic):
                continue
            problem = check_file(path)
        if problem is not None:
            problems.append((index, *problem))
    return problems


def check_file(path: str, deep: bool = False) -> tuple[str, str] | None:
    """(kind, message) of what is wrong with the file at `path` (a path on disk), or None."""
    try:
        fd = os.open(path, READ_FLAGS)
    except FileNotFoundError:
        return "missing_file", "file not found"
    except OSError as error:
        return "unreadable", f"cannot open: {error.strerror or error}"
    try:
        data = os.read(fd, HEADER_BYTES) if not deep else read_to_end(fd, 1 << 20)
    except OSError as error:  # e.g. a directory where a file should be
        return "unreadable", f"cannot read: {error.strerror or error}"
    finally:
        os.close(fd)
    if not data:
        return "empty_file", "empty file (0 bytes)"
    suffix = suffix_of(path)
    magic = MAGIC.get(suffix)
    if magic is not None and not data.startswith(magic):
        expected = " or ".join(m.hex(" ").upper() for m in magic)
        return "bad_magic", f"starts with {data[:HEADER_BYTES].hex(' ').upper()}, not {expected} ({suffix})"
    if deep:
        decoder = DECODERS.get(suffix)
        if decoder is not None:
            try:
                decoder(data, path)
            except FrameFileError as error:
                return error.kind, str(error)
    return None


def _gzip(data: bytes, path: str) -> None:
    content = gunzip(data)
    if path.lower().endswith(".json.gz"):
        decode_json(content)


def _png(data: bytes, path: str) -> None:
    """The chunks from IHDR (13 bytes, width and height above 0, CRC right) to IEND, none cut short."""
    position, first = 8, True
    while True:
        if position + 12 > len(data):
            raise FrameFileError("bad_image", f"PNG truncated at byte {len(data)} (no IEND chunk)")
        length, kind = struct.unpack_from(">I4s", data, position)
        end = position + 12 + length
        if end > len(data):
            raise FrameFileError("bad_image", f"PNG truncated in the {kind!r} chunk at byte {len(data)}")
        if first:
            if kind != b"IHDR" or length != 13:
                raise FrameFileError("bad_image", "PNG does not start with a 13-byte IHDR chunk")
            (crc,) = struct.unpack_from(">I", data, end - 4)
            if zlib.crc32(data[position + 4 : end - 4]) != crc:
                raise FrameFileError("bad_image", "PNG IHDR chunk fails its CRC")
            width, height = struct.unpack_from(">II", data, position + 8)
            if not width or not height:
                raise FrameFileError("bad_image", f"PNG of {width}x{height} pixels")
            first = False
        if kind == b"IEND":
            return
        position = end


#: JPEG markers without a length field (start and end of image, restart markers, TEM).
_STANDALONE = {0xD8, 0xD9, 0x01, *range(0xD0, 0xD8)}
#: Start-of-frame markers (baseline, progressive, ...), which hold the image size.
_START_OF_FRAME = {*range(0xC0, 0xC4), *range(0xC5, 0xC8), *range(0xC9, 0xCC), *range(0xCD, 0xD0)}


def _jpeg(data: bytes, path: str) -> None:
    """Marker segments well formed up to the image data (a frame header, if any, with a size above
    0), and the file ends with the end-of-image marker FF D9 (a cut-short download does not)."""
    position = 2
    while position + 4 <= len(data):
        if data[position] != 0xFF:
            raise FrameFileError("bad_image", f"JPEG: no marker at byte {position}")
        marker = data[position + 1]
        if marker == 0xFF:  # fill byte
            position += 1
            continue
        if marker in _STANDALONE:
            if marker == 0xD9:
                break
            position += 2
            continue
        (length,) = struct.unpack_from(">H", data, position + 2)
        if length < 2 or position + 2 + length > len(data):
            raise FrameFileError("bad_image", f"JPEG: segment FF {marker:02X} cut short at byte {len(data)}")
        if marker in _START_OF_FRAME and length >= 7:
            height, width = struct.unpack_from(">HH", data, position + 5)
            if not width or not height:
                raise FrameFileError("bad_image", f"JPEG of {width}x{height} pixels")
        if marker == 0xDA:  # start of scan: entropy-coded data follows, up to the end marker
            break
        position += 2 + length
    if not data.endswith(b"\xff\xd9"):
        raise FrameFileError("bad_image", f"JPEG truncated: no end-of-image marker ({len(data)} bytes)")


#: The LAS public header block is at least this long (LAS 1.0-1.2; 1.3 and 1.4 are longer).
LAS_HEADER = 227


def _las(data: bytes, path: str) -> None:
    """A LAS/LAZ public header: version 1.x, a header size of at least 227 bytes, and the header
    and the offset to the point data within the file."""
    if len(data) < LAS_HEADER:
        raise FrameFileError("bad_lidar", f"LAS header truncated ({len(data)} of {LAS_HEADER} bytes)")
    major, minor = data[24], data[25]
    (header_size,) = struct.unpack_from("<H", data, 94)
    (offset,) = struct.unpack_from("<I", data, 96)
    if major != 1:
        raise FrameFileError("bad_lidar", f"LAS version {major}.{minor}")
    if header_size < LAS_HEADER or header_size > len(data) or offset > len(data):
        raise FrameFileError(
            "bad_lidar",
            f"LAS header size {header_size} / point data offset {offset} beyond the file ({len(data)} bytes)",
        )


#: File suffix -> the deep check (raises FrameFileError with the problem kind).
DECODERS: dict[str, Callable[[bytes, str], None]] = {
    ".gz": _gzip,
    ".png": _png,
    ".jpg": _jpeg,
    ".jpeg": _jpeg,
    ".laz": _las,
    ".las": _las,
}
