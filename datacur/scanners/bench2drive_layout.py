"""The Bench2Drive layout (docs/formats/bench2drive.md): the clip folder name and the sensor
folders of a clip. Standard library only: finding and fingerprinting clips
(datacur.scanners.bench2drive) and reading them (datacur.scanners.bench2drive_scan) share it.
"""

from __future__ import annotations

import re

CLIP_NAME = re.compile(
    r"^(?P<scenario>.+)_(?P<town>Town\d+(?:HD)?)_Route(?P<route_id>\d+)_Weather(?P<weather>\d+)$"
)
CAMERAS = ("rgb_front", "rgb_front_left", "rgb_front_right", "rgb_back", "rgb_back_left", "rgb_back_right")
#: (folder relative to the clip, file suffix, path column or None when only used to find frames).
SENSOR_FOLDERS = (
    ("anno", ".json.gz", "anno_path"),
    *[(f"camera/{camera}", ".jpg", f"{camera}_path") for camera in CAMERAS],
    ("camera/rgb_top_down", ".jpg", "rgb_top_down_path"),
    *[
        (f"camera/{kind}_{view}", ".png", None)
        for kind in ("depth", "semantic", "instance")
        for view in [c.removeprefix("rgb_") for c in CAMERAS]
    ],
    ("lidar", ".laz", "lidar_path"),
    ("radar", ".h5", "radar_path"),
    ("expert_assessment", ".npz", "expert_assessment_path"),
)
#: The folders whose stats fingerprint a settled clip: every sensor folder and `camera/` above them.
FINGERPRINT_FOLDERS = ("camera", *(folder for folder, _, _ in SENSOR_FOLDERS))
