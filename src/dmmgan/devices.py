"""Where the networks run and in what precision: ``--device`` and ``--precision``.

- devices: ``cpu``, ``cuda`` (or ``cuda:N``), and ``auto``, which is ``cuda`` when torch sees a
  GPU and ``cpu`` otherwise. Asking for ``cuda`` without one is an error, not a silent CPU run.
- precisions: ``fp32`` (the default, and what every reported number used), and ``bf16``:
  :func:`autocast` runs the matrix products in bfloat16 (``torch.autocast``), the weights,
  optimizer states and losses stay in float32. bfloat16 has float32's range, so no loss
  scaling is needed. It pays on GPUs with bfloat16 units (A100, H100); on most CPUs it is
  slower than fp32 and is there to test the code path.

Checkpoints always hold CPU tensors and load on any device.

>>> import torch
>>> resolve_device("cpu")
device(type='cpu')
>>> with autocast(torch.device("cpu"), "bf16"):
...     (torch.ones(2, 2) @ torch.ones(2, 2)).dtype
torch.bfloat16
"""

from __future__ import annotations

import contextlib
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # torch is imported when used, so the command line's --help stays quick
    import torch

DEVICES = ("cpu", "cuda", "auto")
PRECISIONS = ("fp32", "bf16")


def resolve_device(device: str | torch.device) -> torch.device:
    """``cpu``, ``cuda``, ``cuda:N`` or ``auto`` -> a :class:`torch.device`; CUDA asked for
    but not available is a ``ValueError`` that says why."""
    import torch

    if isinstance(device, torch.device):
        name = str(device)
    elif isinstance(device, str):
        name = device.strip().lower()
    else:
        raise ValueError(f"device must be one of {', '.join(DEVICES)} (or cuda:N), got {device!r}")
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cpu":
        return torch.device("cpu")
    if name == "cuda" or name.startswith("cuda:"):
        if not torch.cuda.is_available():
            build = ("this torch has no CUDA support (a CPU-only build)" if torch.version.cuda is None
                     else "torch sees no GPU (check the driver and CUDA_VISIBLE_DEVICES)")
            raise ValueError(f"device {name!r} was asked for, but {build}; use --device cpu "
                             "or --device auto")
        try:
            resolved = torch.device(name)
        except RuntimeError as error:
            raise ValueError(f"device {name!r} is not a valid CUDA device: {error}") from None
        if resolved.index is not None and resolved.index >= torch.cuda.device_count():
            raise ValueError(f"device {name!r}: only {torch.cuda.device_count()} GPUs are visible")
        return resolved
    raise ValueError(f"unknown device {device!r}; valid: {', '.join(DEVICES)} (or cuda:N)")


def check_precision(precision: str) -> str:
    """``precision`` if it is one of :data:`PRECISIONS`, else a ``ValueError``."""
    if precision not in PRECISIONS:
        raise ValueError(f"unknown precision {precision!r}; valid: {', '.join(PRECISIONS)}")
    return precision


def autocast(device: torch.device, precision: str) -> contextlib.AbstractContextManager:
    """The context for forward passes and losses: bfloat16 autocast on ``device``'s kind for
    ``bf16``, nothing for ``fp32``. Backward passes run outside it."""
    import torch

    if check_precision(precision) == "fp32":
        return contextlib.nullcontext()
    return torch.autocast(device.type, dtype=torch.bfloat16)
