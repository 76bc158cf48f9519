"""datacur: decide which frames of a CARLA driving dataset to train on.

The public API is re-exported here lazily, so `import datacur` stays cheap::

    from datacur import read_manifest, index_dataset, filter_manifest
"""

__version__ = "0.1.0"

_API = {
    "read_manifest": "datacur.manifest",
    "scan_manifest": "datacur.manifest",
    "write_manifest": "datacur.manifest",
    "read_metadata": "datacur.manifest",
    "index_dataset": "datacur.indexing",
    "filter_manifest": "datacur.filtering",
    "compute_weights": "datacur.weighting",
    "two_hot_encode": "datacur.labels",
    "two_hot_decode": "datacur.labels",
    "speed_class_index": "datacur.labels",
    "write_report": "datacur.report",
    "synthesize": "datacur.synth",
    "DatacurError": "datacur.errors",
}

__all__ = ["__version__", *_API]


def __getattr__(name: str):
    if name in _API:
        import importlib

        return getattr(importlib.import_module(_API[name]), name)
    raise AttributeError(f"module 'datacur' has no attribute {name!r}")
