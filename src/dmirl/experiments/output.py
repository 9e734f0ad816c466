"""Writing a protocol's output files: CSV, Markdown, JSON and PNGs, the same way for all.

A protocol lists its files as ``{key: (file name, write(path))}``;
:func:`write_files` writes them into a directory and :func:`write_all_or_nothing`
into a :class:`dmirl._outdir.OutputDir` (a failed write leaves the directory
as it was). The JSON metadata of every protocol ends with the same
:func:`environment` keys.
"""

from __future__ import annotations

import json
import platform
from collections.abc import Callable, Mapping
from pathlib import Path

from .._outdir import OutputDir

__all__ = ["environment", "json_writer", "text_writer", "write_all_or_nothing",
           "write_files"]


def environment() -> dict:
    """``machine`` and ``python`` of this run, recorded in every ``*.json``."""
    return dict(machine=platform.platform(), python=platform.python_version())


def text_writer(text: str) -> Callable:
    """A writer of ``text`` (UTF-8) for :func:`write_files`."""
    return lambda path: Path(path).write_text(text, encoding="utf-8")


def json_writer(data: Mapping) -> Callable:
    """A writer of ``data`` as indented JSON with a final newline."""
    return text_writer(json.dumps(data, indent=2) + "\n")


def write_files(out_dir, files: Mapping) -> dict:
    """Write ``files`` (``key -> (name, write)``) into ``out_dir`` (created if needed).

    Returns
    -------
    dict key -> Path written
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {}
    for key, (name, write) in files.items():
        paths[key] = out / name
        write(paths[key])
    return paths


def write_all_or_nothing(target: OutputDir, files: Mapping) -> dict:
    """:func:`write_files` into ``target`` as a whole: all files, or none changed.

    Returns
    -------
    dict key -> Path (inside ``target.path``)
    """
    with target.writing() as tmp:
        write_files(tmp, files)
    return {key: target.path / name for key, (name, _) in files.items()}
