"""All-or-nothing outputs for the doors (CLI commands, the judge app's export).

A command that writes a directory checks ``--out`` before any work
(:class:`OutputDir`), writes every file into a temporary sibling directory,
and moves that into place only when everything succeeded; a failure at any
stage leaves ``--out`` exactly as it was. A non-empty directory is replaced
only when a marker file says the same command wrote it, or with ``--force``.
A single output file (:class:`OutputFile`) is written to a temporary file in
its directory and moved into place with :func:`os.replace`.

This module only moves files; it imports nothing from the library.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
import uuid
from collections.abc import Callable
from pathlib import Path

__all__ = ["MARKER", "OutputDir", "OutputFile", "OutputError"]

#: Name of the marker file recording which command wrote a directory.
MARKER = ".dmirl-output.json"


class OutputError(ValueError):
    """``--out`` cannot be written (a file in the way, a foreign non-empty directory, ...)."""


def _check_ancestors(path: Path, option: str) -> list[Path]:
    """Raise if an existing ancestor of ``path`` is not a directory; return the missing ones."""
    missing = []
    parent = path.parent
    while True:
        if parent.exists() or parent == parent.parent:
            break
        missing.append(parent)
        parent = parent.parent
    if parent.exists() and not parent.is_dir():
        raise OutputError(f"{option} {path}: {parent} is a file, not a directory")
    if parent.exists() and not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f"{option} {path}: no permission to write in {parent}")
    return missing[::-1]  # outermost first


def _make_parents(missing: list[Path]) -> list[Path]:
    made = []
    for p in missing:
        try:
            p.mkdir()
        except FileExistsError:
            continue
        made.append(p)
    return made


def _remove_parents(made: list[Path]) -> None:
    for p in reversed(made):
        try:
            p.rmdir()
        except OSError:
            break


def _describe_os_error(exc: OSError, tmp: Path) -> str:
    what = exc.strerror or str(exc)
    if exc.filename:
        name = str(exc.filename)
        if name.startswith(str(tmp)):  # the temporary name means nothing to the user
            name = name[len(str(tmp)):].lstrip(os.sep) or "the output"
        return f"{name}: {what}"
    return what


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def read_marker(path) -> dict | None:
    """The marker of a directory written by a dmirl command (or None)."""
    try:
        return json.loads((Path(path) / MARKER).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None


class OutputDir:
    """A directory a command writes all at once.

    Construct it before any work: it checks the path (raising
    :class:`OutputError` with a one-line reason). Then write every file inside
    ``with out.writing() as tmp:``; on success ``tmp`` replaces ``path`` whole,
    on any exception ``path`` is left untouched.

    Parameters
    ----------
    path : path
        The output directory.
    command : str
        The command writing it (``"learn"``, ``"terrain build"``, ...), recorded in
        the marker :data:`MARKER`.
    force : bool
        Replace a non-empty directory that another command (or no command) wrote.
    option : str
        How the user named the path, for messages (``"--out"``).
    keep : callable, optional
        ``keep(name) -> bool`` for entries (files or subdirectories) of the old
        directory, written by the same command, to carry over (copied) into the
        new one, e.g. other figures' outputs of ``dmirl reproduce`` or a
        ``compare/`` subdirectory beside them. By default nothing is carried over.
    legacy : callable, optional
        ``legacy(path) -> bool`` recognises a directory ``command`` wrote before it
        wrote the marker (it holds no marker); such a directory is replaced like
        one with the marker.
    """

    def __init__(self, path, command: str, *, force: bool = False, option: str = "--out",
                 keep: Callable[[str], bool] | None = None,
                 legacy: Callable[[Path], bool] | None = None):
        self.path = Path(path)
        self.command = command
        self.option = option
        self.keep = keep
        self.files: list[str] = []
        p = self.path
        here = Path.cwd().resolve()
        if p.resolve() == here or p.resolve() in here.parents:
            raise OutputError(f"{option} {p}: is the current directory or contains it, "
                              "which cannot be replaced; give a subdirectory")
        self._missing = _check_ancestors(p, option)
        self._old_marker = None
        if p.exists() or p.is_symlink():
            if not p.is_dir():
                raise OutputError(f"{option} {p}: is a file, not a directory; give a "
                                  "directory to write into")
            entries = sorted(e.name for e in p.iterdir())
            if entries:
                marker = read_marker(p)
                self._old_marker = marker
                same = marker is not None and marker.get("command") == command
                if marker is None and legacy is not None and legacy(p):
                    same, self._old_marker = True, {"command": command}
                if not same and not force:
                    held = ", ".join(entries[:3]) + (" ..." if len(entries) > 3 else "")
                    by = (f"written by 'dmirl {marker.get('command')}'" if marker else
                          "not written by dmirl")
                    raise OutputError(
                        f"{option} {p}: the directory is not empty and was {by} (it holds "
                        f"{held}); give a new directory, or add --force to replace it")
                if not same:
                    self._old_marker = None  # forced: nothing is carried over
            if not os.access(p.parent if str(p.parent) else ".", os.W_OK | os.X_OK):
                raise OutputError(f"{option} {p}: no permission to replace it (its parent "
                                  "directory is not writable)")

    @contextlib.contextmanager
    def writing(self):
        """Yield a temporary directory to write into; move it to ``path`` on success."""
        made = _make_parents(self._missing)
        parent = self.path.parent
        try:
            tmp = Path(tempfile.mkdtemp(prefix=f".{self.path.name}.partial-", dir=parent))
        except OSError:
            _remove_parents(made)
            raise
        tmp.chmod(0o777 & ~_umask())  # mkdtemp's 0700 would otherwise become --out's mode
        try:
            yield tmp
            written = sorted(e.name for e in tmp.iterdir())
            carried = []
            if self.keep is not None and self._old_marker is not None and self.path.is_dir():
                for e in self.path.iterdir():
                    if e.name == MARKER or e.name in written or not self.keep(e.name):
                        continue
                    # copies, not moves: until the commit the old directory stays whole
                    if e.is_dir() and not e.is_symlink():
                        shutil.copytree(e, tmp / e.name, symlinks=True)
                    else:
                        shutil.copy2(e, tmp / e.name, follow_symlinks=False)
                    carried.append(e.name)
            self.files = written
            marker = {"command": self.command, "files": sorted(written + carried)}
            (tmp / MARKER).write_text(json.dumps(marker, indent=1) + "\n", encoding="utf-8")
            self._commit(tmp)
        except OSError as exc:
            shutil.rmtree(tmp, ignore_errors=True)
            _remove_parents(made)
            raise OutputError(f"{self.option} {self.path}: writing failed, nothing was "
                              f"changed ({_describe_os_error(exc, tmp)})") from exc
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            _remove_parents(made)
            raise

    def _commit(self, tmp: Path) -> None:
        p = self.path
        if not (p.exists() or p.is_symlink()):
            os.replace(tmp, p)
            return
        backup = p.parent / f".{p.name}.old-{uuid.uuid4().hex[:8]}"
        os.replace(p, backup)
        try:
            os.replace(tmp, p)
        except BaseException:
            os.replace(backup, p)
            raise
        if backup.is_dir() and not backup.is_symlink():
            shutil.rmtree(backup, ignore_errors=True)
        else:
            backup.unlink()


class OutputFile:
    """A single file a command writes all at once (temporary file, then ``os.replace``).

    Construct it before any work (it checks the path); write inside ``with
    out.writing() as tmp:``. Missing parent directories are created at
    writing time and removed again if writing fails. The temporary file keeps
    ``path``'s suffix, so writers that infer the format from it still work.
    """

    def __init__(self, path, *, option: str = "--out"):
        self.path = Path(path)
        self.option = option
        if self.path.is_dir():
            raise OutputError(f"{option} {self.path}: is a directory; give a file name")
        if str(path).endswith(os.sep) or (os.altsep and str(path).endswith(os.altsep)):
            raise OutputError(f"{option} {path}: names a directory; give a file name")
        self._missing = _check_ancestors(self.path, option)

    @contextlib.contextmanager
    def writing(self):
        made = _make_parents(self._missing)
        try:
            fd, name = tempfile.mkstemp(prefix=f".{self.path.stem}.partial-",
                                        suffix=self.path.suffix, dir=self.path.parent)
        except OSError:
            _remove_parents(made)
            raise
        os.close(fd)
        tmp = Path(name)
        tmp.chmod(0o666 & ~_umask())  # as an ordinary open() would create it
        try:
            yield tmp
            os.replace(tmp, self.path)
        except OSError as exc:
            with contextlib.suppress(OSError):
                tmp.unlink()
            _remove_parents(made)
            raise OutputError(f"{self.option} {self.path}: writing failed, nothing was "
                              f"changed ({_describe_os_error(exc, tmp)})") from exc
        except BaseException:
            with contextlib.suppress(OSError):
                tmp.unlink()
            _remove_parents(made)
            raise
