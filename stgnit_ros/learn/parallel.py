"""Data-parallel training (DDP under ``torchrun``, gloo on CPU): this process's rank, sums over ranks, batch shares."""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
import torch
import torch.distributed as dist


@dataclass
class Parallel:
    """This process's place in data-parallel training (``torchrun``; one process = rank 0 of 1)."""

    rank: int = 0
    world: int = 1

    @classmethod
    def from_env(cls) -> Parallel:
        """Join the ``torchrun`` process group (gloo: CPU) when ``WORLD_SIZE`` > 1."""
        world = int(os.environ.get("WORLD_SIZE", "1"))
        if world <= 1:
            return cls()
        if not dist.is_initialized():
            dist.init_process_group("gloo")
        return cls(dist.get_rank(), dist.get_world_size())

    def sum(self, values: list[float]) -> list[float]:
        """Element-wise sum of ``values`` over the ranks."""
        if self.world == 1:
            return list(values)
        t = torch.tensor(values, dtype=torch.float64)
        dist.all_reduce(t)
        return t.tolist()

    def shard(self, indices: np.ndarray) -> np.ndarray:
        """This rank's share of a global batch (every rank draws the same global batch)."""
        return indices[self.rank :: self.world]
