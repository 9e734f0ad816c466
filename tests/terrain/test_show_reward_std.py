"""``dmirl terrain show --reward-std``: the posterior std of a learned reward as a panel."""

import numpy as np
import pytest
from PIL import Image

from dmirl.cli import main
from dmirl.terrain import labels as L
from dmirl.terrain import procedural as P
from dmirl.terrain.show import read_state_values


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("std")
    img, lab = P.generate(4, 6, 10, rng=0)
    Image.fromarray(img).save(d / "img.png")
    L.write_label_png(d / "lab.png", lab)
    return d


def _show(d, out, *extra):
    return main(["terrain", "show", str(d / "img.png"), "--labels", str(d / "lab.png"),
                 "--cell", "10", "--no-expanded", "--out", str(out), *extra])


def test_reward_std_adds_a_panel(files, tmp_path):
    std = np.linspace(0, 2, 24)
    np.save(tmp_path / "std.npy", std)
    assert _show(files, tmp_path / "a.png") == 0
    assert _show(files, tmp_path / "b.png", "--reward-std", str(tmp_path / "std.npy")) == 0
    a = np.asarray(Image.open(tmp_path / "a.png").convert("RGB"), dtype=int)
    b = np.asarray(Image.open(tmp_path / "b.png").convert("RGB"), dtype=int)
    assert a.shape == b.shape
    # 8 panels without, a 9th (the empty slot of the 3 x 3 grid) with the std
    h, w = a.shape[0], a.shape[1]
    last = (slice(2 * h // 3 + 20, h - 20), slice(2 * w // 3 + 10, w - 10))
    assert np.ptp(a[last]) == 0          # blank without
    assert np.ptp(b[last]) > 100         # a colour map with


def test_reward_std_files_are_read_and_checked(tmp_path):
    (tmp_path / "s.csv").write_text("state,std\n1,0.5\n0,0.25\n")
    np.testing.assert_array_equal(read_state_values(tmp_path / "s.csv", 2), [0.25, 0.5])
    (tmp_path / "one.csv").write_text("0.1\n0.2\n0.3\n")
    np.testing.assert_array_equal(read_state_values(tmp_path / "one.csv", 3), [0.1, 0.2, 0.3])
    with pytest.raises(ValueError, match="expected 4 finite values"):
        read_state_values(tmp_path / "one.csv", 4)


def test_wrong_length_is_a_clear_error(files, tmp_path, capsys):
    np.save(tmp_path / "std.npy", np.ones(5))
    assert _show(files, tmp_path / "c.png", "--reward-std", str(tmp_path / "std.npy")) == 2
    assert "expected 24 finite values" in capsys.readouterr().err
