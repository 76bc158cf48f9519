"""The training integration under real torch: a DataLoader with 2 workers over ManifestDataset with
the sampler, and a 2-process gloo DDP run on CPU whose ranks draw disjoint indices.

Skipped without torch (the core package never imports it); `make test-torch` installs torch into its
own venv and runs this file.
"""

import numpy as np
import polars as pl
import pytest

torch = pytest.importorskip("torch")

from torch.utils.data import DataLoader  # noqa: E402

from datacur.filtering import filter_manifest_file  # noqa: E402
from datacur.indexing import index_dataset  # noqa: E402
from datacur.training import DistributedWeightedSampler, ManifestDataset  # noqa: E402

pytestmark = pytest.mark.torch

COLUMNS = ["target_speed", "brake", "steer", "target_point", "command", "rgb_path", "lidar_path"]


@pytest.fixture(scope="module")
def manifest(tmp_path_factory):
    from datacur.synth import synthesize

    root = tmp_path_factory.mktemp("torch") / "data"
    synthesize(root, routes=6, seed=2, frames=(40, 60), sensors=("rgb", "lidar"))
    raw = root.parent / "raw.parquet"
    index_dataset([root], raw, workers=1)
    filtered, _ = filter_manifest_file(raw, root.parent / "filtered.parquet")
    return filtered


def test_dataloader_with_two_workers_and_the_sampler(manifest):
    ds = ManifestDataset(manifest, columns=COLUMNS)
    weights = np.linspace(0.1, 3.0, len(ds))
    sampler = DistributedWeightedSampler(weights, num_samples=64, seed=1)
    sampler.set_epoch(2)
    loader = DataLoader(ds, batch_size=8, sampler=sampler, num_workers=2)
    batches = list(loader)
    assert len(batches) == 8
    indices = torch.cat([batch["index"] for batch in batches]).tolist()
    assert indices == list(sampler)
    for batch in batches:
        assert batch["speed_label"].shape == (8, 8) and batch["speed_label"].dtype == torch.float32
        assert batch["target_point"].shape == (8, 2)
        for j, row in enumerate(batch["index"].tolist()):
            item = ds[row]
            assert batch["rgb_path"][j] == item["rgb_path"]
            assert torch.allclose(batch["speed_label"][j], torch.from_numpy(item["speed_label"]))
            assert batch["target_speed"][j].item() == pytest.approx(item["target_speed"])


def _ddp_rank(rank: int, world: int, init_file: str, manifest: str, out: str) -> None:
    import torch.distributed as dist

    dist.init_process_group("gloo", init_method=f"file://{init_file}", rank=rank, world_size=world)
    ds = ManifestDataset(manifest, columns=COLUMNS)
    sampler = DistributedWeightedSampler(
        np.ones(len(ds)), num_replicas=world, rank=rank, replacement=False, seed=7
    )
    draws = {}
    for epoch in range(2):
        sampler.set_epoch(epoch)
        loader = DataLoader(ds, batch_size=4, sampler=sampler, num_workers=0)
        mine = torch.cat([batch["index"] for batch in loader]).tolist()
        gathered = [None] * world
        dist.all_gather_object(gathered, mine)
        draws[epoch] = gathered
    if rank == 0:
        import json

        with open(out, "w") as handle:
            json.dump({"draws": draws, "per_rank": len(sampler)}, handle)
    dist.barrier()
    dist.destroy_process_group()


def test_two_process_gloo_ddp_ranks_draw_disjoint_indices(manifest, tmp_path):
    import json

    import torch.multiprocessing as mp

    out = tmp_path / "draws.json"
    mp.spawn(_ddp_rank, args=(2, str(tmp_path / "init"), str(manifest), str(out)), nprocs=2, join=True)
    result = json.loads(out.read_text())
    rows = pl.read_parquet(manifest).height
    for epoch, (first, second) in result["draws"].items():
        assert len(first) == len(second) == result["per_rank"] == -(-rows // 2)
        draw = DistributedWeightedSampler(np.ones(rows), replacement=False, seed=7).draw(int(epoch)).tolist()
        if rows % 2 == 0:
            assert not set(first) & set(second)  # disjoint, and together exactly one epoch's draw
            assert sorted(first + second) == sorted(draw) == list(range(rows))
        else:  # one padded position repeats the draw's first index
            assert set(first) & set(second) <= {draw[0]}
        assert [x for pair in zip(first, second, strict=True) for x in pair][:rows] == draw
    assert result["draws"]["0"] != result["draws"]["1"]  # set_epoch reshuffles


def test_the_torch_examples_of_docs_training_run(tmp_path_factory):
    from test_training_docs import TORCH_BLOCKS, docs_manifests

    manifests = docs_manifests(tmp_path_factory)
    for number, block in enumerate(TORCH_BLOCKS):
        exec(compile(block, f"training.md[torch {number}]", "exec"), dict(manifests))
