"""PyTorch's own multi-process training: the same command runs under
``torchrun --nproc_per_node N``; gloo on CPU, nccl on CUDA. Without torchrun, one process."""

from __future__ import annotations

import os

import torch
import torch.distributed as dist


def setup(device: str = "cpu") -> tuple[int, int]:
    """(rank, world size); initialises the process group when started by torchrun:
    nccl when training on CUDA, gloo on CPU."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world > 1 and not dist.is_initialized():
        dist.init_process_group("nccl" if device == "cuda" else "gloo")
    return (dist.get_rank(), dist.get_world_size()) if dist.is_initialized() else (0, 1)


def wrap(model: torch.nn.Module) -> torch.nn.Module:
    if dist.is_initialized():
        return torch.nn.parallel.DistributedDataParallel(model)
    return model


def shard(batches: list, rank: int, world: int) -> list:
    """This rank's batches; every rank gets the same number, so all step together."""
    per_rank = len(batches) // world if world > 1 else len(batches)
    return batches[rank::world][:per_rank]


def barrier() -> None:
    if dist.is_initialized():
        dist.barrier()


def teardown() -> None:
    if dist.is_initialized():
        dist.destroy_process_group()


def same_weights(model: torch.nn.Module) -> bool:
    """Whether every rank holds the same parameters (DDP keeps them so; this checks it)."""
    if not dist.is_initialized():
        return True
    flat = torch.cat([p.detach().reshape(-1).double() for p in model.parameters()])
    checksum = torch.stack(
        [flat.sum(), (flat * torch.arange(len(flat), dtype=torch.float64)).sum()]
    )
    gathered = [torch.zeros_like(checksum) for _ in range(dist.get_world_size())]
    dist.all_gather(gathered, checksum)
    return all(torch.equal(g, gathered[0]) for g in gathered)
