"""The judge app's "model" calibration: the snapshot's items reach the rater model."""

import numpy as np

from dmirl.judge.results import CALIBRATIONS
from dmirl.judge.snapshot import Snapshot, calibrated_values
from dmirl.ratings import calibrate


def test_model_calibration_of_a_snapshot_uses_its_trajectories():
    rng = np.random.default_rng(0)
    truth = rng.normal(size=15)
    judge = np.repeat([1, 2], 15)
    traj = np.tile(np.arange(15), 2)
    value = np.where(judge == 1, truth[traj], 2.0 + 3.0 * truth[traj])
    value = value + rng.normal(0, 0.01, value.size)
    snap = Snapshot(judge, traj, value, np.full(value.size, np.nan), 0)
    out, note = calibrated_values(snap, "model")
    ref = calibrate(zip(judge.tolist(), traj.tolist(), value.tolist()), method="model")
    np.testing.assert_allclose(out, ref.values)
    # the two judges now agree on every trajectory
    np.testing.assert_allclose(out[:15], out[15:], atol=0.05 * out.std())
    assert note.startswith("model:")
    assert "model" in CALIBRATIONS
