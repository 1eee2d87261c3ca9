"""Data-parallel training over K processes: ``torchrun --nproc_per_node K -m dmmgan train``.

Every process holds the whole model and the same random generator of the run (the
``sampler``). Each step, all processes draw the same random numbers for the whole global
batch of ``B`` windows (which windows, the noise, the critic's samples and interpolations)
and each keeps its own ``B / K`` rows (:meth:`Processes.rows`). After each backward pass the
gradients are averaged over the processes (:func:`average_gradients`) before clipping and the
optimizer step, so every process applies the same update, and since every loss is a mean over
the batch's rows, that update is the one a single process would make from the whole global
batch (up to float rounding; ``tests/test_distributed.py`` checks this).

The gradients are averaged by one explicit ``all_reduce`` per optimizer step rather than by
``DistributedDataParallel``: DMMGAN's step runs the generator several times per backward
(samples, hip roll-outs, the teacher-forced roll-out), updates a critic whose gradient penalty
is a double backward (``create_graph``), and DLow freezes its CVAE halfway; DDP's hooks assume
one forward per backward and no double backward, and its bucketing buys little for models this
small. Processes talk over gloo on CPU and NCCL on GPU.

Only rank 0 validates and writes logs and checkpoints; the others wait at the next collective.
"""

from __future__ import annotations

import os
import subprocess
import sys
from collections.abc import Iterable
from dataclasses import dataclass

import torch
import torch.distributed as dist

# Set by torchrun (torch.distributed.run) in every process it starts.
ENVIRONMENT = ("RANK", "WORLD_SIZE", "LOCAL_RANK")


@dataclass(frozen=True)
class Processes:
    """This process's place among the run's ``world_size`` processes (1: no distribution)."""

    rank: int = 0
    world_size: int = 1
    local_rank: int = 0

    @classmethod
    def from_environment(cls) -> "Processes":
        """The torchrun variables, or one process when they are unset."""
        if "WORLD_SIZE" not in os.environ:
            return cls()
        try:
            rank, world, local = (int(os.environ[name]) for name in ENVIRONMENT)
        except (KeyError, ValueError) as error:
            raise ValueError(f"the torchrun environment is incomplete or invalid ({error}): "
                             f"{', '.join(ENVIRONMENT)} must all be integers") from None
        return cls(rank=rank, world_size=world, local_rank=local)

    @property
    def distributed(self) -> bool:
        return self.world_size > 1

    @property
    def is_main(self) -> bool:
        """Rank 0: the process that validates and writes the run folder."""
        return self.rank == 0

    def rows(self, batch_size: int) -> slice:
        """This process's rows of a global batch of ``batch_size``."""
        if batch_size % self.world_size:
            raise ValueError(f"train.batch_size {batch_size} does not split evenly over "
                             f"{self.world_size} processes; choose a multiple of {self.world_size}")
        share = batch_size // self.world_size
        return slice(self.rank * share, (self.rank + 1) * share)

    def start(self, device: torch.device) -> bool:
        """Join the process group (gloo on CPU, NCCL on CUDA) unless one process or already
        joined; returns whether this call joined it (and :meth:`stop` should leave it)."""
        if not self.distributed or dist.is_initialized():
            return False
        if device.type == "cuda":
            torch.cuda.set_device(device)
        dist.init_process_group("nccl" if device.type == "cuda" else "gloo",
                                rank=self.rank, world_size=self.world_size)
        return True

    def stop(self) -> None:
        if dist.is_initialized():
            dist.destroy_process_group()


def average_gradients(parameters: Iterable[torch.nn.Parameter], processes: Processes) -> None:
    """Replace every gradient by its mean over the processes, in one ``all_reduce``.

    A parameter that got no gradient in any process keeps ``None`` (so Adam skips it, as a
    single process would); one that got a gradient in some processes only (a sample chosen in
    one share of the batch) counts zero in the others."""
    if not processes.distributed:
        return
    parameters = [p for p in parameters if p.requires_grad]
    if not parameters:
        return
    device = parameters[0].device
    present = torch.tensor([p.grad is not None for p in parameters], dtype=torch.float32,
                           device=device)
    flat = torch.cat([present] + [(p.grad if p.grad is not None else torch.zeros_like(p)).flatten()
                                  for p in parameters])
    dist.all_reduce(flat)
    present, flat = flat[:len(parameters)] > 0, flat[len(parameters):] / processes.world_size
    offset = 0
    for parameter, has_gradient in zip(parameters, present.tolist()):
        count = parameter.numel()
        if has_gradient:
            parameter.grad = flat[offset:offset + count].view_as(parameter).clone()
        offset += count


def average_values(values: dict[str, float], processes: Processes,
                   device: torch.device) -> dict[str, float]:
    """The mean of each logged value over the processes (the same keys in every process)."""
    if not processes.distributed:
        return values
    flat = torch.tensor(list(values.values()), dtype=torch.float64, device=device)
    dist.all_reduce(flat)
    return dict(zip(values, (flat / processes.world_size).tolist()))


def mean_count(count: torch.Tensor, processes: Processes) -> torch.Tensor:
    """The mean over the processes of a scalar ``count`` (such as a number of valid terms),
    at least ``1 / world_size`` (one in the whole batch)."""
    if not processes.distributed:
        return count.clamp_min(1)
    total = count.detach().to(torch.float64).clone()
    dist.all_reduce(total)
    return (total.clamp_min(1) / processes.world_size).to(torch.float32)


def broadcast_value(value: float, processes: Processes, device: torch.device) -> float:
    """Rank 0's ``value`` in every process (the elapsed time, so all agree on stopping)."""
    if not processes.distributed:
        return value
    flat = torch.tensor([value], dtype=torch.float64, device=device)
    dist.broadcast(flat, src=0)
    return float(flat.item())


def broadcast_modules(modules: Iterable[torch.nn.Module | None], processes: Processes) -> None:
    """Rank 0's parameters and buffers in every process (they are built identically from the
    seed; this makes sure)."""
    if not processes.distributed:
        return
    for module in modules:
        if module is not None:
            for tensor in [*module.parameters(), *module.buffers()]:
                dist.broadcast(tensor.data, src=0)


def gather(value: object, processes: Processes) -> list[object]:
    """``[value of rank 0, value of rank 1, ...]`` in every process."""
    if not processes.distributed:
        return [value]
    values: list[object] = [None] * processes.world_size
    dist.all_gather_object(values, value)
    return values


def barrier(processes: Processes) -> None:
    if processes.distributed:
        dist.barrier()


def launch(nproc: int, arguments: list[str]) -> int:
    """Run ``python -m dmmgan ARGUMENTS`` in ``nproc`` processes through torchrun on this
    machine; returns its exit status."""
    command = [sys.executable, "-m", "torch.distributed.run", "--standalone",
               f"--nproc_per_node={nproc}", "-m", "dmmgan", *arguments]
    environment = dict(os.environ)
    environment.setdefault("OMP_NUM_THREADS", "1")  # torchrun's own default, without its warning
    return subprocess.call(command, env=environment)
