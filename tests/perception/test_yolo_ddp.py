"""DistributedDataParallel on CPU (gloo): two processes, a few steps, identical weights."""

from __future__ import annotations

import socket

import pytest

torch = pytest.importorskip("torch")
import torch.distributed as dist  # noqa: E402

from tests.perception.yolo_tinydata import write_dataset  # noqa: E402

pytestmark = pytest.mark.skipif(not dist.is_available() or not dist.is_gloo_available(), reason="no gloo backend")

TINY = [
    "detector.image_size=64",
    "detector.strides=[8,16]",
    "detector.width_multiple=0.125",
    "detector.num_threads=1",
    "train.batch_size=2",
    "train.warmup_steps=0",
]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_two_ranks_end_with_identical_weights(tmp_path):
    import torch.multiprocessing as mp

    from tests.perception.yolo_ddp_worker import worker

    data = write_dataset(tmp_path / "data", n_train=8, n_val=2, size=64, seed=5, n_objects=2)
    out, dump = tmp_path / "run", tmp_path / "dump"
    dump.mkdir()
    # 8 frames / (2 ranks x batch 2) = 2 steps per epoch; 2 epochs = 4 optimizer steps
    mp.spawn(worker, args=(2, _free_port(), str(data), str(out), str(dump), TINY, 2), nprocs=2, join=True)
    r0 = torch.load(dump / "rank0.pt", weights_only=True)
    r1 = torch.load(dump / "rank1.pt", weights_only=True)
    assert r0["world"] == r1["world"] == 2 and r0["steps"] == r1["steps"] == 4
    for part in ("model", "ema"):
        assert r0[part].keys() == r1[part].keys()
        for k in r0[part]:
            assert torch.equal(r0[part][k], r1[part][k]), (part, k)
    # each rank read its own shard of every epoch
    e0, e1 = r0["seen"], r1["seen"]
    assert len(e0) == len(e1) == 8
    assert set(e0[:4]).isdisjoint(e1[:4]) and set(e0[4:]).isdisjoint(e1[4:])
    # rank 0 alone wrote the run; the weights moved away from the initial ones
    ck = torch.load(out / "last.pt", map_location="cpu", weights_only=True)
    assert ck["global_step"] == 4
    assert all(torch.equal(ck["model"][k], r0["model"][k]) for k in ck["model"])
    assert (out / "best.pt").exists() and (out / "metrics.jsonl").read_text().count("\n") == 2
    # training happened: BatchNorm statistics left their initial zeros (and were synced)
    means = [v for k, v in r0["model"].items() if k.endswith("running_mean")]
    assert means and all(torch.any(m != 0) for m in means)
