"""Finding route folders by their contents, at any depth, ignoring stray files and hidden folders."""

from __future__ import annotations

import itertools
import operator
import os
import re
from collections.abc import Callable
from functools import cache
from pathlib import Path

#: How deep detection looks for a route folder (<root>/<set>/<scenario>/<route> is depth 3).
DETECT_DEPTH = 4


def find_folders(
    root: str | os.PathLike,
    is_match: Callable[[str, set[str]], bool],
    limit: int | None = None,
    max_depth: int | None = None,
) -> list[str]:
    """Sorted paths of folders below `root` for which `is_match(path, child_names)` holds.

    Matching folders are not descended into. Hidden folders (`.git`, `.Trash`) and files are skipped.
    `limit` stops after that many matches and `max_depth` bounds the depth (both for cheap detection).
    """
    found: list[str] = []
    pending = [(os.fspath(root), 1)]
    while pending:
        folder, depth = pending.pop()
        try:
            with os.scandir(folder) as entries:
                subfolders = [
                    e.path for e in entries if not e.name.startswith(".") and e.is_dir(follow_symlinks=True)
                ]
        except (PermissionError, FileNotFoundError, NotADirectoryError):
            continue
        for path in subfolders:
            try:
                names = set(os.listdir(path))
            except (PermissionError, FileNotFoundError):
                names = set()
            if is_match(path, names):
                found.append(path)
                if limit is not None and len(found) >= limit:
                    return sorted(found)
            elif max_depth is None or depth < max_depth:
                pending.append((path, depth + 1))
    return sorted(found, key=lambda p: Path(p).parts)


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
def _frame_name(suffix: str) -> re.Pattern:
    # Names are joined with NUL (which no file name contains), so one C-level scan finds them all.
    return re.compile(rf"(?<![^\0])([0-9]+){re.escape(suffix)}(?![^\0])")


def frames_from_names(names: list[str], suffix: str) -> dict[int, str]:
    """Frame index -> file name for the names of the form `<digits><suffix>`."""
    stems = _frame_name(suffix).findall("\0".join(names))
    return dict(zip(map(int, stems), map(operator.add, stems, itertools.repeat(suffix)), strict=True))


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
            expected = [stem + suffix for stem in stems]
            if names == expected:
                result[folder] = dict(zip(frames, expected, strict=True))
                continue
        found = frames_from_names(names, suffix)
        result[folder] = found
        if reference is None and len(found) == len(names):
            reference = list(found), [name[: len(name) - len(suffix)] for name in found.values()]
    return result
