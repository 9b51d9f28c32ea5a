"""One training process among `torchrun`'s: its rank, its share of a batch, DDP and reductions."""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass

import torch
import torch.distributed as dist
from torch import nn

BACKEND = "gloo"


class DistributedError(RuntimeError):
    """The process group could not be joined; the message says what the environment held."""


@dataclass(frozen=True, slots=True)
class Process:
    rank: int
    world_size: int

    @classmethod
    def single(cls) -> Process:
        return cls(0, 1)

    @classmethod
    def from_env(cls) -> Process:
        """The process `torchrun` started (joining its group), else `single()`."""
        world = int(os.environ.get("WORLD_SIZE", "1") or 1)
        if world <= 1:
            return cls.single()
        if not dist.is_initialized():
            try:
                dist.init_process_group(BACKEND)
            except (RuntimeError, ValueError) as exc:
                raise DistributedError(
                    f"cannot join the {BACKEND} process group (RANK={os.environ.get('RANK')!r}, "
                    f"WORLD_SIZE={world}, MASTER_ADDR={os.environ.get('MASTER_ADDR')!r}): {exc}"
                ) from exc
        return cls(dist.get_rank(), dist.get_world_size())

    @property
    def is_main(self) -> bool:
        return self.rank == 0

    @property
    def distributed(self) -> bool:
        return self.world_size > 1

    def share(self, items: Sequence[int]) -> list[int]:
        """This process's items of a batch: every world_size-th, from its rank."""
        return list(items[self.rank :: self.world_size])

    def wrap(self, module: nn.Module) -> nn.Module:
        """DDP around `module` when distributed (it broadcasts rank 0's weights), else itself."""
        if not self.distributed:
            return module
        return nn.parallel.DistributedDataParallel(module)

    def sum_scalar(self, value: float) -> float:
        """`value` summed over all processes."""
        if not self.distributed:
            return value
        t = torch.tensor([value], dtype=torch.float64)
        dist.all_reduce(t)
        return float(t.item())

    def barrier(self) -> None:
        if self.distributed:
            dist.barrier()

    def close(self) -> None:
        """Leave the process group (when this process joined one)."""
        if self.distributed and dist.is_initialized():
            dist.destroy_process_group()
