"""The study protocol a participant goes through, and its rules (docs/judge.md, "Protocol").

A participant opens the link, (consents,) reads the instructions with the example
walks ("anchors", each with its reference score), answers the practice walks
(each answer is followed by the reference score beside theirs; practice answers
are never scores), is qualified or thanked, then scores their share of real walks
with gold items mixed in as attention checks, answers the exit question and gets
the completion code.

The rules, each a pure function here (the app and the admin page apply them):

* :func:`cant_judge_cap` -- "can't judge" counts toward the share only up to a cap
  (``max_cant_judge``; by default 20% of the share, rounded down); beyond it the
  answer is refused.
* :func:`qualifies` -- a judge passes when at least ``qualify_min`` practice
  answers lie within ``qualify_tol`` of the reference.
* :func:`gold_misses` / :attr:`Protocol.flagged` -- a gold answer farther than
  ``gold_tolerance`` from its reference is a miss; more than ``gold_max_miss``
  misses flag the judge (and, with ``gold_block``, stop their tasks).
* :func:`completion_link` -- the completion URL with ``{code}`` replaced.

The reference score of an example or practice walk is its true return mapped
onto the scale like a gold item's (:func:`~dmirl.judge.study.gold_reference_scores`);
:func:`spread_items` picks walks whose references spread over the scale.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from urllib.parse import quote

import numpy as np

__all__ = ["Protocol", "cant_judge_cap", "qualifies", "gold_misses", "completion_link",
           "check_http_url", "parse_qualify", "spread_items", "default_instructions",
           "PROTOCOL_KEYS"]

#: The study-config keys of the protocol (written once by ``dmirl judge init``).
PROTOCOL_KEYS = ("instructions_md", "anchors", "practice", "qualify_tol", "qualify_min",
                 "fail_code", "min_view", "gold_tolerance", "gold_max_miss", "gold_block",
                 "exit_question", "max_cant_judge", "completion_url", "open_link",
                 "max_judges", "full_code")

_CANT_SHARE = 0.2  # "can't judge" may be at most this share of the share, by default


def cant_judge_cap(quota: int, max_cant_judge=None) -> int:
    """How many "can't judge" answers count toward a share of ``quota`` tasks."""
    if max_cant_judge is None:
        return int(math.floor(_CANT_SHARE * int(quota)))
    return max(0, min(int(max_cant_judge), int(quota)))


def qualifies(answers, tol: float, need: int) -> bool:
    """True when at least ``need`` of the ``(value, reference)`` pairs lie within ``tol``."""
    return sum(abs(float(v) - float(r)) <= float(tol) + 1e-9 for v, r in answers) >= int(need)


def gold_misses(answers, tol: float) -> int:
    """How many ``(value, gold reference)`` pairs lie farther apart than ``tol``."""
    return sum(abs(float(v) - float(g)) > float(tol) + 1e-9 for v, g in answers)


def check_http_url(url: str, option: str) -> str:
    """``url`` if it is an absolute http(s) URL, else ValueError naming ``option``."""
    if not isinstance(url, str) or not re.match(r"^https?://[^\s/]+\S*$", url, re.IGNORECASE):
        raise ValueError(f"{option}: expected an http:// or https:// URL, got {url!r}")
    return url


def completion_link(url, code):
    """The completion URL with ``{code}`` replaced by the (URL-quoted) code; None
    without a URL or a code."""
    if not url or not code:
        return None
    return str(url).replace("{code}", quote(str(code), safe=""))


def parse_qualify(text: str) -> tuple[float, int]:
    """``--qualify TOL:M`` as ``(tol, m)``."""
    try:
        tol_text, m_text = str(text).split(":")
        tol, m = float(tol_text), int(m_text)
    except ValueError:
        raise ValueError(f"--qualify: expected TOL:M such as 1.5:2, got {text!r}") from None
    if not math.isfinite(tol) or tol < 0 or m < 1:
        raise ValueError(f"--qualify: need TOL >= 0 and M >= 1, got {text!r}")
    return tol, m


def spread_items(references, n: int, lo: float, hi: float, exclude=()) -> list:
    """Indices of ``n`` candidates whose references spread over ``[lo, hi]``.

    The targets are ``lo + (i + 0.5) (hi - lo) / n``; each takes the unused
    candidate nearest to it, so the picked walks go from low to high.
    """
    refs = np.asarray(references, dtype=np.float64)
    used = set(int(i) for i in exclude)
    out = []
    for i in range(int(n)):
        target = lo + (i + 0.5) * (hi - lo) / n
        order = np.argsort(np.abs(refs - target), kind="stable")
        pick = next((int(j) for j in order if int(j) not in used), None)
        if pick is None:
            break
        used.add(pick)
        out.append(pick)
    return out


def default_instructions(scale, terrain=None) -> str:
    """The instructions (Markdown) when the study gives none: what a good walk is on the
    terrain study (docs/terrain.md, "Classes and the true reward"), how to score, and
    what "can't judge" means."""
    if scale.kind == "points":
        how = (f"Pick the point that fits best, from **{scale.points[0][1]}** "
               f"({scale.points[0][0]:g}) to **{scale.points[-1][1]}** "
               f"({scale.points[-1][0]:g}).")
    else:
        how = (f"Give a score from **{scale.lo:g}** (a very bad walk) to **{scale.hi:g}** "
               f"(a very good walk), in steps of {scale.step:g}: click on the scale, press a "
               "digit or use the arrow keys, then press **Submit** (or Enter).")
    return f"""# How to score the walks

Each task shows an aerial picture with a **walk** drawn on it: it starts at the green
circle, follows the blue line (the yellow arrows show the direction) and ends at the red
square. The white dot replays it.

## What makes a good walk

Imagine a walker who wants an easy, pleasant route{' through this landscape' if terrain else ''}:

- **Roads and paths are best**, then open grass.
- Bare ground is neutral.
- **Shrubs are bad and trees are worst**: every step through dense trees or bushes
  makes a walk worse.

A good walk spends most of its steps on the road or on open ground; a bad one pushes
through trees and shrubs. Judge the whole walk, every step counts, not only where it
ends.

## How to score

{how} Scores in the middle are for walks that are partly good and partly bad.
Use the whole scale: the example walks show what low and high scores look like.

## "Can't judge"

Press **Can't judge** (or S) only when you really cannot tell, for example when the
picture is unclear where the walk goes. It is not a way to skip walks quickly: only a
few of your answers may be "can't judge".

First come a few **practice walks**: after each one you see the score we expected
beside yours. Practice answers do not count as scores. You can read these instructions
again at any time with the **Instructions** link or the I key.
"""


@dataclass(frozen=True)
class Protocol:
    """A study's protocol settings (the config keys of :data:`PROTOCOL_KEYS`).

    Attributes
    ----------
    instructions_md : str
    min_view : float
        Seconds between handing out a walk and accepting its score (0: off).
    max_cant_judge : int or None
        "Can't judge" answers counted toward the share (None: 20% of it).
    qualify_tol, qualify_min : float or None, int or None
    fail_code, full_code : str or None
    gold_tolerance : float
    gold_max_miss : int or None
        More misses than this flag the judge (None: never).
    gold_block : bool
    exit_question, completion_url : str or None
    open_link : str or None
        The hash of the open study link's token.
    max_judges : int or None
    """

    instructions_md: str
    min_view: float = 0.0
    max_cant_judge: int | None = None
    qualify_tol: float | None = None
    qualify_min: int | None = None
    fail_code: str | None = None
    gold_tolerance: float = 0.0
    gold_max_miss: int | None = None
    gold_block: bool = False
    exit_question: str | None = None
    completion_url: str | None = None
    open_link: str | None = None
    max_judges: int | None = None
    full_code: str | None = None

    @classmethod
    def from_config(cls, cfg: dict, scale) -> Protocol:
        """The protocol of a study's config (a study made before the protocol existed
        gets no min-view, no qualification and no gold flags)."""
        text = cfg.get("instructions_md") or default_instructions(scale, cfg.get("terrain"))
        tol = cfg.get("gold_tolerance")
        return cls(
            instructions_md=text, min_view=float(cfg.get("min_view") or 0.0),
            max_cant_judge=cfg.get("max_cant_judge"), qualify_tol=cfg.get("qualify_tol"),
            qualify_min=cfg.get("qualify_min"), fail_code=cfg.get("fail_code"),
            gold_tolerance=float(0.2 * (scale.hi - scale.lo) if tol is None else tol),
            gold_max_miss=cfg.get("gold_max_miss"), gold_block=bool(cfg.get("gold_block")),
            exit_question=cfg.get("exit_question"), completion_url=cfg.get("completion_url"),
            open_link=cfg.get("open_link"), max_judges=cfg.get("max_judges"),
            full_code=cfg.get("full_code"))

    @property
    def qualifying(self) -> bool:
        return self.qualify_tol is not None and self.qualify_min is not None

    def passes(self, answers) -> bool:
        """Whether practice ``(value, reference)`` answers qualify (True without a rule)."""
        if self.qualify_tol is None or self.qualify_min is None:  # no rule (not qualifying)
            return True
        return qualifies(answers, self.qualify_tol, self.qualify_min)

    def flagged(self, gold_answers) -> bool:
        """Whether a judge's ``(value, gold reference)`` answers miss too often."""
        return (self.gold_max_miss is not None
                and gold_misses(gold_answers, self.gold_tolerance) > int(self.gold_max_miss))
