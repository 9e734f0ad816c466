"""Terrain navigation on aerial imagery (docs/design.md, "Terrain").

``dmirl.terrain.load("yell-road")`` returns a :class:`Terrain`: the NEON image, its
per-pixel labels, the true cell rewards, the learner's grid MDP and the small and
expanded feature pools. :func:`build` makes one from your own image and labels (or
cell rewards); :mod:`dmirl.terrain.dynamics` holds the transfer experiment's
demonstrator dynamics and :mod:`dmirl.terrain.procedural` a seeded synthetic
terrain generator.
"""

from .labels import (
                      CLASS_NAMES,
                      CLASS_REWARDS,
                      PALETTE,
                      cell_rewards,
                      read_label_png,
                      write_label_png,
)
from .terrain import (
                      DEFAULT_CELL,
                      DEFAULT_GAMMA,
                      Terrain,
                      available,
                      build,
                      from_files,
                      load,
                      read_cell_rewards,
                      read_image,
                      save,
)

__all__ = [
    "Terrain",
    "load",
    "build",
    "available",
    "save",
    "from_files",
    "read_image",
    "read_cell_rewards",
    "CLASS_NAMES",
    "CLASS_REWARDS",
    "PALETTE",
    "DEFAULT_GAMMA",
    "DEFAULT_CELL",
    "cell_rewards",
    "read_label_png",
    "write_label_png",
]
