"""Small helpers shared by the command modules: stage progress, option checks."""

from __future__ import annotations

import math
import sys
from importlib import resources

__all__ = ["Stages", "formats_text", "check_positive", "check_open_unit"]


class Stages:
    """A progress bar over a command's named stages, shown only when stderr is a terminal.

    ``with Stages("learn", ["read", "fit"]) as st: st.next("read"); ...``. The
    stages of a long command (reading 10^6 trajectories, an exact search) are
    its honest unit of progress; each shows its name and the elapsed time.
    """

    def __init__(self, command: str, stages, *, enabled: bool | None = None):
        self.names = list(stages)
        self.enabled = sys.stderr.isatty() if enabled is None else enabled
        self._bar = None
        if self.enabled:
            from tqdm.auto import tqdm

            self._bar = tqdm(total=len(self.names), desc=f"dmirl {command}", leave=False,
                             file=sys.stderr,
                             bar_format="{desc}: {n_fmt}/{total_fmt} {postfix} [{elapsed}]")
        self._started = False

    def next(self, name: str) -> None:
        if self._bar is None:
            return
        if self._started:
            self._bar.update(1)
        self._started = True
        self._bar.set_postfix_str(name)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        if self._bar is not None:
            self._bar.close()
        return False


def formats_text() -> str:
    """The file formats of ``dmirl learn`` (docs/formats.md, shipped with the package)."""
    return resources.files("dmirl.cli").joinpath("formats.md").read_text(encoding="utf-8")


def check_positive(value, option: str, *, strict: bool = True, integer: bool = False):
    """``value`` if it is a finite number > 0 (>= 0 with ``strict=False``), else a one-line error."""
    from . import UsageError

    bound = "> 0" if strict else ">= 0"
    ok = value is not None and math.isfinite(value) and (value > 0 if strict else value >= 0)
    if not ok:
        kind = "an integer" if integer else "a finite number"
        raise UsageError(f"{option}: must be {kind} {bound}, got {value!r}")
    return value


def check_open_unit(value, option: str, *, closed_low: bool, why: str = ""):
    """``value`` if it lies in [0, 1) (``closed_low``) or (0, 1), else a one-line error."""
    from . import UsageError

    ok = math.isfinite(value) and (value >= 0 if closed_low else value > 0) and value < 1
    if not ok:
        interval = "[0, 1)" if closed_low else "(0, 1)"
        raise UsageError(f"{option}: must lie in {interval}{why}, got {value!r}")
    return value
