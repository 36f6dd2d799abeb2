"""Training on several processes with ``torch.distributed``, as ``torchrun`` starts them.

``torchrun --nproc_per_node=N -m mimetic train bc ...`` sets ``RANK``, ``WORLD_SIZE``,
``LOCAL_RANK``, ``MASTER_ADDR`` and ``MASTER_PORT`` in each process; :func:`setup` reads them
and joins the process group (``nccl`` when CUDA is present, else ``gloo``). Without them
training runs in one process and nothing here is initialised. The trainer wraps the policy in
``DistributedDataParallel``, so gradients are averaged over ranks after every backward pass;
only rank 0 writes the run directory and checkpoints. End every run with :func:`teardown`
(a barrier, then ``destroy_process_group``): processes that exit without it abort at exit.

Restarts (``torchrun --max-restarts N``): torchrun's agent keeps one key-value store across
all attempts, and torch does not scope the process group's keys by attempt, so a restarted
rank can read a dead rank's address and fail to connect (pytorch/pytorch#135712). On one
node, where every worker sees the same ``TORCHELASTIC_RESTART_COUNT``, :func:`setup` scopes
the keys by it; a multi-node job that restarts should run torchrun with
``TORCH_DISABLE_SHARE_RDZV_TCP_STORE=1`` (a fresh store per attempt).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import torch


@dataclass(frozen=True)
class DistributedContext:
    """This process's place in the job."""

    rank: int = 0
    world_size: int = 1
    local_rank: int = 0
    backend: str = "none"

    @property
    def is_main(self) -> bool:
        """Rank 0, the only writer."""
        return self.rank == 0

    @property
    def enabled(self) -> bool:
        return self.world_size > 1


def _check_cuda(device: str) -> None:
    if device == "cuda" and not torch.cuda.is_available():
        raise ValueError("device: 'cuda' was asked for but torch sees no GPU; use "
                         "--trainer.device cpu (or auto)")


def launched_by_torchrun() -> bool:
    return "WORLD_SIZE" in os.environ and "RANK" in os.environ


def setup(device: str = "auto") -> DistributedContext:
    """Join the process group torchrun described (a no-op context in a plain process)."""
    _check_cuda(device)
    if not launched_by_torchrun():
        return DistributedContext()
    import torch.distributed as dist

    world = int(os.environ["WORLD_SIZE"])
    rank = int(os.environ["RANK"])
    local = int(os.environ.get("LOCAL_RANK", "0"))
    use_cuda = device == "cuda" or (device == "auto" and torch.cuda.is_available())
    backend = "nccl" if use_cuda else "gloo"
    if not dist.is_initialized():
        if use_cuda:
            torch.cuda.set_device(local)
        store = _attempt_store(world, rank)
        if store is None:
            dist.init_process_group(backend=backend)
        else:
            dist.init_process_group(backend=backend, store=store, rank=rank, world_size=world)
    return DistributedContext(rank=rank, world_size=world, local_rank=local, backend=backend)


def _attempt_store(world: int, rank: int) -> Any:
    """torchrun's shared store with this restart attempt's own key prefix, where all workers
    agree on the attempt (one node); None to let torch join by ``env://`` as usual."""
    import sys

    import torch.distributed as dist
    from torch.distributed.constants import default_pg_timeout

    if os.environ.get("TORCHELASTIC_USE_AGENT_STORE") != "True":
        return None  # the store is made afresh for each attempt
    attempt = os.environ.get("TORCHELASTIC_RESTART_COUNT", "0")
    if os.environ.get("GROUP_WORLD_SIZE", "1") != "1":
        if attempt != "0" and rank == 0:
            print("mimetic: a restarted multi-node job shares torchrun's store with the failed "
                  "attempt (pytorch/pytorch#135712); if joining the process group fails, run "
                  "torchrun with TORCH_DISABLE_SHARE_RDZV_TCP_STORE=1", file=sys.stderr)
        return None  # each node counts its own restarts: no prefix all workers agree on
    store = dist.TCPStore(os.environ["MASTER_ADDR"], int(os.environ["MASTER_PORT"]), world,
                          is_master=False, timeout=default_pg_timeout)
    return dist.PrefixStore(f"mimetic/attempt_{attempt}/default_pg", store)


def teardown(context: DistributedContext) -> None:
    """Barrier, then leave the process group (no-op without one)."""
    import torch.distributed as dist

    if context.enabled and dist.is_initialized():
        dist.barrier()
        dist.destroy_process_group()


def broadcast_object(value: Any, context: DistributedContext) -> Any:
    """Rank 0's ``value`` on every rank."""
    if not context.enabled:
        return value
    import torch.distributed as dist

    holder = [value]
    dist.broadcast_object_list(holder, src=0)
    return holder[0]


def gather_objects(value: Any, context: DistributedContext) -> list[Any]:
    """Every rank's ``value``, in rank order, on every rank."""
    if not context.enabled:
        return [value]
    import torch.distributed as dist

    out: list[Any] = [None] * context.world_size
    dist.all_gather_object(out, value)
    return out


def mean_over_ranks(values: dict[str, torch.Tensor], context: DistributedContext
                    ) -> dict[str, float]:
    """Scalar metrics averaged over ranks (one all-reduce for all of them)."""
    if not values:
        return {}
    names = sorted(values)
    stacked = torch.stack([values[n].detach().float().reshape(()) for n in names])
    if context.enabled:
        import torch.distributed as dist

        dist.all_reduce(stacked)
        stacked /= context.world_size
    return {n: float(v) for n, v in zip(names, stacked.cpu().tolist(), strict=True)}


def resolve_device(device: str, context: DistributedContext) -> torch.device:
    """The device of this rank: ``auto`` takes CUDA (the rank's own GPU) when present."""
    if device == "cuda" or (device == "auto" and torch.cuda.is_available()):
        _check_cuda(device)
        return torch.device("cuda", context.local_rank)
    return torch.device("cpu")
