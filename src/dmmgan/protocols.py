"""Evaluation protocols: frame rate, observed and predicted lengths, number of samples.

See ``EVALUATION.md`` in the project docs. ``dmmgan`` and ``dlow`` read 50 Hz source data
(Human3.6M), ``humaneva`` 60 Hz (HumanEva-I, as DLow defines its benchmark).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any


@dataclass(frozen=True)
class Protocol:
    """How windows are cut and how many futures are predicted.

    ``frame_step`` subsamples the source: the model sees every ``frame_step``-th frame, so its
    rate is ``source_fps / frame_step``. Lengths are in model frames.
    """

    name: str
    source_fps: float
    frame_step: int
    observed_frames: int
    predicted_frames: int
    num_samples: int

    @property
    def fps(self) -> float:
        return self.source_fps / self.frame_step

    @property
    def window_frames(self) -> int:
        return self.observed_frames + self.predicted_frames

    def horizon_frames(self, seconds: float) -> int:
        """Index (0-based, into the predicted frames) of the frame ``seconds`` after the last
        observed one."""
        return round(seconds * self.fps) - 1

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "Protocol":
        return cls(**data)


PROTOCOLS = {
    "dmmgan": Protocol(name="dmmgan", source_fps=50.0, frame_step=5, observed_frames=5,
                       predicted_frames=20, num_samples=10),
    "dlow": Protocol(name="dlow", source_fps=50.0, frame_step=1, observed_frames=25,
                     predicted_frames=100, num_samples=50),
    # A model protocol, not a benchmark: the dlow protocol's windows at 10 FPS, for models that
    # are evaluated under `dlow` through dmmgan.rates.RateAdapter (5x fewer roll-out steps).
    "dlow-10fps": Protocol(name="dlow-10fps", source_fps=50.0, frame_step=5, observed_frames=5,
                           predicted_frames=20, num_samples=50),
    "humaneva": Protocol(name="humaneva", source_fps=60.0, frame_step=1, observed_frames=15,
                         predicted_frames=60, num_samples=50),
}

HORIZONS_SECONDS = (0.5, 1.0, 1.5, 2.0)


def get_protocol(name: str) -> Protocol:
    try:
        return PROTOCOLS[name]
    except KeyError:
        raise ValueError(f"unknown protocol {name!r}; valid: {', '.join(PROTOCOLS)}") from None
