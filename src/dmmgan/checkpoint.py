"""Self-describing, safely loaded, atomically written checkpoints.

A checkpoint is one file written by ``torch.save`` and read back with
``torch.load(weights_only=True)``, which only rebuilds tensors and plain containers, so
loading never unpickles arbitrary objects. It holds:

- ``format``, ``format_version`` and ``package_version``;
- ``config`` (the resolved :class:`~dmmgan.config.RunConfig` as a dict), ``protocol``,
  ``skeleton`` and the ``normalizer`` statistics: everything needed to rebuild and use the model;
- ``model``, the weights that predict (and, for training, ``critic``, ``optimizers``, ``rng``
  and ``state``: the step, the elapsed time and the best validation score). A run with
  ``train.ema_decay`` predicts with the moving average of its weights: its ``model`` is that
  average, and for training it also holds ``trained_model``, the weights the optimizer trains,
  and ``average_count``, the steps the average holds.

Files are written to a temporary name in the same folder and renamed into place, so a run
killed halfway leaves the previous checkpoint intact. A SHA-256 ``checksum`` of every tensor's
bytes is stored beside them and verified on load, so a file whose bytes were damaged (a bad
disk, a partial copy) is refused instead of loading as garbage weights.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path
from typing import Any

import torch

from dmmgan import __version__

FORMAT = "dmmgan-checkpoint"
FORMAT_VERSION = 1
REQUIRED = ("config", "protocol", "skeleton", "normalizer", "model", "state")


class CheckpointError(ValueError):
    """A checkpoint that is missing, corrupt, or does not fit what it is loaded into."""


def save_checkpoint(path: str | Path, payload: dict[str, Any]) -> None:
    """Write ``payload`` (plain containers and tensors) atomically to ``path``."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    content = {"format": FORMAT, "format_version": FORMAT_VERSION,
               "package_version": __version__, **payload, "checksum": tensor_checksum(payload)}
    handle, temporary = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(handle, "wb") as file:
            torch.save(content, file)
            file.flush()
            os.fsync(file.fileno())
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise


def load_checkpoint(path: str | Path) -> dict[str, Any]:
    """Read a checkpoint safely and check that it is a complete dmmgan checkpoint."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"checkpoint {str(path)!r} does not exist")
    try:
        content = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as error:  # torch raises many kinds for truncated or foreign files
        raise CheckpointError(
            f"checkpoint {str(path)!r} is corrupt or not a dmmgan checkpoint ({type(error).__name__}: "
            f"{str(error).splitlines()[0] if str(error) else ''})"
        ) from error
    if not isinstance(content, dict) or content.get("format") != FORMAT:
        raise CheckpointError(f"{str(path)!r} is not a dmmgan checkpoint")
    if content.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(
            f"checkpoint {str(path)!r} has format version {content.get('format_version')}, but "
            f"this dmmgan ({__version__}) reads version {FORMAT_VERSION}"
        )
    missing = [key for key in REQUIRED if key not in content]
    if missing:
        raise CheckpointError(f"checkpoint {str(path)!r} lacks {', '.join(missing)}")
    stored = content.pop("checksum", None)  # older checkpoints have none
    if stored is not None and stored != tensor_checksum(
            {key: value for key, value in content.items()
             if key not in ("format", "format_version", "package_version")}):
        raise CheckpointError(f"checkpoint {str(path)!r} is corrupt: its tensors do not match "
                              "the checksum stored with them")
    return content


def tensor_checksum(payload: Any) -> str:
    """SHA-256 over the bytes of every tensor in ``payload`` (nested dicts and lists), in a
    fixed order, with the keys that lead to each."""
    digest = hashlib.sha256()

    def visit(value: Any, where: str) -> None:
        if isinstance(value, torch.Tensor):
            digest.update(where.encode())
            digest.update(value.detach().cpu().contiguous().view(-1).view(torch.uint8).numpy().tobytes())
        elif isinstance(value, dict):
            for key in sorted(value, key=str):
                visit(value[key], f"{where}/{key}")
        elif isinstance(value, (list, tuple)):
            for index, item in enumerate(value):
                visit(item, f"{where}/{index}")

    visit(payload, "")
    return digest.hexdigest()


def load_state(module: torch.nn.Module, state: dict[str, torch.Tensor], *, what: str, path: str | Path) -> None:
    """``module.load_state_dict(state)``, with a clear error when the shapes or names differ."""
    try:
        module.load_state_dict(state)
    except RuntimeError as error:
        lines = str(error).splitlines()
        raise CheckpointError(
            f"the {what} weights in {str(path)!r} do not match its config "
            f"({'; '.join(line.strip() for line in lines[1:4])})"
        ) from error
