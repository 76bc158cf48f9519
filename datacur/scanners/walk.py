"""Finding route folders by their contents, at any depth, ignoring stray files and hidden folders;
and how file-system names are written in a manifest (`manifest_text`, `disk_path`)."""

from __future__ import annotations

import itertools
import operator
import os
import re
from collections.abc import Callable, Iterable, Iterator, Set
from functools import cache
from pathlib import Path

#: A byte of a file name that is not UTF-8, as Python's os functions give it (surrogateescape).
_UNDECODABLE = re.compile("[\udc80-\udcff]")
#: In manifest text: a doubled backslash, or `\\xHH` for an undecodable byte (0x80-0xff).
_ESCAPE = re.compile(r"\\(?:\\|x[89a-f][0-9a-f])")

#: How deep detection looks for a route folder (<root>/<set>/<scenario>/<route> is depth 3).
DETECT_DEPTH = 4


def find_folders(
    root: str | os.PathLike[str],
    is_match: Callable[[str, Set[str]], bool],
    limit: int | None = None,
    max_depth: int | None = None,
) -> list[str]:
    """Sorted paths of folders below `root` for which `is_match(path, child_names)` holds.

    `child_names` is a set of the names in the folder, listed only when `is_match` first looks at it:
    a matcher that decides by the folder's own name first (`Town12_Rep0_...`) lists no route folder
    (5,000 listings fewer on a 5,000-route root). Matching folders are not descended into. Hidden
    folders (`.git`, `.Trash`) and files are skipped. Symbolic links to folders are followed, except
    into a folder the path already passed through (a link to `..`, or a cycle of links): each
    folder's (device, inode) is kept along its path. A folder that cannot be listed or stat-ed is
    skipped. `limit` stops after that many matches and `max_depth` bounds the depth (both for cheap
    detection).
    """
    found: list[str] = []
    start = os.fspath(root)
    pending = [(start, 1, _identity(start))]
    while pending:
        folder, depth, ancestors = pending.pop()
        try:
            with os.scandir(folder) as entries:
                subfolders = [e.path for e in entries if not e.name.startswith(".") and _is_folder(e)]
        except OSError:
            continue
        for path in subfolders:
            if is_match(path, _Names(path)):
                found.append(path)
                if limit is not None and len(found) >= limit:
                    return sorted(found)
            elif max_depth is None or depth < max_depth:
                identity = _identity(path)
                if identity and not identity <= ancestors:
                    pending.append((path, depth + 1, ancestors | identity))
    return sorted(found, key=lambda p: Path(p).parts)


class _Names(Set[str]):
    """The names in the folder at `path` (none if it cannot be listed), listed on first use."""

    __slots__ = ("_names", "path")

    def __init__(self, path: str) -> None:
        self.path = path
        self._names: set[str] | None = None

    def _listed(self) -> set[str]:
        if self._names is None:
            try:
                self._names = set(os.listdir(self.path))
            except OSError:
                self._names = set()
        return self._names

    def __contains__(self, name: object) -> bool:
        return name in self._listed()

    def __iter__(self) -> Iterator[str]:
        return iter(self._listed())

    def __len__(self) -> int:
        return len(self._listed())


def _is_folder(entry: os.DirEntry[str]) -> bool:
    """Whether `entry` is a folder or a link to one (False for a link that cannot be resolved)."""
    try:
        return entry.is_dir(follow_symlinks=True)
    except OSError:  # a cycle of links (ELOOP), a folder it may not look into
        return False


def _identity(path: str) -> frozenset[tuple[int, int]]:
    """{(device, inode)} of the folder at `path` (links followed); empty if it cannot be stat-ed."""
    try:
        stat = os.stat(path)
    except OSError:
        return frozenset()
    return frozenset({(stat.st_dev, stat.st_ino)})


#: A sensor folder with more frame files than this has its size estimated from this many of them.
SIZE_SAMPLE = 16


def file_bytes(folder: str, names: Iterable[str], sample: int | None = SIZE_SAMPLE) -> int:
    """The total size (st_size, following symlinks) of the files `names` in `folder`.

    Exact for up to `sample` files (every file when `sample` is None). For more, `sample` names
    evenly spaced over `names` (in frame order) are stat-ed and their mean size times the number of files
    is returned: the frame files of one sensor folder are of one kind and of similar sizes, and one
    stat per file was ~30% of a fresh index's time (docs/manifest.md, `disk_bytes`). Stats are
    relative to the open folder (the cheapest stat from Python, ~1-3 us); a file gone meanwhile,
    or a folder that cannot be opened, counts 0.
    """
    names = list(names)
    if not names:
        return 0
    chosen = names
    if sample is not None and len(names) > sample:
        step = len(names) / sample
        chosen = [names[int(step * (k + 0.5))] for k in range(sample)]
    try:
        fd = os.open(folder, os.O_RDONLY | os.O_DIRECTORY)
    except OSError:
        return 0
    try:
        try:
            total = sum(os.stat(name, dir_fd=fd).st_size for name in chosen)
        except OSError:  # rare: a file went away; count the others
            total = sum(_size_or_zero(name, fd) for name in chosen)
    finally:
        os.close(fd)
    return total if chosen is names else round(total * len(names) / len(chosen))


def _size_or_zero(name: str, fd: int) -> int:
    try:
        return os.stat(name, dir_fd=fd).st_size
    except OSError:
        return 0


def list_frames(folder: str, suffix: str) -> dict[int, str]:
    """Frame index -> file name for the files of `folder` named `<digits><suffix>` (empty if no folder)."""
    return frames_from_names(list_names(folder), suffix)


def list_names(folder: str) -> list[str]:
    """The entries of `folder`, or [] if it does not exist."""
    try:
        return os.listdir(folder)
    except (FileNotFoundError, NotADirectoryError):
        return []


@cache
def _frame_name(suffix: str) -> re.Pattern[str]:
    # Names are joined with NUL (which no file name contains), so one C-level scan finds them all.
    return re.compile(rf"(?<![^\0])([0-9]+){re.escape(suffix)}(?![^\0])")


def frames_from_names(names: list[str], suffix: str) -> dict[int, str]:
    """Frame index -> file name for the names of the form `<digits><suffix>`.

    Two names of one frame index (`0003.json.gz` and `3.json.gz`): the first in name order is the
    frame's (the zero-padded one, as collectors write them), whatever order the folder lists them in.
    """
    stems = _frame_name(suffix).findall("\0".join(names))
    found = dict(zip(map(int, stems), map(operator.add, stems, itertools.repeat(suffix)), strict=True))
    if len(found) < len(stems):  # rare: the listing's order must not choose
        found = {}
        for stem in sorted(stems):
            found.setdefault(int(stem), stem + suffix)
    return found


def frames_by_folder(listing: dict[str, list[str]], suffixes: dict[str, str]) -> dict[str, dict[int, str]]:
    """Frame index -> file name for each folder of `listing` (folder -> names), its names ending in
    `suffixes[folder]`.

    The sensor folders of a route nearly always hold the same frames: a folder whose names are
    exactly the first folder's stems with its own suffix reuses the first folder's frame numbers
    instead of parsing its names again (6x cheaper per folder).
    """
    result: dict[str, dict[int, str]] = {}
    reference: tuple[list[int], list[str]] | None = None  # (frames, stems) of the first folder
    for folder, names in listing.items():
        suffix = suffixes[folder]
        if reference is not None:
            frames, stems = reference
            # One C-level join and compare instead of a name per stem (NUL is in no file name).
            if len(names) == len(stems) and "\0".join(names) == f"{suffix}\0".join(stems) + suffix:
                result[folder] = dict(zip(frames, names, strict=True))
                continue
        found = frames_from_names(names, suffix)
        result[folder] = found
        if reference is None and len(found) == len(names):
            reference = list(found), [name[: len(name) - len(suffix)] for name in found.values()]
    return result


# --- names in the manifest ----------------------------------------------------------------------


def manifest_text(name: str) -> str:
    """How a file-system path or name is written in a manifest: valid UTF-8, and reversible.

    Python's os functions give a name that is not valid UTF-8 with each undecodable byte as a lone
    surrogate (PEP 383 `surrogateescape`), which Parquet cannot store. In the manifest such a byte
    is written `\\xHH` (two lowercase hex digits, 80-ff) and, so that this stays unambiguous, a
    backslash in a name is written `\\\\`. Every other character is kept: a UTF-8 name without a
    backslash (nearly all of them) is unchanged. `disk_path` maps the text back.
    """
    if name.isascii() and "\\" not in name:  # the common case, one C-level scan
        return name
    if "\\" not in name and _UNDECODABLE.search(name) is None:
        return name
    return _UNDECODABLE.sub(lambda m: f"\\x{ord(m.group()) - 0xDC00:02x}", name.replace("\\", "\\\\"))


def disk_path(text: str) -> str:
    """The file-system path (a str for `open`, `os` and `pathlib`) of a path written by `manifest_text`.

    The inverse of `manifest_text`: `\\xHH` becomes the byte 0xHH (as a surrogateescape character,
    so `os.fsencode(disk_path(text))` gives the bytes on disk) and `\\\\` a backslash.
    """
    if "\\" not in text:
        return text
    return _ESCAPE.sub(lambda m: "\\" if m.group() == "\\\\" else chr(0xDC00 + int(m.group()[2:], 16)), text)


def undecodable_names(names: list[str]) -> int:
    """How many of `names` (from `os.listdir`) are not valid UTF-8 on disk."""
    if "".join(names).isascii():
        return 0
    return sum(_UNDECODABLE.search(name) is not None for name in names)
