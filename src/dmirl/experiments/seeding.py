"""Seeds of every protocol, derived from the config alone (docs/design.md, "Experiments").

A trial is the unit of work, and all of its randomness comes from
:class:`numpy.random.SeedSequence` words built here, so results depend on the
config, never on the number of jobs or the backend:

* the seed of a trial: ``SeedSequence([base seed, word(name), trial])``, 32 bits
  (:func:`trial_seed` for a figure, :func:`seed_from` for any protocol);
* the trial's trajectories: ``SeedSequence([seed, 0])``, one child per
  demonstrator (:func:`trajectory_stream`);
* the judge's noise at a level, nested in the number of trajectories:
  ``SeedSequence([seed, 1, word(condition), level_word(level)])``
  (:func:`judge_noise_rng`).

Names enter the words as their CRC-32 (:func:`word`), levels as
``round(1e6 level)`` (:func:`level_word`). Changing any of these changes
every published CSV.
"""

from __future__ import annotations

import zlib

import numpy as np

__all__ = ["judge_noise_rng", "level_word", "seed_from", "trajectory_stream", "trial_seed",
           "word"]


def word(text: str) -> int:
    """The seeding word of a name: CRC-32 of its UTF-8 bytes (a 32-bit integer)."""
    return zlib.crc32(text.encode("utf-8"))


def level_word(level) -> int:
    """The seeding word of a corruption level: ``round(1e6 * level)``."""
    return int(round(float(level) * 1_000_000))


def seed_from(*words: int) -> int:
    """A 32-bit seed from :class:`numpy.random.SeedSequence` over ``words``."""
    return int(np.random.SeedSequence(list(words)).generate_state(1, np.uint32)[0])


def trial_seed(config, trial: int, level=None, n=None) -> int:
    """The seed of a figure's trial (nested design) or of one run (``nested = false``).

    Parameters
    ----------
    config : ExperimentConfig
    trial : int
    level, n : optional
        Needed for independent runs: they are seeded per (condition, level, n)
        as well.

    Returns
    -------
    int
        :func:`seed_from` over ``(trials.seed, word(figure), trial)`` and, for
        independent runs, ``(word(condition), level_word(level), n)``.
    """
    words = [config.trials.seed, word(config.figure), int(trial)]
    if not config.trajectories.nested:
        if level is None or n is None:
            raise ValueError("level, n: independent runs (nested = false) are seeded "
                             "per (level, n) as well")
        words += [word(config.judge.condition), level_word(level), int(n)]
    return seed_from(*words)


def trajectory_stream(seed: int) -> np.random.SeedSequence:
    """The stream a trial's (or a run's) trajectories are drawn from."""
    return np.random.SeedSequence([seed, 0])


def judge_noise_rng(seed: int, condition: str, level) -> np.random.Generator:
    """The judge's noise at one level of a trial, the same for every trajectory count."""
    return np.random.default_rng(
        np.random.SeedSequence([seed, 1, word(condition), level_word(level)]))
