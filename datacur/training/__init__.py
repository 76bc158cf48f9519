"""Training integration: a dataset and a distributed weighted sampler over manifests (docs/training.md).

Pure Python and numpy: nothing here imports torch, yet both objects plug into a torch `DataLoader`
(`dataset=`, `sampler=`).
"""

from datacur.training.dataset import ManifestDataset
from datacur.training.sampler import DistributedWeightedSampler, manifest_weights, validate_weights

__all__ = [
    "DistributedWeightedSampler",
    "ManifestDataset",
    "manifest_weights",
    "validate_weights",
]
