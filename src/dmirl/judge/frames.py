"""An episode's frames as one blob: lossless WebP stills, packed with their lengths.

Why stills and not a video: the judge's page steps frame by frame (``,`` and
``.``) and scrubs, which needs exact frames; a browser's video element seeks to
key frames and times, not frame numbers. Lossless WebP keeps a rendered frame
exact and is 0.28x the size of PNG and 3-9x faster to decode
(``benchmarks/bench_frames.py``; an H.264 video is 2-3x smaller still, but needs
an ffmpeg binary and is slower to decode per frame; docs/judge.md, "Episode studies").

Layout (little-endian): ``b"DMF1"``, ``uint32 n``, ``n`` ``uint32`` byte lengths,
then the ``n`` WebP files one after the other. The page reads it with one request
and decodes every frame before playing.
"""

from __future__ import annotations

import io
import struct

import numpy as np

__all__ = ["FRAME_FORMAT", "pack_frames", "unpack_frames", "frame_sizes"]

FRAME_FORMAT = "webp"
_MAGIC = b"DMF1"


def _encode(frame: np.ndarray) -> bytes:
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(frame).save(buf, format="WEBP", lossless=True, method=4)
    return buf.getvalue()


def pack_frames(frames) -> bytes:
    """Encode frames into one blob.

    Parameters
    ----------
    frames : (n, H, W, 3) uint8 array or sequence of (H, W, 3) arrays

    Returns
    -------
    blob : bytes
    """
    parts = []
    for i, f in enumerate(frames):
        a = np.asarray(f)
        if a.ndim != 3 or a.shape[2] != 3 or a.dtype != np.uint8:
            raise ValueError(f"frames: frame {i} has shape {a.shape} and dtype {a.dtype}, "
                             "expected (H, W, 3) uint8")
        parts.append(_encode(np.ascontiguousarray(a)))
    if not parts:
        raise ValueError("frames: an episode needs at least one frame")
    head = _MAGIC + struct.pack(f"<I{len(parts)}I", len(parts), *map(len, parts))
    return head + b"".join(parts)


def frame_sizes(blob: bytes) -> list[int]:
    """The byte length of every packed frame (checks the layout)."""
    if len(blob) < 8 or blob[:4] != _MAGIC:
        raise ValueError("frames: not a packed frame blob")
    (n,) = struct.unpack_from("<I", blob, 4)
    sizes = list(struct.unpack_from(f"<{n}I", blob, 8))
    if 8 + 4 * n + sum(sizes) != len(blob):
        raise ValueError("frames: the packed frame blob is truncated")
    return sizes


def unpack_frames(blob: bytes) -> np.ndarray:
    """Decode a blob of :func:`pack_frames`: ``(n, H, W, 3)`` uint8."""
    from PIL import Image

    sizes = frame_sizes(blob)
    pos, out = 8 + 4 * len(sizes), []
    for s in sizes:
        out.append(np.asarray(Image.open(io.BytesIO(blob[pos:pos + s])).convert("RGB")))
        pos += s
    return np.stack(out)
