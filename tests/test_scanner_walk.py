"""Frame numbers from folder listings: the fast per-route path must agree with parsing every name."""

import os

from hypothesis import given
from hypothesis import strategies as st

from datacur.scanners.walk import find_folders, frames_by_folder, frames_from_names

SUFFIXES = {"measurements": ".json.gz", "rgb": ".jpg", "lidar": ".laz"}


def test_frame_names_and_strays():
    names = ["0003.jpg", "0001.jpg", "notes.txt", "12.jpg", "x1.jpg", "0002.jpg.tmp", ".jpg", "7.JPG"]
    assert frames_from_names(names, ".jpg") == {3: "0003.jpg", 1: "0001.jpg", 12: "12.jpg"}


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
