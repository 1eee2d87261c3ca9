"""The methods a run can train: DMMGAN and the DMMGAN paper's two baselines.

Each method is a config dataclass (the ``[model]`` table of a run's TOML file) and a network
with DMMGAN's interface: ``model(observed_pose (B, T_obs, P), observed_hip (B, T_obs, 3))`` ->
``pose (B, N, T_pred, P)``, ``hip (B, N, T_pred, 3)``, normalised. The predictor, evaluation
and export therefore serve every method alike; only the training step differs (``train.py``).

- ``dmmgan``: :class:`~dmmgan.model.DMMGAN` (and its ablations, by ``train.variant``);
- ``dlow``: :class:`~dmmgan.dlow.DLow`, Adapted DLow, K diverse futures;
- ``stpotr``: :class:`~dmmgan.stpotr.STPOTR`, one deterministic future.
"""

from __future__ import annotations

from typing import Union

from torch import nn

from dmmgan.dlow import DLow, DLowConfig
from dmmgan.model import DMMGAN, ModelConfig
from dmmgan.stpotr import STPOTR, STPOTRConfig

MethodConfig = Union[ModelConfig, DLowConfig, STPOTRConfig]

METHODS: dict[str, type] = {"dmmgan": ModelConfig, "dlow": DLowConfig, "stpotr": STPOTRConfig}
_NETWORKS: dict[type, type[nn.Module]] = {ModelConfig: DMMGAN, DLowConfig: DLow, STPOTRConfig: STPOTR}


def build_model(config: MethodConfig) -> nn.Module:
    """The network of a (resolved) method config."""
    return _NETWORKS[type(config)](config)
