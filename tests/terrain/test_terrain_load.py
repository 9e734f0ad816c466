"""Loading shipped terrains and building your own (dmirl.terrain.terrain)."""

import sys
import types

import numpy as np
import pytest

import dmirl.terrain as T
from dmirl.terrain import labels as L


@pytest.fixture(scope="module")
def road():
    return T.load("yell-road")


def test_available_lists_the_shipped_terrains():
    assert T.available() == ("yell-road", "yell-meadow")
    with pytest.raises(ValueError, match="unknown terrain 'nope'; available: yell-road, yell-meadow"):
        T.load("nope")


def test_road_terrain_shapes_and_grid(road):
    assert road.image.shape == (750, 1125, 3) and road.image.dtype == np.uint8
    assert road.labels.shape == (750, 1125)
    assert (road.height, road.width, road.cell, road.n_states) == (30, 45, 25, 1350)
    assert road.class_names == ("road", "grass", "dirt", "shrub", "tree")
    assert road.cell_reward.shape == (1350,)
    assert not road.image.flags.writeable


def test_cell_reward_is_row_major(road):
    rewards = np.array([10, 1, 0, -5, -10])
    for row, col in [(0, 0), (3, 7), (29, 44), (12, 30)]:
        block = road.labels[row * 25:(row + 1) * 25, col * 25:(col + 1) * 25]
        assert road.cell_reward[row * 45 + col] == pytest.approx(rewards[block].mean())


def test_mdp_is_the_deterministic_grid_with_small_features(road):
    m = road.mdp
    assert m.is_deterministic and m.n_states == 1350 and m.n_actions == 4 and m.gamma == 0.95
    np.testing.assert_array_equal(m.features, road.features("small"))
    s = 5 * 45 + 9
    assert m.next_state[0, s] == s - 45 and m.next_state[1, s] == s + 1
    assert m.next_state[2, s] == s + 45 and m.next_state[3, s] == s - 1
    assert T.load("yell-road", gamma=0.9).mdp.gamma == 0.9


def test_meadow_loads(road):
    m = T.load("yell-meadow")
    assert m.features("small").shape == (1350, 5)
    assert (m.labels == L.ROAD).sum() == 0


def test_split_halves_share_the_feature_map(road):
    left, right = road.split_halves()
    assert (left.width, right.width, left.height) == (22, 23, 30)
    F = road.features("small").reshape(30, 45, 5)
    np.testing.assert_array_equal(left.features("small"), F[:, :22].reshape(-1, 5))
    np.testing.assert_array_equal(right.features("small"), F[:, 22:].reshape(-1, 5))
    np.testing.assert_array_equal(right.cell_reward, road.cell_reward.reshape(30, 45)[:, 22:].ravel())
    assert right.image.shape == (750, 575, 3) and right.mdp.n_states == 690
    np.testing.assert_array_equal(right.labels, road.labels[:, 550:])


def test_expanded_features_call_the_extractor_once_with_image_and_cell(monkeypatch):
    calls = []

    def fake(image, cell=25, *, cache_dir=None):
        calls.append((image.shape, cell, cache_dir))
        S = (image.shape[0] // cell) * (image.shape[1] // cell)
        return np.arange(S * 3, dtype=np.float32).reshape(S, 3)

    monkeypatch.setitem(sys.modules, "dmirl.terrain.expanded", types.SimpleNamespace(expanded_features=fake))
    img = np.random.default_rng(0).integers(0, 256, (50, 100, 3), dtype=np.uint8)
    t = T.build(img, cell_reward=np.zeros(8), cell=25)
    X = t.features("expanded")
    assert X.shape == (8, 3) and t.features("expanded") is X
    assert calls == [((50, 100, 3), 25, None)]
    left, right = t.split_halves()
    np.testing.assert_array_equal(right.features("expanded"), X.reshape(2, 4, 3)[:, 2:].reshape(-1, 3))
    assert len(calls) == 1  # halves reuse the whole terrain's features


def test_build_from_labels_matches_load_rewards(road):
    t = T.build(road.image, labels=road.labels, cell=25)
    np.testing.assert_allclose(t.cell_reward, road.cell_reward)
    t2 = T.build(road.image[:100, :200], labels=L.PALETTE[road.labels[:100, :200]], cell=50)
    assert t2.n_states == 8 and t2.features("small").shape == (8, 5)


def test_build_from_cell_reward_grid_or_vector():
    img = np.zeros((50, 75, 3), np.uint8)
    r = np.arange(6.0).reshape(2, 3)
    np.testing.assert_array_equal(T.build(img, cell_reward=r).cell_reward, r.ravel())
    with pytest.raises(ValueError, match="no colour model"):
        T.build(img, cell_reward=r).features("small")


@pytest.mark.parametrize("kwargs, msg", [
    (dict(image=np.zeros((60, 75, 3), np.uint8), cell_reward=np.zeros(6)), r"size 75 x 60 px .* not a multiple of cell=25"),
    (dict(image=np.zeros((50, 75, 3), np.uint8), labels=np.zeros((50, 70), int)), r"labels: shape \(50, 70\) does not match"),
    (dict(image=np.zeros((50, 75, 3), np.uint8), labels=np.full((50, 75, 3), 7, np.uint8)), r"not in the palette"),
    (dict(image=np.zeros((50, 75, 3), np.uint8), cell_reward=np.zeros(5)), r"cell_reward: expected 6 values"),
    (dict(image=np.zeros((50, 75, 3), np.uint8)), r"exactly one"),
    (dict(image=np.zeros((50, 75), np.uint8), cell_reward=np.zeros(6)), r"image: expected an \(H, W, 3\)"),
    (dict(image=np.zeros((50, 75, 3), np.uint8), labels=np.full((50, 75), 9)), r"outside 0..4"),
])
def test_build_errors_say_what_is_wrong(kwargs, msg):
    with pytest.raises(ValueError, match=msg):
        T.build(**kwargs)


def test_feature_pools_are_frozen_with_the_arrays_they_view(road):
    # frozen all the way down: the validation then checks a pool for NaN once per process
    from dmirl._validation import is_frozen

    left, _ = road.split_halves()
    for phi in (road.features("small"), left.features("small")):
        assert is_frozen(phi)
        with pytest.raises(ValueError, match="read-only"):
            phi[0, 0] = 1.0
