"""Frame numbers from folder listings: the fast per-route path must agree with parsing every name."""

import os

from hypothesis import given
from hypothesis import strategies as st

from datacur.scanners.walk import (
    SIZE_SAMPLE,
    disk_path,
    file_bytes,
    find_folders,
    frames_by_folder,
    frames_from_names,
    manifest_text,
    undecodable_names,
)

SUFFIXES = {"measurements": ".json.gz", "rgb": ".jpg", "lidar": ".laz"}


def test_frame_names_and_strays():
    names = ["0003.jpg", "0001.jpg", "notes.txt", "12.jpg", "x1.jpg", "0002.jpg.tmp", ".jpg", "7.JPG"]
    assert frames_from_names(names, ".jpg") == {3: "0003.jpg", 1: "0001.jpg", 12: "12.jpg"}


def test_two_names_of_one_frame_index_give_the_first_in_name_order_in_any_listing_order():
    names = ["3.json.gz", "0003.json.gz", "03.json.gz", "0004.json.gz"]
    for listed in (names, names[::-1], sorted(names)):
        found = frames_from_names(listed, ".json.gz")
        assert found == {3: "0003.json.gz", 4: "0004.json.gz"}, listed


def test_folders_with_the_same_frames_share_the_first_folders_numbers():
    listing = {
        "measurements": ["0000.json.gz", "0001.json.gz", "0002.json.gz"],
        "rgb": ["0000.jpg", "0001.jpg", "0002.jpg"],
        "lidar": ["0000.laz", "0002.laz", "0003.laz", "stray.txt"],
    }
    assert frames_by_folder(listing, SUFFIXES) == {
        "measurements": {0: "0000.json.gz", 1: "0001.json.gz", 2: "0002.json.gz"},
        "rgb": {0: "0000.jpg", 1: "0001.jpg", 2: "0002.jpg"},
        "lidar": {0: "0000.laz", 2: "0002.laz", 3: "0003.laz"},
    }


names_of = st.lists(
    st.one_of(
        st.integers(0, 12_000).map(lambda n: f"{n:04d}"),
        st.integers(0, 120).map(str),
        st.sampled_from(["notes", "x1", "", "0001.tmp", "+3", "٣"]),  # strays, an Arabic-Indic digit
    ),
    max_size=30,
)


@given(stems=names_of, drops=st.lists(st.integers(0, 29), max_size=3), extra=names_of)
def test_frames_by_folder_equals_parsing_each_folder(stems, drops, extra):
    listing = {
        "measurements": sorted(stem + ".json.gz" for stem in stems),
        "rgb": sorted(stem + ".jpg" for i, stem in enumerate(stems) if i not in drops),
        "lidar": sorted(stem + ".laz" for stem in stems + extra),
    }
    expected = {folder: frames_from_names(names, SUFFIXES[folder]) for folder, names in listing.items()}
    assert frames_by_folder(listing, SUFFIXES) == expected


def test_find_folders_skips_hidden_folders(tmp_path):
    (tmp_path / "a" / "route").mkdir(parents=True)
    (tmp_path / ".cache" / "route").mkdir(parents=True)
    found = find_folders(tmp_path, lambda path, names: path.endswith("route"))
    assert [os.path.relpath(p, tmp_path) for p in found] == [os.path.join("a", "route")]


def test_find_folders_follows_links_but_not_round_in_a_loop(tmp_path):
    """Links to folders are followed (a dataset put together from links), but not back into a
    folder the path already passed through; a dangling link or a cycle of links is skipped."""
    root, elsewhere = tmp_path / "data", tmp_path / "elsewhere"
    (root / "Accident" / "r1").mkdir(parents=True)
    (elsewhere / "r2").mkdir(parents=True)
    (root / "Accident" / "up").symlink_to("..")  # a loop: data/Accident/up/Accident/up/...
    (root / "Accident" / "top").symlink_to(root)  # another way back into the root
    (root / "Linked").symlink_to(elsewhere)  # followed: its route is found
    (root / "dangling").symlink_to(tmp_path / "nothing")
    (root / "a").symlink_to("b")  # a cycle of links (ELOOP)
    (root / "b").symlink_to("a")
    found = find_folders(root, lambda path, names: os.path.basename(path).startswith("r"))
    assert [os.path.relpath(p, root) for p in found] == [
        os.path.join("Accident", "r1"),
        os.path.join("Linked", "r2"),
    ]


def test_find_folders_skips_a_folder_it_cannot_stat_or_list(tmp_path, monkeypatch):
    (tmp_path / "a" / "route").mkdir(parents=True)
    (tmp_path / "b" / "route").mkdir(parents=True)
    listdir, scandir = os.listdir, os.scandir

    def failing(function):
        def call(path):  # as a folder on a failing network mount does (EIO)
            if os.fspath(path).endswith("b"):
                raise OSError(5, "Input/output error", path)
            return function(path)

        return call

    monkeypatch.setattr(os, "listdir", failing(listdir))
    monkeypatch.setattr(os, "scandir", failing(scandir))
    found = find_folders(tmp_path, lambda path, names: path.endswith("route"))
    assert [os.path.relpath(p, tmp_path) for p in found] == [os.path.join("a", "route")]


names_on_disk = st.binary(min_size=1, max_size=40).filter(lambda b: b"/" not in b and b"\0" not in b)


@given(name=names_on_disk)
def test_manifest_text_is_utf8_and_disk_path_gives_the_bytes_back(name):
    text = manifest_text(os.fsdecode(name))
    text.encode("utf-8")  # valid UTF-8: Parquet can store it
    assert os.fsencode(disk_path(text)) == name


@given(name=st.text(st.characters(exclude_categories=("Cs",), exclude_characters="\\"), min_size=1))
def test_utf8_names_without_a_backslash_are_unchanged(name):
    assert manifest_text(name) == name == disk_path(name)


def test_the_escaping():
    assert manifest_text(os.fsdecode(b"Town01_\xff\xfe")) == "Town01_\\xff\\xfe"
    assert manifest_text("a\\xff") == "a\\\\xff"  # a real backslash: not confused with a byte
    assert disk_path("a\\\\xff") == "a\\xff" and disk_path("a\\xff") == os.fsdecode(b"a\xff")
    assert manifest_text("Caf\u00e9") == "Caf\u00e9"  # valid UTF-8 is kept as it is
    assert undecodable_names(["0001.jpg", os.fsdecode(b"x\xff"), "Caf\u00e9"]) == 1


def test_file_bytes_sums_the_sizes_and_skips_missing_files(tmp_path):
    (tmp_path / "a").write_bytes(b"x" * 10)
    (tmp_path / "b").write_bytes(b"x" * 5)
    assert file_bytes(str(tmp_path), ["a", "b"]) == 15
    assert file_bytes(str(tmp_path), ["a", "gone", "b"]) == 15
    assert file_bytes(str(tmp_path / "no-folder"), ["a"]) == 0


# --- folder sizes (disk_bytes) --------------------------------------------------------------------


def _sized_files(folder, sizes):
    folder.mkdir()
    names = [f"{i:04d}.jpg" for i in range(len(sizes))]
    for name, size in zip(names, sizes, strict=True):
        (folder / name).write_bytes(b"x" * size)
    return names


def test_file_bytes_is_exact_up_to_the_sample_size(tmp_path):
    names = _sized_files(tmp_path / "rgb", [10 * i + 1 for i in range(SIZE_SAMPLE)])
    assert file_bytes(str(tmp_path / "rgb"), names) == sum(10 * i + 1 for i in range(SIZE_SAMPLE))


def test_file_bytes_of_a_large_folder_is_estimated_from_a_sample(tmp_path, monkeypatch):
    sizes = [100 + (i % 7) * 10 for i in range(200)]
    names = _sized_files(tmp_path / "rgb", sizes)
    stats = []
    real_stat = os.stat

    def counting_stat(path, *args, **kwargs):
        stats.append(path)
        return real_stat(path, *args, **kwargs)

    monkeypatch.setattr(os, "stat", counting_stat)
    estimate = file_bytes(str(tmp_path / "rgb"), names)
    exact = file_bytes(str(tmp_path / "rgb"), names, sample=None)
    monkeypatch.undo()
    assert len(stats) == SIZE_SAMPLE + len(names)  # the sample, then every file for the exact sum
    assert len(set(stats[:SIZE_SAMPLE])) == SIZE_SAMPLE  # distinct, evenly spaced names
    assert exact == sum(sizes)
    assert abs(estimate - exact) <= 0.05 * exact and estimate != 0


def test_file_bytes_of_equal_files_is_exact_and_a_missing_folder_is_zero(tmp_path):
    names = _sized_files(tmp_path / "lidar", [77] * 500)
    assert file_bytes(str(tmp_path / "lidar"), names) == 77 * 500
    assert file_bytes(str(tmp_path / "nothing"), names) == 0
    assert file_bytes(str(tmp_path / "lidar"), []) == 0


def test_a_folder_is_listed_only_when_the_matcher_looks_at_its_names(tmp_path, monkeypatch):
    """find_folders hands the matcher a lazily listed set: the PDM-Lite and Bench2Drive matchers
    decide by a route folder's own name first, so the routes of a usual tree are never listed."""
    from datacur.scanners.pdm_lite import _is_route_folder

    for route in ("S/Town12_Rep0_a", "S/Town13_Rep1_b", "T/odd_route"):
        (tmp_path / route / "measurements").mkdir(parents=True)
    listed = []
    real = os.listdir
    monkeypatch.setattr(os, "listdir", lambda path=".": listed.append(os.path.basename(path)) or real(path))
    found = find_folders(tmp_path, _is_route_folder)
    assert [os.path.relpath(path, tmp_path) for path in found] == [
        "S/Town12_Rep0_a",
        "S/Town13_Rep1_b",
        "T/odd_route",
    ]
    assert sorted(listed) == [
        "S",
        "T",
        "odd_route",
    ]  # the scenario folders, and the one route not named like one
    sizes = find_folders(tmp_path, lambda path, names: len(names) == 1 and "measurements" in set(names))
    assert len(sizes) == 3  # the set of names also iterates and has a length
