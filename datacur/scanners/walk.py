"""Finding route folders by their contents, at any depth, ignoring stray files and hidden folders."""

from __future__ import annotations

import os
from collections.abc import Callable
from pathlib import Path


def find_folders(
    root: str | os.PathLike, is_match: Callable[[str, set[str]], bool], limit: int | None = None
) -> list[str]:
    """Sorted paths of folders below `root` for which `is_match(path, child_names)` holds.

    Matching folders are not descended into. Hidden folders (`.git`, `.Trash`) and files are skipped.
    """
    found: list[str] = []
    pending = [os.fspath(root)]
    while pending:
        folder = pending.pop()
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
            else:
                pending.append(path)
    return sorted(found, key=lambda p: Path(p).parts)
