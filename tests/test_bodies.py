"""Another person's body: futures keep the observed person's bone lengths, whatever their size.

A model trained on some subjects is used on people of other heights. DMMGAN's bone projection
(``ModelConfig.bone_lengths = "observed"``) rebuilds every predicted frame with the bone lengths
of the observed history, so a person 20% smaller or larger than the training subjects keeps
their own proportions in every future. ``benchmarks/scaled_bodies.py`` measures realism and
accuracy on scaled Human3.6M.
"""

from __future__ import annotations

import numpy as np
import pytest

pytestmark = pytest.mark.usefixtures("single_thread")


@pytest.mark.parametrize("scale", [0.8, 1.0, 1.2])
def test_the_futures_keep_the_observed_bone_lengths_of_a_smaller_or_larger_body(
        tiny_predictor, synthetic_archive, scale):
    assert tiny_predictor.model.config.bone_lengths == "observed"
    skeleton = tiny_predictor.skeleton
    walking = synthetic_archive.sequences["S9/Walking 1"][100:125:5].astype(np.float64)
    body = walking * scale  # the whole motion, global positions too: a smaller or larger person
    prediction = tiny_predictor(body)
    observed = skeleton.bone_lengths(body).mean(0)  # (E,) what the projection keeps
    predicted = skeleton.bone_lengths(prediction.joints)  # (N, T_pred, E)
    np.testing.assert_allclose(predicted, np.broadcast_to(observed, predicted.shape), rtol=1e-5)
    # The lengths are the person's, not the training subjects': scaled with the body.
    np.testing.assert_allclose(observed, skeleton.bone_lengths(walking).mean(0) * scale, rtol=1e-6)
    assert np.isfinite(prediction.joints).all()
