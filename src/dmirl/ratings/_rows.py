"""Long-form score rows ``(judge, item, value)``: how agreement and calibration read them."""

from __future__ import annotations

from collections.abc import Mapping


def sorted_labels(labels) -> tuple:
    """The distinct labels, sorted; in first-seen order when they cannot be ordered."""
    uniq = set(labels)
    try:
        return tuple(sorted(uniq))
    except TypeError:  # mixed, unorderable labels
        seen: dict[object, None] = {}
        for x in labels:
            seen.setdefault(x, None)
        return tuple(seen)


def row_triplet(row, i):
    """``(judge, item, value)`` of ``rows[i]``: a 3-sequence or a mapping with keys
    ``judge``, ``item`` (or ``trajectory``) and ``value``."""
    if isinstance(row, Mapping):
        try:
            item = row["item"] if "item" in row else row["trajectory"]
            return row["judge"], item, row["value"]
        except KeyError as exc:
            raise ValueError(f"rows[{i}]: a mapping row needs keys 'judge', 'item' "
                             f"(or 'trajectory') and 'value'; {exc} is missing") from None
    try:
        judge, item, value = row
    except (TypeError, ValueError):
        raise ValueError(f"rows[{i}]: expected (judge, item, value), got {row!r}") from None
    return judge, item, value
