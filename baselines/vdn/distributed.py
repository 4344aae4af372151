"""The torchrun side of training: this process's rank and device, and joining the process group."""

from __future__ import annotations

import os
from dataclasses import dataclass

import torch
import torch.distributed as dist


@dataclass(frozen=True)
class Distributed:
    """This process's place in a torchrun job: rank, world size, and its device."""

    rank: int = 0
    world_size: int = 1
    device: torch.device = torch.device("cpu")

    @property
    def main(self) -> bool:
        return self.rank == 0

    def barrier(self) -> None:
        if self.world_size > 1:
            dist.barrier()

    def mean(self, values: tuple[float, ...]) -> tuple[float, ...]:
        """The mean over ranks of each of `values` (the values themselves in a single process)."""
        if self.world_size == 1:
            return values
        t = torch.tensor(values, dtype=torch.float64, device=self.device)
        dist.all_reduce(t)
        return tuple((t / self.world_size).tolist())


def setup_distributed(device: str = "cpu") -> tuple[Distributed, bool]:
    """The torchrun environment (RANK, WORLD_SIZE, LOCAL_RANK) as a `Distributed`, joining its process group
    (gloo on CPU, nccl on CUDA) unless already joined; also whether this call joined it."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if device not in ("cpu", "cuda"):
        raise ValueError(f"device must be cpu or cuda, not {device!r}")
    if device == "cuda" and not torch.cuda.is_available():
        raise ValueError("device cuda: CUDA is not available here")
    local = int(os.environ.get("LOCAL_RANK", "0"))
    where = torch.device("cuda", local) if device == "cuda" else torch.device("cpu")
    if world == 1:
        return Distributed(device=where), False
    joined = False
    if not dist.is_initialized():
        if where.type == "cuda":
            torch.cuda.set_device(where)
        dist.init_process_group("nccl" if where.type == "cuda" else "gloo")
        joined = True
    return Distributed(dist.get_rank(), dist.get_world_size(), where), joined
