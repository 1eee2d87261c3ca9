"""Property-based tests: whatever a sensor or a file hands in, the readers, the Predictor and
the StreamingPredictor either raise one clear ValueError or return finite arrays of the
documented shape."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dmmgan.data import validate_joints
from dmmgan.skeleton import H36M_17
from dmmgan.streaming import StreamingPredictor

pytestmark = pytest.mark.usefixtures("single_thread")
SETTINGS = settings(max_examples=40, deadline=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture])


@st.composite
def histories(draw) -> np.ndarray:
    """A history near a real walk, with random length, batch, dtype, unit, offset and NaNs."""
    frames = draw(st.integers(0, 8))
    batch = draw(st.sampled_from([None, 1, 3]))
    joints = draw(st.sampled_from([17, 17, 17, 16]))
    scale = draw(st.sampled_from([1.0, 1.0, 100.0, 1000.0]))
    offset = draw(st.sampled_from([0.0, 3.0, 5e6]))
    dtype = draw(st.sampled_from([np.float32, np.float64, np.int64]))
    rng = np.random.default_rng(draw(st.integers(0, 2**16)))
    base = _WALK[:frames, :joints] if joints == 17 else rng.normal(size=(frames, joints, 3))
    array = (base * scale + offset).astype(dtype)
    if batch is not None:
        array = np.repeat(array[None], batch, axis=0)
    if dtype != np.int64 and array.size and draw(st.booleans()):
        mask = rng.random(array.shape[:-1]) < draw(st.sampled_from([0.05, 0.6, 1.0]))
        array[mask] = np.nan
    return array


_WALK: np.ndarray


@pytest.fixture(scope="module", autouse=True)
def walk(synthetic_archive):
    global _WALK
    _WALK = synthetic_archive.sequences["S9/Walking 1"][100:140:5].astype(np.float64)  # (8, 17, 3)


@SETTINGS
@given(history=histories())
def test_predictor_raises_value_error_or_returns_finite_futures(tiny_predictor, history):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            prediction = tiny_predictor(history)
        except ValueError as error:
            assert str(error)  # a message, not an empty error
            return
    batch = () if history.ndim == 3 else (history.shape[0],)
    assert prediction.joints.shape == (*batch, 10, 20, 17, 3)
    assert prediction.hip.shape == (*batch, 10, 20, 3)
    assert np.isfinite(prediction.joints).all() and np.isfinite(prediction.pose).all()


@SETTINGS
@given(history=histories())
def test_validate_joints_raises_value_error_or_returns_finite_metres(history):
    item = history if history.ndim == 3 else history[0]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            joints = validate_joints("history", item, H36M_17)
        except ValueError as error:
            assert str(error).startswith("history")
            return
    assert joints.shape == item.shape and np.isfinite(joints).all()
    assert len(joints) == 0 or np.median(H36M_17.bone_lengths(joints)) < 1.5  # metres


@SETTINGS
@given(steps=st.lists(st.floats(-0.2, 0.8) | st.sampled_from([np.nan, np.inf]), min_size=1, max_size=40),
       missing=st.lists(st.integers(0, 16), max_size=10))
def test_streaming_raises_value_error_or_predicts(tiny_predictor, steps, missing):
    stream = StreamingPredictor(tiny_predictor, max_gap_seconds=0.5)
    time = 0.0
    for index, step in enumerate(steps):
        time = time + step if np.isfinite(step) else step
        frame = _WALK[index % len(_WALK)].copy()
        if index % 3 == 1:
            frame[missing] = np.nan
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                prediction = stream.push(frame, time)
            except ValueError as error:
                assert str(error)
                continue
        if prediction is not None:
            assert prediction.joints.shape == (10, 20, 17, 3) and np.isfinite(prediction.joints).all()
