"""Property: random valid ``dmirl learn`` inputs with one field corrupted either succeed or
fail with exit code 2, one error line and no traceback, leaving --out untouched."""

import contextlib
import io
import json
import tempfile
from pathlib import Path

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from dmirl.cli import main

_BAD_CELLS = ["", "x", "-1", "1.5", "nan", "inf", "999", "1e3", " ", "0x1", "\x00", '"', "T0",
              "5,5", "é"]
_FILES = ["traj.csv", "scores.csv", "phi.npy"]


@st.composite
def corruption(draw):
    kind = draw(st.sampled_from(["cell", "bytes", "truncate", "drop-line", "option"]))
    if kind == "cell":
        return kind, draw(st.sampled_from(_FILES[:2])), draw(st.integers(0, 10_000)), \
            draw(st.integers(0, 3)), draw(st.sampled_from(_BAD_CELLS))
    if kind in ("bytes", "truncate"):
        return kind, draw(st.sampled_from(_FILES)), draw(st.integers(0, 10_000)), \
            draw(st.integers(0, 255)), None
    if kind == "drop-line":
        return kind, draw(st.sampled_from(_FILES[:2])), draw(st.integers(0, 10_000)), 0, None
    opt = draw(st.sampled_from([("--gamma", ["-1", "1", "nan", "0", "0.5", "1e-300"]),
                                ("--grid", ["2x10", "10x2", "0x20", "x", "4x5x1", "5x4"]),
                                ("--delta", ["-1", "nan", "inf", "0", "3"]),
                                ("--alpha", ["0", "-1", "nan", "1e9", "1e-9"])]))
    return kind, opt[0], 0, 0, draw(st.sampled_from(opt[1]))


def _apply(d: Path, argv: list, c) -> list:
    kind, target, pos, col, value = c
    if kind == "option":
        extra = [target, value]
        if target == "--delta":
            extra = ["--bounds", "--grid", "4x5"] + extra
        if target == "--alpha":
            extra = ["--method", "lasso"] + extra
        return argv + extra
    p = d / target
    if kind == "cell":
        lines = p.read_text().splitlines()
        i = pos % len(lines)
        cells = lines[i].split(",")
        cells[col % len(cells)] = value
        lines[i] = ",".join(cells)
        p.write_text("\n".join(lines) + "\n")
    elif kind == "drop-line":
        lines = p.read_text().splitlines()
        del lines[pos % len(lines)]
        p.write_text("\n".join(lines) + "\n")
    elif kind == "bytes":
        raw = bytearray(p.read_bytes())
        raw[pos % len(raw)] = col
        p.write_bytes(bytes(raw))
    else:  # truncate
        raw = p.read_bytes()
        p.write_bytes(raw[: pos % len(raw)])
    return argv


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                        HealthCheck.function_scoped_fixture])
@given(shape=st.sampled_from([(2, 3), (4, 5), (3, 3)]), k=st.integers(1, 4),
       r=st.integers(1, 6), T=st.integers(1, 5), seed=st.integers(0, 2**16),
       c=corruption())
def test_one_corrupted_field_succeeds_or_fails_cleanly(tree, shape, k, r, T, seed, c):
    # `tree` is stateless (functions only), so sharing it across examples is safe
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        d = tmp / "in"
        d.mkdir()
        tree.write_learn_inputs(d, S_shape=shape, k=k, r=r, T=T, seed=seed)
        argv = ["learn", "--trajectories", str(d / "traj.csv"), "--scores",
                str(d / "scores.csv"), "--features", str(d / "phi.npy"), "--gamma", "0.9"]
        out = tmp / "out"
        with contextlib.redirect_stdout(io.StringIO()):
            assert main(argv + ["--out", str(out)]) == 0
        before = tree.snapshot(out)
        argv = _apply(d, argv, c)
        err, std = io.StringIO(), io.StringIO()
        with contextlib.redirect_stderr(err), contextlib.redirect_stdout(std):
            rc = main(argv + ["--out", str(out)])
        text = err.getvalue()
        assert "Traceback" not in text
        assert rc in (0, 2), (rc, text)
        if rc == 2:
            lines = [ln for ln in text.splitlines() if "error:" in ln]
            assert len(lines) == 1 and lines[0].startswith("dmirl learn: error: "), text
            assert tree.snapshot(out) == before
        else:
            report = json.loads((out / "report.json").read_text())
            assert report["n_states"] == shape[0] * shape[1] or "--features" in argv
        assert tree.leftovers(tmp) == []
