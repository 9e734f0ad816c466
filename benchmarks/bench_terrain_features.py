"""Time the expanded terrain feature pool (issue 3: target under 10 s).

Measures, on a 1125 x 750 RGB image with 25 px cells (1350 states):

1. ``expanded_features`` cold (``cache_dir=False``), median of ``--repeats``
   runs, wall and process CPU time, with a per-stage breakdown of one run;
2. the Gabor part: the 40-filter FFT bank (``gabor_magnitudes``) against the
   spatial ``skimage.filters.gabor`` for the same 40 filters on the same
   luminance image, timed in the same process, and their ratio;
3. a warm call (the on-disk cache hit) for reference.

Usage::

    PYTHONPATH=src python benchmarks/bench_terrain_features.py --image IMAGE.png
    PYTHONPATH=src python benchmarks/bench_terrain_features.py          # yell-road

Without ``--image`` the default terrain is loaded with
``dmirl.terrain.load("yell-road")``. ``--skimage per-scale`` times one
orientation per scale and multiplies by the number of orientations (the
spatial cost does not depend on the orientation much) to save about 90 s.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import tempfile
import time

import numpy as np


def _load_image(path):
    if path:
        from PIL import Image

        img = np.asarray(Image.open(path).convert("RGB"))
    else:
        from dmirl.terrain import load

        img = np.asarray(load("yell-road").image)
    h, w = (img.shape[0] // 25) * 25, (img.shape[1] // 25) * 25
    return np.ascontiguousarray(img[:h, :w])


def _timed(fn):
    w0, c0 = time.perf_counter(), time.process_time()
    out = fn()
    return out, time.perf_counter() - w0, time.process_time() - c0


def _stage_breakdown(image):
    """One cold run with the main stages timed by wrapping their functions."""
    import dmirl.terrain.expanded as ex
    from dmirl.terrain.histograms import RegionPooler

    totals: dict[str, tuple] = {}
    originals = {}

    def wrap(owner, name, label):
        fn = getattr(owner, name)
        originals[(owner, name)] = fn

        def timed(*args, **kwargs):
            t0, c0 = time.perf_counter(), time.process_time()
            try:
                return fn(*args, **kwargs)
            finally:
                wall, cpu = totals.get(label, (0.0, 0.0))
                totals[label] = (wall + time.perf_counter() - t0, cpu + time.process_time() - c0)

        setattr(owner, name, timed)

    wrap(RegionPooler, "sums", "gabor pooling (mean, std over 281 regions)")
    wrap(RegionPooler, "histogram_fractions", "colour histograms (joint + marginal)")
    wrap(ex, "gist_batch", "GIST (1350 patches, batched FFT)")
    try:
        _, wall, cpu = _timed(lambda: ex.expanded_features(image, 25, cache_dir=False))
    finally:
        for (owner, name), fn in originals.items():
            setattr(owner, name, fn)
    totals["Gabor FFT filtering + the rest"] = (wall - sum(v[0] for v in totals.values()),
                                                cpu - sum(v[1] for v in totals.values()))
    return (wall, cpu), totals


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--image", help="RGB image (cropped to multiples of 25 px)")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--skimage", choices=["all", "per-scale", "none"], default="all")
    args = parser.parse_args(argv)

    from dmirl.terrain.expanded import expanded_feature_layout, expanded_features
    from dmirl.terrain.gabor import gabor_bank, gabor_magnitudes
    from dmirl.terrain.histograms import rgb_to_ycbcr

    image = _load_image(args.image)
    h, w = image.shape[:2]
    n_states = (h // 25) * (w // 25)
    n_features = expanded_feature_layout(25)["gist"].columns.stop
    print(f"image {w} x {h} px, 25 px cells: {n_states} states x {n_features} features "
          f"({n_states * n_features * 4 / 1e6:.0f} MB float32)")
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"numpy {np.__version__}, load average {os.getloadavg()[0]:.1f}")

    walls, cpus = [], []
    for _ in range(args.repeats):
        features, wall, cpu = _timed(lambda: expanded_features(image, 25, cache_dir=False))
        walls.append(wall)
        cpus.append(cpu)
    assert features.shape == (n_states, n_features) and np.isfinite(features).all()
    rows = [("expanded_features, cold (no cache)", statistics.median(walls), min(walls),
             statistics.median(cpus))]

    with tempfile.TemporaryDirectory() as cache:
        expanded_features(image, 25, cache_dir=cache)
        warm = [_timed(lambda: expanded_features(image, 25, cache_dir=cache))[1]
                for _ in range(args.repeats)]
    rows.append(("expanded_features, warm (disk cache hit)", statistics.median(warm), min(warm),
                 float("nan")))

    luminance = rgb_to_ycbcr(image)[..., 0]
    bank = gabor_bank()
    fft_walls = []
    for _ in range(args.repeats):
        _, wall, _ = _timed(lambda: [m.sum() for m in gabor_magnitudes(luminance, bank)])
        fft_walls.append(wall)
    fft_median = statistics.median(fft_walls)
    rows.append(("Gabor bank, 40 filters, FFT (dmirl)", fft_median, min(fft_walls), float("nan")))

    spatial = None
    if args.skimage != "none":
        import skimage.filters as skf

        pairs = [(f, t) for f in bank.frequencies for t in bank.thetas]
        if args.skimage == "per-scale":
            pairs = [(f, bank.thetas[1]) for f in bank.frequencies]
        t0 = time.perf_counter()
        for f, t in pairs:
            real, imag = skf.gabor(luminance, f, theta=t, bandwidth=bank.bandwidth,
                                   n_stds=bank.n_stds, mode="reflect")
            np.hypot(real, imag)
        spatial = time.perf_counter() - t0
        if args.skimage == "per-scale":
            spatial *= len(bank.thetas)
        label = "Gabor bank, 40 filters, skimage.filters.gabor (spatial)"
        if args.skimage == "per-scale":
            label += ", est. from 1 orientation/scale"
        rows.append((label, spatial, spatial, float("nan")))

    (stage_wall, stage_cpu), stages = _stage_breakdown(image)

    print()
    print("| measurement | median wall (s) | min wall (s) | median CPU (s) |")
    print("|---|---:|---:|---:|")
    for name, med, low, cpu in rows:
        cpu_text = "" if np.isnan(cpu) else f"{cpu:.2f}"
        print(f"| {name} | {med:.2f} | {low:.2f} | {cpu_text} |")
    if spatial is not None:
        print(f"\nGabor speed-up, FFT over spatial skimage: {spatial / fft_median:.0f}x")
    print(f"\nstages of one cold run ({stage_wall:.2f} s wall, {stage_cpu:.2f} s CPU):")
    print("| stage | wall (s) | CPU (s) |")
    print("|---|---:|---:|")
    for name, (wall, cpu) in stages.items():
        print(f"| {name} | {wall:.2f} | {cpu:.2f} |")
    target = statistics.median(walls)
    print(f"\nload average after the run: {os.getloadavg()[0]:.1f}")
    print(f"target: cold expanded pool under 10 s -> {'met' if target < 10 else 'NOT met'} "
          f"({target:.2f} s median of {args.repeats})")


if __name__ == "__main__":
    main()
