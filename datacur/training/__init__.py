"""Training integration: a dataset and a distributed weighted sampler over manifests (docs/training.md).

Pure Python and numpy: nothing here imports torch, yet both objects plug into a torch `DataLoader`
(`dataset=`, `sampler=`).
"""

from datacur.training.dataset import ManifestDataset, absolute_roots
from datacur.training.sampler import DistributedWeightedSampler, manifest_weights, validate_weights

__all__ = [
    "DistributedWeightedSampler",
    "ManifestDataset",
    "absolute_roots",
    "manifest_weights",
    "validate_weights",
]
