"""The one rule for every command that writes results into an output folder (``--out``).

* ``--out`` that is an existing file, or a folder that cannot be created (a parent is a file,
  no permission), is refused with a :class:`~panto_ros.errors.PantoError` naming the path and
  the reason -- never a traceback;
* a folder that already holds files is refused unless ``--overwrite`` is given: then its old
  contents are removed before anything is written, so no file of an earlier run is left beside
  the new ones (the folder that holds the current directory or the home folder is never
  cleared);
* ``panto sweep`` keeps its resume cache: a folder holding its ``sweep.csv`` is resumed
  (``resumable``), not refused.

:func:`check_out_dir` only checks (no side effect: call it before a long run or before any
process starts); :func:`prepare_out_dir` checks, clears on ``--overwrite`` and creates the
folder. Nothing is created when a check fails, so a refused command leaves nothing behind.
"""
from __future__ import annotations

import argparse
import os
import shutil
from typing import Iterable

from panto_ros.errors import PantoError

__all__ = ['add_overwrite_argument', 'check_out_dir', 'prepare_out_dir', 'check_out_file',
           'OutputError']


class OutputError(PantoError):
    """An output folder or file that cannot be used (exit code 2 through the CLI)."""


def add_overwrite_argument(p: argparse.ArgumentParser) -> None:
    """Add ``--overwrite`` to a writing command's arguments."""
    p.add_argument('--overwrite', action='store_true',
                   help='replace the contents of a non-empty output folder (default: refuse it)')


def _listing(path: str, limit: int = 4) -> str:
    names = sorted(os.listdir(path))
    shown = ', '.join(names[:limit])
    return shown + (f', ... ({len(names)} entries)' if len(names) > limit else '')


def _creatable(path: str, option: str) -> None:
    """Refuse a path whose nearest existing ancestor is not a writable folder."""
    parent = os.path.dirname(os.path.abspath(path))
    while not os.path.exists(parent):
        up = os.path.dirname(parent)
        if up == parent:
            break
        parent = up
    if not os.path.isdir(parent):
        raise OutputError(f'{option} {path!r} cannot be created: {parent!r} is a file, not a folder')
    if not os.access(parent, os.W_OK | os.X_OK):
        raise OutputError(f'{option} {path!r} cannot be created: no permission to write in {parent!r}')


def check_out_dir(path: str | os.PathLike[str], *, overwrite: bool = False, option: str = '--out',
                  resumable: Iterable[str] = (), inputs: Iterable[str | None] = ()) -> str:
    """Check that ``path`` can take a command's results; return it (nothing is created).

    Parameters
    ----------
    path : path-like
        The output folder.
    overwrite : bool
        ``--overwrite`` given: a non-empty folder is accepted (and cleared by
        :func:`prepare_out_dir`).
    option : str
        The option's name for the messages.
    resumable : iterable of str
        File names whose presence marks a folder this command resumes (``sweep.csv``).
    inputs : iterable of str
        The command's input files (data, model or parameter files): ``--overwrite`` never
        clears a folder that holds one of them.

    Raises
    ------
    OutputError
        The path is a file, cannot be created, or is a non-empty folder without ``overwrite``.
    """
    path = os.fspath(path)
    if not path:
        raise OutputError(f'{option} is empty: name an output folder')
    if os.path.isdir(path):
        if not os.access(path, os.W_OK | os.X_OK):
            raise OutputError(f'{option} {path!r}: no permission to write in this folder')
        if os.listdir(path) and not overwrite:
            if any(os.path.exists(os.path.join(path, r)) for r in resumable):
                return path
            raise OutputError(f'{option} {path!r} is not empty (holds {_listing(path)}): choose a new '
                              'folder, or pass --overwrite to replace its contents')
        if overwrite:
            _refuse_clearing(path, option, inputs)
        return path
    if os.path.lexists(path):
        raise OutputError(f'{option} {path!r} is a file, not a folder')
    _creatable(path, option)
    return path


def _inside(child: str, folder: str) -> bool:
    child, folder = os.path.realpath(child), os.path.realpath(folder)
    return child == folder or child.startswith(folder.rstrip(os.sep) + os.sep)


def _refuse_clearing(path: str, option: str, inputs: Iterable[str | None] = ()) -> None:
    for item in inputs:
        if item and os.path.exists(item) and _inside(item, path):
            raise OutputError(f'{option} {path!r} holds the input {item!r}: --overwrite will not '
                              'clear it; choose another output folder')
    real = os.path.realpath(path)
    protected = {os.path.realpath(os.getcwd()), os.path.realpath(os.path.expanduser('~')), os.sep}
    cwd = os.path.realpath(os.getcwd())
    if real in protected or cwd.startswith(real.rstrip(os.sep) + os.sep):
        raise OutputError(f'{option} {path!r} holds the current or home folder: --overwrite will '
                          'not clear it; choose a dedicated output folder')


def prepare_out_dir(path: str | os.PathLike[str], *, overwrite: bool = False, option: str = '--out',
                    resumable: Iterable[str] = (), inputs: Iterable[str | None] = ()) -> str:
    """:func:`check_out_dir`, then clear the folder (``overwrite``) and create it; return it."""
    inputs = list(inputs)
    path = check_out_dir(path, overwrite=overwrite, option=option, resumable=resumable,
                         inputs=inputs)
    try:
        if overwrite and os.path.isdir(path):
            for name in os.listdir(path):
                full = os.path.join(path, name)
                if os.path.isdir(full) and not os.path.islink(full):
                    shutil.rmtree(full)
                else:
                    os.remove(full)
        os.makedirs(path, exist_ok=True)
    except OSError as err:
        raise OutputError(f'{option} {path!r}: {err.strerror or err}') from None
    return path


def check_out_file(path: str | os.PathLike[str], *, overwrite: bool = False,
                   option: str = '--out') -> str:
    """The same rule for a command whose ``--out`` is one file: refuse an existing file (unless
    ``overwrite``), a folder in its place, or a parent that cannot be created; create the parent."""
    path = os.fspath(path)
    if os.path.isdir(path):
        raise OutputError(f'{option} {path!r} is a folder, not a file')
    if os.path.lexists(path) and not overwrite:
        raise OutputError(f'{option} {path!r} exists: choose a new name, or pass --overwrite to replace it')
    parent = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(parent):
        prepare_out_dir(parent, option=option)
    return path
