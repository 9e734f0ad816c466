"""The scale a study's judges score on: a number range with a step, or labelled points.

A scale is a property of the study (fixed at ``dmirl judge init``). Two kinds:

* **range**: ``lo:hi:step``, e.g. ``0:10:0.5`` -- any value ``lo + i * step``
  for ``i = 0 .. (hi - lo) / step``;
* **points**: labelled points such as a 1-5 or 1-7 Likert scale, e.g.
  ``likert5``, ``likert7`` or ``1=very bad,2=bad,3=neutral,4=good,5=very good``;
  the labels are shown to the judge and only the listed values are accepted.

Scores are stored as the number (the point's value); "can't judge" is never a
number on the scale (it is its own record, :mod:`dmirl.judge.storage`).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass

__all__ = ["Scale", "parse_scale", "LIKERT"]

#: Shipped labelled scales (``--scale likert5`` / ``likert7``).
LIKERT = {
    "likert5": ((1, "very bad"), (2, "bad"), (3, "neither good nor bad"), (4, "good"),
                (5, "very good")),
    "likert7": ((1, "very bad"), (2, "bad"), (3, "somewhat bad"),
                (4, "neither good nor bad"), (5, "somewhat good"), (6, "good"),
                (7, "very good")),
}


@dataclass(frozen=True)
class Scale:
    """A scoring scale.

    Attributes
    ----------
    kind : {"range", "points"}
    lo, hi : float
        The smallest and largest value.
    step : float or None
        Spacing of the allowed values of a range scale (None for points).
    points : tuple of (float, str)
        The labelled points of a points scale (empty for a range).
    """

    kind: str
    lo: float
    hi: float
    step: float | None = None
    points: tuple[tuple[float, str], ...] = ()

    # ------------------------------------------------------------------ values
    @property
    def values(self) -> list:
        """Every allowed value, ascending."""
        if self.kind == "points":
            return [v for v, _ in self.points]
        step = self._step()
        n = int(round((self.hi - self.lo) / step))
        return [self._clean(self.lo + i * step) for i in range(n + 1)]

    def _step(self) -> float:
        # a range scale always has its step (parse_scale and from_dict give one)
        assert self.step is not None, "a range scale without a step"
        return self.step

    @staticmethod
    def _clean(x: float) -> float:
        # lo + i * step in binary floating point: round away the 1e-16 dust
        return float(round(x, 10))

    def check(self, value) -> float:
        """Return ``value`` as a float if it is on the scale, else raise ValueError.

        The message says what the scale accepts (the API answers it with a 422).
        """
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"value: expected a number on the scale {self.describe()}, "
                             f"got {value!r}")
        try:
            x = float(value)
        except OverflowError:  # an int beyond any float
            raise ValueError(f"value: a number too large for any float is outside the "
                             f"scale {self.describe()}") from None
        if not math.isfinite(x):
            raise ValueError(f"value: {value!r} is not a finite number")
        if self.kind == "points":
            for v, _ in self.points:
                if abs(x - v) <= 1e-9:
                    return float(v)
            raise ValueError(f"value: {x:g} is not one of the scale's points "
                             f"({', '.join(f'{v:g}' for v, _ in self.points)})")
        if x < self.lo - 1e-9 or x > self.hi + 1e-9:
            raise ValueError(f"value: {x:g} is outside the scale {self.lo:g} to {self.hi:g}")
        step = self._step()
        i = (x - self.lo) / step
        if abs(i - round(i)) > 1e-6:
            raise ValueError(f"value: {x:g} is not on a step of {step:g} from {self.lo:g}")
        return self._clean(self.lo + round(i) * step)

    def describe(self) -> str:
        if self.kind == "points":
            return ", ".join(f"{v:g} ({label})" for v, label in self.points)
        return f"{self.lo:g} to {self.hi:g} in steps of {self.step:g}"

    # --------------------------------------------------------------- (de)serial
    def to_dict(self) -> dict:
        return {"kind": self.kind, "lo": self.lo, "hi": self.hi, "step": self.step,
                "points": [[v, label] for v, label in self.points]}

    @classmethod
    def from_dict(cls, d: dict) -> Scale:
        return cls(d["kind"], float(d["lo"]), float(d["hi"]),
                   None if d.get("step") is None else float(d["step"]),
                   tuple((float(v), str(label)) for v, label in d.get("points", ())))

    def to_json(self) -> str:
        return json.dumps(self.to_dict())


def parse_scale(text: str) -> Scale:
    """Parse ``--scale``: ``lo:hi:step``, ``likert5``, ``likert7`` or ``v=label,...``.

    Raises
    ------
    ValueError
        Naming ``--scale`` and what is wrong.
    """
    s = str(text).strip()
    if s.lower() in LIKERT:
        likert = LIKERT[s.lower()]
        return Scale("points", float(likert[0][0]), float(likert[-1][0]), None,
                     tuple((float(v), label) for v, label in likert))
    if "=" in s:
        pts: list[tuple[float, str]] = []
        for item in s.split(","):
            if "=" not in item:
                raise ValueError(f"--scale: labelled point {item!r} needs the form value=label")
            v, label = item.split("=", 1)
            try:
                x = float(v)
            except ValueError:
                raise ValueError(f"--scale: {v!r} in {item!r} is not a number") from None
            if not math.isfinite(x) or not label.strip():
                raise ValueError(f"--scale: point {item!r} needs a finite value and a label")
            pts.append((x, label.strip()))
        values = [v for v, _ in pts]
        if len(pts) < 2 or len(set(values)) != len(values):
            raise ValueError("--scale: labelled points need at least two distinct values")
        pts.sort()
        return Scale("points", pts[0][0], pts[-1][0], None, tuple(pts))
    parts = s.split(":")
    if len(parts) not in (2, 3):
        raise ValueError(f"--scale: expected lo:hi:step (such as 0:10:0.5), likert5, likert7 "
                         f"or value=label,..., got {text!r}")
    try:
        nums = [float(p) for p in parts]
    except ValueError:
        raise ValueError(f"--scale: {text!r} has a part that is not a number") from None
    lo, hi = nums[0], nums[1]
    step = nums[2] if len(nums) == 3 else 1.0
    if not all(math.isfinite(x) for x in (lo, hi, step)) or hi <= lo or step <= 0:
        raise ValueError(f"--scale: need lo < hi and step > 0, got {text!r}")
    n = (hi - lo) / step
    if abs(n - round(n)) > 1e-6:
        raise ValueError(f"--scale: the range {hi - lo:g} is not a whole number of steps of "
                         f"{step:g}")
    if round(n) > 10000:
        raise ValueError(f"--scale: {round(n) + 1} values is too many (at most 10001)")
    return Scale("range", lo, hi, step)
