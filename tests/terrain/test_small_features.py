"""The small (k = 5) colour-mixture feature pool (dmirl.terrain.small_features)."""

import numpy as np
import pytest

import dmirl.terrain as T
from dmirl.terrain import labels as L
from dmirl.terrain import small_features as SF


@pytest.fixture(scope="module")
def road():
    return T.load("yell-road")


def test_own_mixture_loglik_equals_sklearn_score_samples(road):
    x = L.ycbcr(road.image.reshape(-1, 3)[::997])
    for gm in road.colour_model.mixtures:
        np.testing.assert_allclose(SF._mixture_loglik(gm, x), gm.score_samples(x), rtol=1e-10, atol=1e-10)


def test_cell_features_are_means_of_pixel_posteriors_by_bayes_rule(road):
    img = road.image[:50, :75]
    F = SF.small_features(img, road.colour_model, 25)
    assert F.shape == (6, 5)
    # Independent: Bayes' rule with equal priors on sklearn's per-class densities, loop over cells.
    x = L.ycbcr(img.reshape(-1, 3))
    lik = np.exp(np.stack([gm.score_samples(x) for gm in road.colour_model.mixtures], 1))
    post = (lik / lik.sum(1, keepdims=True)).reshape(50, 75, 5)
    want = [post[r * 25:(r + 1) * 25, c * 25:(c + 1) * 25].mean((0, 1)) for r in range(2) for c in range(3)]
    np.testing.assert_allclose(F, want, atol=1e-6)


def test_shipped_small_features_are_probability_rows(road):
    F = road.features("small")
    top = SF.small_features(road.image[:25], road.colour_model, 25)  # first row of cells
    np.testing.assert_allclose(F[:45], top, atol=1e-6)
    assert F.shape == (1350, 5)
    assert F.min() >= 0 and F.max() <= 1
    np.testing.assert_allclose(F.sum(1), 1, atol=1e-6)


def test_training_patches_lie_in_their_images_and_are_mostly_their_class(road):
    patches = SF.training_patches("yell-road")
    images = {"yell-road": road.image, "yell-meadow": T.load("yell-meadow").image}
    for c, name in enumerate(L.CLASS_NAMES):
        px = SF.patch_pixels(images, patches[name])
        acc = (road.colour_model.posteriors(px).argmax(1) == c).mean()
        assert acc > 0.5, (name, acc)


def test_pixel_accuracy_and_reward_fit_on_yell_road(road):
    # Measured values pinned (docs/terrain.md): argmax accuracy 0.70, R^2 0.886.
    am = road.pixel_posteriors().argmax(-1)
    assert (am == road.labels).mean() > 0.65
    F, r = road.features("small"), road.cell_reward
    w, *_ = np.linalg.lstsq(F, r, rcond=None)
    r2 = 1 - np.sum((r - F @ w) ** 2) / np.sum((r - r.mean()) ** 2)
    assert r2 > 0.85


def test_patch_outside_image_is_rejected():
    with pytest.raises(ValueError, match="outside"):
        SF.patch_pixels({"a": np.zeros((10, 10, 3), np.uint8)}, [("a", (5, 5, 20, 8))])
