"""Writing synthetic route folders: gzipped JSON records, tiny sensor placeholders, stray files."""

from __future__ import annotations

import gzip
import os
import struct
import zlib
from pathlib import Path
from typing import Any

import orjson

from datacur.scanners.pdm_lite_schema import SENSOR_FOLDERS

#: Every folder a route may have (the scanner's list), in the order the summary lists them.
ALL_FOLDERS = tuple(folder for folder, _, _ in SENSOR_FOLDERS)
#: Sensor folders besides measurements/ and boxes/, with their file suffix.
SENSOR_SUFFIX = {folder: suffix for folder, suffix, _ in SENSOR_FOLDERS if suffix != ".json.gz"}


def _png() -> bytes:
    """A valid 1x1 grey PNG."""

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    header = struct.pack(">IIBBBBB", 1, 1, 8, 0, 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", header)
        + chunk(b"IDAT", zlib.compress(b"\x00\x80"))
        + chunk(b"IEND", b"")
    )


def _laz() -> bytes:
    """A 227-byte LAS 1.2 public header block (signature 'LASF'), with no points."""
    header = bytearray(227)
    header[0:4] = b"LASF"
    header[24:26] = bytes([1, 2])  # version 1.2
    header[26:58] = b"datacur synth".ljust(32, b"\x00")
    struct.pack_into("<H", header, 94, 227)  # header size
    struct.pack_into("<I", header, 96, 227)  # offset to point data
    return bytes(header)


JPEG = b"\xff\xd8\xff\xe0\x00\x10JFIF\x00\x01\x01\x00\x00\x01\x00\x01\x00\x00\xff\xd9"
PLACEHOLDER = {".jpg": JPEG, ".png": _png(), ".laz": _laz()}


#: gzip's level in PDM-Lite's files: `gzip.open`'s default.
GZIP_LEVEL = 9


def pretty_json(record: object, indent: int = 4) -> bytes:
    """JSON as PDM-Lite writes it (carla_garage's data agent: measurements and boxes with `ujson.dump`
    / `json.dump` and indent=4, results.json.gz with indent=2): one value per line; the same bytes
    as `json.dumps(record, indent=indent)` (indent 2 or 4), 2-3x faster. orjson indents by two: for
    four, each line's indent is doubled by moving a marker across it one pair of spaces at a time
    (JSON strings hold no raw newline, so every newline starts a line)."""
    text = orjson.dumps(record, option=orjson.OPT_INDENT_2)
    if indent == 2:
        return text
    if indent != 4:
        raise ValueError(f"indent must be 2 or 4, not {indent!r}")
    text = text.replace(b"\n", b"\n\x01")
    while b"\x01  " in text:
        text = text.replace(b"\x01  ", b"    \x01")
    return text.replace(b"\x01", b"")


def gzip_json(record: object, indent: int = 4) -> bytes:
    """pretty_json, gzipped (_gzip)."""
    return _gzip(pretty_json(record, indent))


def _gzip(data: bytes) -> bytes:
    """`data` gzipped at GZIP_LEVEL with a fixed header (mtime 0), so the bytes depend only on `data`."""
    return gzip.compress(data, compresslevel=GZIP_LEVEL, mtime=0)


def broken_bytes(record: object, kind: str) -> bytes:
    """The bytes of a measurements file damaged in the way `kind` names."""
    data = gzip_json(record)
    if kind == "truncated_gzip":
        return data[: len(data) // 2]
    if kind == "empty_file":
        return b""
    if kind == "bad_json":
        text = pretty_json(record)
        return _gzip(text[: len(text) // 2])
    raise ValueError(f"unknown fault kind {kind!r}")


def _write(path: str, data: bytes) -> None:
    """Write a small file with bare system calls (about twice as fast as open() for tiny files).
    A short write (the disk or a file-size limit filling up) is continued, so that it ends in an
    OSError rather than in a silently truncated file."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
    try:
        view = memoryview(data)
        while view:
            view = view[os.write(fd, view) :]
    except OSError as error:  # os.write names no file
        raise OSError(error.errno, error.strerror, path) from None
    finally:
        os.close(fd)


def write_route(
    route_dir: Path,
    measurements: list[dict[str, Any]],
    boxes: list[list[dict[str, Any]]],
    folders: tuple[str, ...],
    frame_faults: dict[int, str],
) -> dict[str, list[int]]:
    """Write every frame's files; return the frame indices now on disk per folder."""
    for folder in folders:
        (route_dir / folder).mkdir(parents=True, exist_ok=True)
    base = str(route_dir)
    sensors = [
        (f"{base}/{folder}/", SENSOR_SUFFIX[folder], PLACEHOLDER[SENSOR_SUFFIX[folder]])
        for folder in folders
        if folder in SENSOR_SUFFIX
    ]
    frames = list(range(len(measurements)))
    on_disk = {folder: list(frames) for folder in folders}
    if "measurements" in folders:
        on_disk["measurements"] = [f for f in frames if frame_faults.get(f) != "missing_measurements"]
    for frame, record in enumerate(measurements):
        name = f"{frame:04d}"
        fault = frame_faults.get(frame)
        if "measurements" in folders and fault != "missing_measurements":
            data = gzip_json(record) if fault is None else broken_bytes(record, fault)
            _write(f"{base}/measurements/{name}.json.gz", data)
        if "boxes" in folders:
            _write(f"{base}/boxes/{name}.json.gz", gzip_json(boxes[frame]))
        for prefix, suffix, data in sensors:
            _write(f"{prefix}{name}{suffix}", data)
    return on_disk


def write_empty_route(route_dir: Path, folders: tuple[str, ...]) -> dict[str, list[int]]:
    """A route whose collection died right after setup: its sensor folders exist, with no files."""
    for folder in folders:
        (route_dir / folder).mkdir(parents=True, exist_ok=True)
    return {folder: [] for folder in folders}


def write_results(route_dir: Path, record: dict[str, Any]) -> None:
    (route_dir / "results.json.gz").write_bytes(gzip_json(record, indent=2))


def write_strays(root: Path, scenario_dirs: list[Path]) -> list[str]:
    """Files a real collection has next to its route folders; a scanner must ignore them."""
    strays = [root / ".DS_Store", root / "notes.txt"]
    for i, folder in enumerate(sorted(scenario_dirs)):
        strays.append(folder / (".DS_Store" if i % 2 == 0 else "notes.txt"))
    for path in strays:
        if path.name == ".DS_Store":
            path.write_bytes(b"\x00\x00\x00\x01Bud1" + bytes(32))
        else:
            path.write_text("collected with PDM-Lite; see the results files for the scores\n")
    return sorted(path.relative_to(root).as_posix() for path in strays)
