"""The predictor's CPU policy: one thread for small calls, set and restored per call, and a
large call in chunks that give the futures of one call."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from dmmgan import predict
from dmmgan.predict import SINGLE_THREAD_ROLLOUTS, Predictor, torch_threads
from dmmgan.protocols import get_protocol
from dmmgan.streaming import StreamingPredictor
from dmmgan.windows import make_windows


class ThreadRecorder(torch.nn.Module):
    """Wraps a model and records ``torch.get_num_threads()`` during each forward."""

    def __init__(self, model: torch.nn.Module) -> None:
        super().__init__()
        self.inner = model
        self.config = model.config
        self.seen: list[int] = []

    def use_statistics(self, stats) -> None:
        self.inner.use_statistics(stats)

    def forward(self, *inputs):
        self.seen.append(torch.get_num_threads())
        return self.inner(*inputs)


@pytest.fixture
def two_threads():
    """Run the test with torch at 2 threads, whatever the session uses, and restore it."""
    previous = torch.get_num_threads()
    torch.set_num_threads(2)
    yield
    torch.set_num_threads(previous)


def recording(predictor: Predictor, **keywords) -> Predictor:
    return Predictor(model=ThreadRecorder(predictor.model), normalizer=predictor.normalizer,
                     protocol=predictor.protocol, skeleton=predictor.skeleton, **keywords)


@pytest.fixture(scope="module")
def histories(synthetic_archive) -> np.ndarray:
    protocol = get_protocol("dmmgan")
    windows = make_windows(synthetic_archive, protocol, "test")
    return windows.gather(np.arange(40))[:, :protocol.observed_frames]


def test_small_calls_run_on_one_thread_and_restore_the_count(tiny_predictor, histories, two_threads):
    predictor = recording(tiny_predictor)
    small = SINGLE_THREAD_ROLLOUTS // predictor.num_samples
    predictor(histories[0])
    predictor.predict_numpy(histories[:small])
    predictor.predict_numpy(histories[:small + 1])  # past the limit: torch's count
    assert predictor.model.seen == [1, 1, 2]
    assert torch.get_num_threads() == 2


def test_num_threads_overrides_the_policy(tiny_predictor, histories, two_threads):
    predictor = recording(tiny_predictor, num_threads=2)
    predictor(histories[0])
    predictor(histories[0], num_threads=1)  # a call's own count wins
    assert predictor.model.seen == [2, 1]
    stream = StreamingPredictor(predictor, num_threads=1)
    for index, frame in enumerate(np.concatenate(histories[:2])):
        stream.push(frame, index / predictor.protocol.fps)
    assert set(predictor.model.seen[2:]) == {1} and len(predictor.model.seen) > 2
    assert torch.get_num_threads() == 2
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ValueError, match="num_threads"):
            recording(tiny_predictor, num_threads=bad)


def test_a_large_call_runs_in_chunks_with_the_same_futures(tiny_predictor, histories, monkeypatch):
    whole = tiny_predictor.predict_numpy(histories)
    monkeypatch.setattr(predict, "CHUNK_ROLLOUTS", 7 * tiny_predictor.num_samples)
    predictor = recording(tiny_predictor)
    chunked = predictor.predict_numpy(histories)
    assert len(predictor.model.seen) == 6  # 40 histories in chunks of 7
    assert chunked.shape == whole.shape
    np.testing.assert_allclose(chunked, whole, atol=1e-5, rtol=0)
    empty = predictor.predict_numpy(histories[:0])  # no history, no call, no error
    assert empty.shape == (0, *whole.shape[1:]) and len(predictor.model.seen) == 6


def test_torch_threads_restores_the_count_after_an_error(two_threads):
    with pytest.raises(RuntimeError):
        with torch_threads(1):
            assert torch.get_num_threads() == 1
            raise RuntimeError("inside")
    assert torch.get_num_threads() == 2
    with torch_threads(None):
        assert torch.get_num_threads() == 2
