"""The seeded procedural terrain generator (dmirl.terrain.procedural)."""

import numpy as np
import pytest

from dmirl.terrain import labels as L
from dmirl.terrain import procedural as P


def test_same_seed_same_terrain_other_seed_other_terrain():
    a_img, a_lab = P.generate(6, 8, 10, rng=4)
    b_img, b_lab = P.generate(6, 8, 10, rng=4)
    c_img, _ = P.generate(6, 8, 10, rng=5)
    np.testing.assert_array_equal(a_img, b_img)
    np.testing.assert_array_equal(a_lab, b_lab)
    assert not np.array_equal(a_img, c_img)


def test_shapes_and_all_classes_present():
    img, lab = P.generate(30, 45, 10, rng=0)
    assert img.shape == (300, 450, 3) and img.dtype == np.uint8 and lab.shape == (300, 450)
    frac = np.bincount(lab.ravel(), minlength=5) / lab.size
    assert (frac > 0.005).all(), frac
    assert 0.15 < frac[L.TREE] < 0.45 and frac[L.GRASS] > 0.3


def test_cover_fractions_hold_at_small_cells_for_big_grids():
    _, lab = P.generate(400, 400, 1, rng=0)
    frac = np.bincount(lab.ravel(), minlength=5) / lab.size
    assert 0.15 < frac[L.TREE] < 0.45 and 0.02 < frac[L.SHRUB] < 0.12 and frac[L.ROAD] > 0.01


def test_rendered_colours_follow_the_classes():
    img, lab = P.generate(10, 10, 20, rng=1)
    y = L.ycbcr(img)[..., 0]
    assert y[lab == L.ROAD].mean() > y[lab == L.GRASS].mean() > y[lab == L.TREE].mean()


def test_procedural_terrain_has_a_learnable_reward():
    t = P.procedural_terrain(12, 16, 10, rng=2)
    F, r = t.features("small"), t.cell_reward
    assert F.shape == (192, 5) and t.mdp.n_states == 192
    w, *_ = np.linalg.lstsq(F, r, rcond=None)
    assert 1 - np.sum((r - F @ w) ** 2) / np.sum((r - r.mean()) ** 2) > 0.8


def test_memory_guard_and_bad_arguments():
    with pytest.raises(ValueError, match="smaller cell"):
        P.generate(1000, 1000, 25)
    with pytest.raises(ValueError, match="tree_cover"):
        P.generate(5, 5, 5, tree_cover=1.5)
    with pytest.raises(TypeError, match="rng"):
        P.generate(5, 5, 5, rng="seed")
