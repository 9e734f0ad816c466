"""EpisodeSet validation and derived fields (numpy only, no gymnasium needed)."""

import numpy as np
import pytest

from dmirl.integrations.episodes import EpisodeSet, features_of


def _set(**kw):
    obs = np.arange(5)
    args = dict(observations=obs, offsets=np.array([0, 2, 5]),
                features=np.eye(5)[:, :3], gamma=0.5, actions=np.array([1, 0, 1]),
                rewards=np.array([1.0, 2.0, 3.0]), terminated=[True, False],
                truncated=[False, True])
    args.update(kw)
    return EpisodeSet(**args)


def test_psi_and_returns_by_hand():
    e = _set()
    F = np.eye(5)[:, :3]
    np.testing.assert_allclose(e.psi, [F[0] + 0.5 * F[1], F[2] + 0.5 * F[3] + 0.25 * F[4]])
    np.testing.assert_allclose(e.returns, [1.0, 2.0 + 0.5 * 3.0])
    np.testing.assert_array_equal(e.action_offsets, [0, 1, 3])
    assert e.episode(1)["rewards"].tolist() == [2.0, 3.0] and e.episode(-1)["truncated"]
    ts = e.to_trajectory_set(n_states=5)
    np.testing.assert_array_equal(ts.actions, [1, 0, 0, 1, 0])
    with pytest.raises(AttributeError):
        e.psi = None
    assert not e.psi.flags.writeable and not e.observations.flags.writeable


@pytest.mark.parametrize("kw, match", [
    ({"offsets": np.array([0, 2, 4])}, "offsets: must rise from 0 to len"),
    ({"offsets": np.array([0, 0, 5])}, "at least one observation per episode"),
    ({"features": np.ones((4, 3))}, r"features: expected shape \(5, k\)"),
    ({"features": np.full((5, 2), np.nan)}, "features: contains non-finite"),
    ({"actions": np.ones(4)}, "actions: expected 3 entries"),
    ({"rewards": np.ones(2)}, "rewards: expected 3 entries"),
    ({"terminated": [True]}, "terminated: expected 2 flags"),
    ({"gamma": 1.5}, "gamma: must lie in"),
])
def test_bad_records_are_refused(kw, match):
    with pytest.raises((ValueError, TypeError), match=match):
        _set(**kw)


def test_float_observations_have_no_trajectory_set():
    with pytest.raises(ValueError, match="integer .discrete. observations"):
        _set(observations=np.zeros((5, 2))).to_trajectory_set()


def test_features_of_names_the_step():
    with pytest.raises(ValueError, match="at step 1 in episode 3"):
        features_of(lambda o: np.ones(1 + o), [0, 1], " in episode 3")
    with pytest.raises(TypeError, match="feature_fn: expected a callable"):
        features_of(None, [0])
