"""The frame-file readers of the scanners' hot path (datacur/scanners/reading.py)."""

import os

import pytest

from datacur.scanners.reading import READ_CHUNK, Folder, read_file


@pytest.mark.parametrize("size", [0, 1, 1000, READ_CHUNK - 1, READ_CHUNK, READ_CHUNK + 1, 3 * READ_CHUNK + 7])
def test_a_folder_reads_each_file_whole(tmp_path, size):
    data = os.urandom(size)
    (tmp_path / "f.bin").write_bytes(data)
    with Folder(str(tmp_path)) as folder:
        assert folder.read("f.bin") == data
        raw, stat_size, mtime = folder.read_stat("f.bin")
    assert raw == data and stat_size == size and mtime == (tmp_path / "f.bin").stat().st_mtime_ns
    assert read_file(tmp_path / "f.bin")[0] == data


def test_a_missing_file_or_folder_is_file_not_found(tmp_path):
    with Folder(str(tmp_path)) as folder, pytest.raises(FileNotFoundError):
        folder.read("gone.json.gz")
    with Folder(str(tmp_path / "no-folder")) as folder:
        with pytest.raises(FileNotFoundError):
            folder.read("0000.json.gz")
        with pytest.raises(FileNotFoundError):
            folder.read_stat("0000.json.gz")


def test_a_folder_is_closed_after_its_block(tmp_path):
    (tmp_path / "a").write_bytes(b"x")
    with Folder(str(tmp_path)) as folder:
        fd = folder.fd
        assert fd is not None and folder.read("a") == b"x"
    assert folder.fd is None
    with pytest.raises(OSError):
        os.fstat(fd)
