"""imitation's trajectories and saved datasets, read without imitation (documented format)."""

import pickle
from dataclasses import dataclass

import numpy as np
import pytest

from dmirl.integrations.imitation import from_imitation, load_imitation

GAMMA = 0.8


@dataclass(frozen=True)
class Trajectory:  # the fields of imitation.data.types.Trajectory / TrajectoryWithRew
    obs: np.ndarray
    acts: np.ndarray
    infos: object
    terminal: bool
    rews: np.ndarray | None = None


def _phi(o):
    o = np.asarray(o, dtype=float)
    return np.array([1.0, o.sum(), (o ** 2).sum()])


def _trajs(rng, with_rews=True):
    out = []
    for i, T in enumerate((3, 1, 5)):
        out.append(Trajectory(rng.normal(size=(T + 1, 2)), rng.integers(0, 3, size=T),
                              None, i != 1, rng.normal(size=T) if with_rews else None))
    return out


def _check(eps, trajs):
    for i, t in enumerate(trajs):
        hand = sum(GAMMA ** k * _phi(o) for k, o in enumerate(t.obs))
        np.testing.assert_allclose(eps.psi[i], hand, rtol=1e-12)
        e = eps.episode(i)
        np.testing.assert_array_equal(e["observations"], t.obs)
        np.testing.assert_array_equal(e["actions"], t.acts)
        assert e["terminated"] == t.terminal and e["truncated"] == (not t.terminal)
        if t.rews is not None:
            assert eps.returns[i] == pytest.approx(sum(GAMMA ** k * r
                                                       for k, r in enumerate(t.rews)))


def test_from_duck_typed_trajectories():
    trajs = _trajs(np.random.default_rng(0))
    eps = from_imitation(trajs, _phi, GAMMA)
    _check(eps, trajs)
    no_rews = from_imitation(_trajs(np.random.default_rng(0), with_rews=False), _phi, GAMMA)
    assert no_rews.rewards is None and no_rews.returns is None


def test_npz_dataset_in_the_documented_layout(tmp_path):
    # imitation's .npz: obs concatenated (T_i + 1 each), acts/rews concatenated (T_i
    # each), terminal per trajectory, indices = split points of the acts
    trajs = _trajs(np.random.default_rng(1))
    lengths = [len(t.acts) for t in trajs]
    path = tmp_path / "demos.npz"
    np.savez_compressed(path, obs=np.concatenate([t.obs for t in trajs]),
                        acts=np.concatenate([t.acts for t in trajs]),
                        terminal=np.array([t.terminal for t in trajs]),
                        rews=np.concatenate([t.rews for t in trajs]),
                        indices=np.cumsum(lengths[:-1]))
    _check(load_imitation(path, _phi, GAMMA), trajs)


def test_huggingface_dataset_directory(tmp_path):
    datasets = pytest.importorskip("datasets")
    trajs = _trajs(np.random.default_rng(2))
    # the columns imitation.data.huggingface_utils.trajectories_to_dict writes
    ds = datasets.Dataset.from_dict({
        "obs": [t.obs for t in trajs], "acts": [t.acts for t in trajs],
        "infos": [["{}"] * len(t.acts) for t in trajs],
        "terminal": [t.terminal for t in trajs], "rews": [t.rews for t in trajs]})
    ds.save_to_disk(str(tmp_path / "demos"))
    _check(load_imitation(tmp_path / "demos", _phi, GAMMA), trajs)


def test_bad_inputs_are_named(tmp_path):
    t = Trajectory(np.zeros((3, 2)), np.zeros(3), None, True)
    with pytest.raises(ValueError, match=r"trajectories\[0\]: has 3 observations for 3 actions"):
        from_imitation([t], _phi)
    with pytest.raises(ValueError, match=r"trajectories\[0\]: has no 'obs'"):
        from_imitation([object()], _phi)
    with pytest.raises(ValueError, match="at least one trajectory"):
        from_imitation([], _phi)
    pkl = tmp_path / "old.pkl"
    pkl.write_bytes(pickle.dumps([1, 2]))
    with pytest.raises(ValueError, match="old pickle datasets need imitation"):
        load_imitation(pkl, _phi)
    bad = tmp_path / "bad.npz"
    np.savez(bad, obs=np.zeros((2, 1)))
    with pytest.raises(ValueError, match="missing acts, indices, terminal"):
        load_imitation(bad, _phi)
    with pytest.raises(FileNotFoundError):
        load_imitation(tmp_path / "nope", _phi)
