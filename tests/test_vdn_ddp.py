"""Multi-process VDN training: the sharded epoch sampler, and two gloo processes training (and resuming) in step."""

import csv
import os
import socket

import pytest
import torch
import torch.multiprocessing as mp

from baselines.vdn import train as train_module
from baselines.vdn.checkpoint import read_checkpoint
from baselines.vdn.configs import VDNConfig
from baselines.vdn.data import EpochSampler, ShardedEpochSampler
from baselines.vdn.train import TrainOptions, train
from vdn_tiny_dataset import make_tiny_dataset

TINY = VDNConfig("tiny", "resnet18", input_size=64, deconv_filters=16, epochs=2, batch_size=4, val_every=2)


pytestmark = pytest.mark.usefixtures("one_thread")


@pytest.mark.parametrize("world", [2, 3])
def test_shards_are_disjoint_equal_and_follow_the_epoch_permutation(world):
    order = EpochSampler(23, seed=5, epoch=2).order()
    shards = [ShardedEpochSampler(23, 5, 2, rank, world).shard() for rank in range(world)]
    assert all(len(s) == 23 // world for s in shards)
    assert len(set().union(*shards)) == world * (23 // world)
    assert [s[k] for k in range(23 // world) for s in shards] == order[:world * (23 // world)]
    resumed = ShardedEpochSampler(23, 5, 2, 1, world, start=2)
    assert list(resumed) == [(2, i) for i in shards[1][2:]] and len(resumed) == len(shards[1]) - 2
    with pytest.raises(ValueError, match="rank 2"):
        ShardedEpochSampler(23, 5, 2, 2, 2)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _rank(rank: int, world: int, port: int, root, out, stop_after_steps, resume, dump) -> None:
    """One torchrun-like process: the environment torchrun sets, then `train`; rank 1 dumps its final weights."""
    os.environ.update(RANK=str(rank), LOCAL_RANK=str(rank), WORLD_SIZE=str(world), MASTER_ADDR="127.0.0.1",
                      MASTER_PORT=str(port))
    torch.set_num_threads(1)
    replicas = []

    class Recording(train_module.DistributedDataParallel):
        def __init__(self, module, **kwargs):
            super().__init__(module, **kwargs)
            replicas.append(module)

    train_module.DistributedDataParallel = Recording
    train(TINY, TrainOptions(data=root, out=out, precision="fp32", workers=0, checkpoint_every=0, progress=False,
                             stop_after_steps=stop_after_steps, resume=resume))
    if rank == 1:
        torch.save({k: v for k, v in replicas[0].named_parameters()}, dump)


def _launch(root, out, tmp_path, stop_after_steps=None, resume=False):
    dump = tmp_path / f"rank1-{out.name}-{stop_after_steps}-{resume}.pt"
    mp.start_processes(_rank, args=(2, _free_port(), root, out, stop_after_steps, resume, dump), nprocs=2,
                       start_method="spawn")
    return torch.load(dump, weights_only=True)


@pytest.mark.slow
def test_two_gloo_processes_train_in_step_and_resume_exactly(tmp_path):
    root = make_tiny_dataset(tmp_path / "data", images_per_split=(16, 2, 1))
    straight = tmp_path / "straight"
    rank1 = _launch(root, straight, tmp_path)
    last = read_checkpoint(straight / "last.pt")
    assert len(last["train"]["history"]) == TINY.epochs and last["train"]["world_size"] == 2 and last["meta"]["world_size"] == 2
    # DDP keeps the replicas' parameters identical: rank 0 saved what rank 1 holds.
    for name, value in rank1.items():
        assert torch.equal(value, last["state_dict"][name]), name
    rows = list(csv.DictReader(open(straight / "log.csv")))
    assert [r["epoch"] for r in rows] == ["1", "2"] and rows[-1]["ap_kp"] != ""
    assert {p.name for p in straight.iterdir()} == {"last.pt", "best.pt", "log.csv", "curves.png"}

    # Killed after one step, resumed by both processes: ends where the uninterrupted run did.
    split = tmp_path / "split"
    _launch(root, split, tmp_path, stop_after_steps=1)
    assert read_checkpoint(split / "last.pt")["train"]["step"] == 1
    _launch(root, split, tmp_path, resume=True)
    resumed = read_checkpoint(split / "last.pt")
    for name, value in last["state_dict"].items():
        assert torch.equal(value, resumed["state_dict"][name]), name
    assert [r["loss"] for r in csv.DictReader(open(split / "log.csv"))] == [r["loss"] for r in rows]


def test_resume_with_another_process_count_is_refused(tmp_path):
    root = make_tiny_dataset(tmp_path / "data", images_per_split=(4, 1, 1))
    out = tmp_path / "run"
    options = dict(data=root, out=out, precision="fp32", workers=0, checkpoint_every=0, progress=False)
    train(TINY.with_overrides(batch_size=2), TrainOptions(**options, stop_after_steps=1))
    ckpt = read_checkpoint(out / "last.pt")
    ckpt["train"]["world_size"] = 2
    torch.save(ckpt, out / "last.pt")
    with pytest.raises(ValueError, match="used 2 processes, not 1"):
        train(TINY.with_overrides(batch_size=2), TrainOptions(**options, resume=True))
