"""Output paths: checked and created the same way by every command, then written atomically.

`check_output_file` refuses a path that cannot become a file (an existing folder, or a parent that
is a file); `check_replaceable_file` also refuses an existing file the command did not write (a
typo in -o must not destroy data); `make_parent_folders` also creates the missing parent folders;
`atomic_path` writes to a temporary file in the target folder, renamed over the target only when
complete. `make_output_folder` is the same for an output folder (`datacur synth`).
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

from datacur.errors import OutputError
from datacur.interrupts import interrupts_deferred


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _blocking_file(folder: Path) -> Path | None:
    """The nearest existing ancestor of `folder` (itself included) if it is not a folder, else None."""
    for candidate in (folder, *folder.parents):
        if candidate.exists() or candidate.is_symlink():
            return None if candidate.is_dir() else candidate
    return None


def check_output_file(path: str | os.PathLike[str], example: str = "output") -> Path:
    """`path` as a Path if it can become a file; OutputError (one line) if it is an existing folder
    (the message suggests `path / example`) or if one of its parents is a file. Creates nothing."""
    path = Path(path)
    if path.is_dir():
        raise OutputError(f"cannot write {path}: it is a folder; give a file name such as {path / example}")
    blocker = _blocking_file(path.parent)
    if blocker is not None:
        raise OutputError(f"cannot write {path}: {_not_a_folder(blocker)}")
    return path


def _not_a_folder(path: Path) -> str:
    """Why `path`, on the way to an output, is no folder: a file, or a link to nothing."""
    if path.is_symlink() and not path.exists():
        return f"{path} is a broken link (to {os.readlink(path)}), not a folder"
    return f"{path} is a file, not a folder"


def check_replaceable_file(
    path: str | os.PathLike[str], example: str, is_ours: Callable[[Path], bool], what: str
) -> Path:
    """check_output_file, then OutputError if `path` exists and `is_ours(path)` is false: a file
    this kind of output did not write (the input manifest, a dataset file, another command's output)
    must not be replaced. `what` names the kind in the message ("a datacur report")."""
    path = check_output_file(path, example)
    if path.is_file() and not is_ours(path):
        raise OutputError(f"{path} exists and is not {what}; remove it or choose another output")
    return path


def make_parent_folders(path: str | os.PathLike[str], example: str = "output") -> Path:
    """check_output_file, then create the missing parent folders of `path` (as `mkdir -p`)."""
    path = check_output_file(path, example)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise OutputError(f"cannot write {path}: {error.strerror or error}") from None
    return path


def make_output_folder(path: str | os.PathLike[str]) -> Path:
    """Create the folder `path` and its missing parents; OutputError if it or a parent is a file."""
    path = Path(path)
    blocker = _blocking_file(path)
    if blocker is not None:
        what = "it is a file" if blocker == path else _not_a_folder(blocker)
        raise OutputError(f"cannot write {path}: {what}")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise OutputError(f"cannot write {path}: {error.strerror or error}") from None
    return path


@contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path beside `path`; on success it replaces `path`, on any error it is removed.

    Missing parent folders are created (make_parent_folders). The result gets the permissions a
    plain `open(path, "w")` would give (mkstemp makes files 0600). OSErrors become
    OutputError("cannot write PATH: ...").
    """
    path = make_parent_folders(path)
    tmp: Path | None = None
    try:
        # A Ctrl-C between creating the file and noting its name would leave the file behind.
        with interrupts_deferred():
            fd, name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
            os.close(fd)
            tmp = Path(name)
        yield tmp
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except OSError as error:
        raise OutputError(f"cannot write {path}: {error.strerror or error}") from None
    finally:
        if tmp is not None and tmp.exists():
            tmp.unlink()


def write_bytes_atomically(data: bytes, path: str | os.PathLike[str]) -> int:
    """Write `data` to `path` atomically; returns the number of bytes written."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return len(data)
