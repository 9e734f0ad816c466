"""How to store an episode's frames: still images (PNG, WebP, JPEG) against a video (H.264).

    python benchmarks/bench_frames.py

Renders one seeded random episode of FrozenLake-v1 (toy text) and of CartPole-v1
(classic control) with ``render_mode="rgb_array"``, encodes every frame as PNG,
lossless WebP, WebP quality 80 and JPEG quality 85 (Pillow), and the whole
episode as one H.264 MP4 (imageio-ffmpeg's own ffmpeg binary, when installed),
and prints bytes per frame and the median time to decode one frame (Pillow, for
the stills; the whole video read back with ffmpeg, per frame). The ratio column
is against PNG, the peer timed in the same run. The load average is printed: the
times are only comparable at the same load.
"""

from __future__ import annotations

import io
import os
import statistics
import tempfile
import time

from PIL import Image


def _frames(env_id, steps, seed=0):
    import gymnasium as gym

    env = gym.make(env_id, render_mode="rgb_array")
    env.reset(seed=seed)
    env.action_space.seed(seed)
    out = [env.render()]
    for _ in range(steps):
        _, _, term, trunc, _ = env.step(env.action_space.sample())
        out.append(env.render())
        if term or trunc:
            env.reset()
    env.close()
    return out


def _still(frames, fmt, **opts):
    blobs = []
    for f in frames:
        buf = io.BytesIO()
        Image.fromarray(f).save(buf, format=fmt, **opts)
        blobs.append(buf.getvalue())
    times = []
    for b in blobs:
        t0 = time.perf_counter()
        Image.open(io.BytesIO(b)).convert("RGB").load()
        times.append(time.perf_counter() - t0)
    return sum(map(len, blobs)) / len(blobs), statistics.median(times)


def _video(frames, fps):
    try:
        import imageio.v2 as iio
        import imageio_ffmpeg  # noqa: F401
    except ImportError:
        return None
    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "e.mp4")
        w = iio.get_writer(path, fps=fps, codec="libx264", quality=7, macro_block_size=8,
                           ffmpeg_log_level="error")
        for f in frames:
            w.append_data(f)
        w.close()
        size = os.path.getsize(path)
        t0 = time.perf_counter()
        n = sum(1 for _ in iio.get_reader(path))
        dt = (time.perf_counter() - t0) / max(n, 1)
    return size / len(frames), dt


def main():
    print(f"load average {os.getloadavg()[0]:.2f}")
    for env_id, steps, fps in (("FrozenLake-v1", 60, 4), ("CartPole-v1", 200, 50)):
        frames = _frames(env_id, steps)
        h, w = frames[0].shape[:2]
        print(f"\n{env_id}: {len(frames)} frames of {w} x {h} px "
              f"({w * h * 3 / 1024:.0f} KiB raw each)")
        print(f"{'format':<16}{'bytes/frame':>12}{'x PNG':>8}{'decode ms':>11}{'x PNG':>8}")
        rows = [("PNG", _still(frames, "PNG", optimize=True)),
                ("WebP lossless", _still(frames, "WEBP", lossless=True, method=4)),
                ("WebP q80", _still(frames, "WEBP", quality=80, method=4)),
                ("JPEG q85", _still(frames, "JPEG", quality=85))]
        v = _video(frames, fps)
        if v is not None:
            rows.append(("H.264 MP4", v))
        base_b, base_t = rows[0][1]
        for name, (b, t) in rows:
            print(f"{name:<16}{b:>12.0f}{b / base_b:>8.2f}{t * 1e3:>11.2f}{t / base_t:>8.2f}")


if __name__ == "__main__":
    main()
