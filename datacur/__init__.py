"""datacur: decide which frames of a CARLA driving dataset to train on.

The public API is re-exported here lazily, so `import datacur` stays cheap::

    from datacur import read_manifest, index_dataset, filter_manifest
"""

from typing import TYPE_CHECKING, Any

from datacur._version import __version__

_API = {
    "read_manifest": "datacur.manifest",
    "scan_manifest": "datacur.manifest",
    "write_manifest": "datacur.manifest",
    "read_metadata": "datacur.manifest",
    "path_expr": "datacur.manifest",
    "disk_path": "datacur.manifest",
    "index_dataset": "datacur.indexing",
    "filter_manifest": "datacur.filtering",
    "compute_weights": "datacur.weighting",
    "two_hot_encode": "datacur.labels",
    "two_hot_decode": "datacur.labels",
    "speed_class_index": "datacur.labels",
    "write_report": "datacur.report",
    "synthesize": "datacur.synth",
    "compute_metrics": "datacur.metrics",
    "ManifestDataset": "datacur.training",
    "DistributedWeightedSampler": "datacur.training",
    "manifest_weights": "datacur.training",
    "split_manifest_file": "datacur.splits",
    "overlap_manifests": "datacur.splits",
    "validate": "datacur.validation.run",
    "DatacurError": "datacur.errors",
}

__all__ = ["__version__", *_API]

if TYPE_CHECKING:  # the real signatures for type checkers; at run time `__getattr__` imports on use
    from datacur.errors import DatacurError as DatacurError
    from datacur.filtering import filter_manifest as filter_manifest
    from datacur.indexing import index_dataset as index_dataset
    from datacur.labels import speed_class_index as speed_class_index
    from datacur.labels import two_hot_decode as two_hot_decode
    from datacur.labels import two_hot_encode as two_hot_encode
    from datacur.manifest import path_expr as path_expr
    from datacur.manifest import read_manifest as read_manifest
    from datacur.manifest import read_metadata as read_metadata
    from datacur.manifest import scan_manifest as scan_manifest
    from datacur.manifest import write_manifest as write_manifest
    from datacur.metrics import compute_metrics as compute_metrics
    from datacur.report import write_report as write_report
    from datacur.scanners.walk import disk_path as disk_path  # datacur.manifest re-exports it
    from datacur.splits import overlap_manifests as overlap_manifests
    from datacur.splits import split_manifest_file as split_manifest_file
    from datacur.synth import synthesize as synthesize
    from datacur.training import DistributedWeightedSampler as DistributedWeightedSampler
    from datacur.training import ManifestDataset as ManifestDataset
    from datacur.training import manifest_weights as manifest_weights
    from datacur.validation.run import validate as validate
    from datacur.weighting import compute_weights as compute_weights


def __getattr__(name: str) -> Any:
    if name in _API:
        import importlib

        return getattr(importlib.import_module(_API[name]), name)
    raise AttributeError(f"module 'datacur' has no attribute {name!r}")
