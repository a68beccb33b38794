"""Output-path checks, made before anything runs.

Every command that writes (``run``, ``study``, ``report``, ``render``, ``contact-geometry``)
checks its output paths first, so that a simulation of half a minute (or a study of hours) is not
lost to a typo in ``--out``. The checks refuse, as a :class:`cdso_twin.params.ParameterError`
naming the option:

- a file name with the wrong suffix, or an existing folder where a file is to be written;
- a path under a regular file (``README.md/x.h5``);
- a folder that cannot be written: checked with :func:`os.access` and by creating and deleting a
  probe file in the nearest existing folder (root passes ``os.access`` everywhere, but not the
  probe on ``/proc`` or ``/sys``);
- a default name (``results/<name>.h5``) that would leave its folder or is empty.

Nothing is created: missing folders are only checked to be creatable (their nearest existing
ancestor is writable); the probe file is removed at once.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from .params import ParameterError

#: longest file name most file systems accept (bytes)
NAME_MAX = 255
#: characters the files written beside an output file add to its name: 'x.h5' -> 'x_normal_forces.png'
#: (the longest figure name), 'x.h5.tmp' (the atomic write)
DERIVED_EXTRA = 16


def _nearest_existing(path: Path) -> Path:
    """The path itself if it exists, else its nearest existing ancestor."""
    p = path
    while not os.path.lexists(p):
        parent = p.parent
        if parent == p:
            break
        p = parent
    return p


def _probe_writable(folder: Path) -> str:
    """'' if a file can be created (and deleted) in ``folder``, else the reason."""
    if not os.access(folder, os.W_OK | os.X_OK):
        return "permission denied"
    try:
        fd, probe = tempfile.mkstemp(prefix=".cdso-twin-probe-", dir=folder)
    except OSError as exc:
        return exc.strerror or str(exc)
    try:
        os.close(fd)
    finally:
        try:
            os.unlink(probe)
        except OSError:
            pass
    return ""


def _check_folder_path(folder: Path, key: str, shown: Path) -> None:
    """``folder`` is (or can be created as) a writable folder; ``shown`` is the path to name."""
    existing = _nearest_existing(folder)
    if not existing.is_dir():
        what = ("a file" if existing.is_file() else "a broken symbolic link" if existing.is_symlink()
                else "something other than a folder")
        if existing == folder:
            raise ParameterError(key, str(shown), f"'{existing}' is {what}, not a folder")
        raise ParameterError(key, str(shown), f"'{existing}' is {what}, so no folder can be made under it")
    for part in folder.relative_to(existing).parts if existing != folder else ():
        if len(os.fsencode(part)) > NAME_MAX:
            raise ParameterError(key, str(shown), f"the name '{part[:40]}...' is too long")
    reason = _probe_writable(existing)
    if reason:
        raise ParameterError(key, str(shown), f"cannot create files in '{existing}' ({reason})")


def check_output_file(path: str | Path, suffixes: tuple[str, ...] = (".h5",), key: str = "--out") -> Path:
    """Check that ``path`` can be written as an output file ending in one of ``suffixes``.

    Returns the path. Refuses a wrong suffix, an existing folder (or other non-file) at the path,
    a parent that is a file, and a folder that cannot be written. Writes nothing.
    """
    path = Path(path)
    if not path.name or path.name in (".", ".."):
        raise ParameterError(key, str(path), "is not a file name")
    if suffixes and path.suffix.lower() not in suffixes:
        raise ParameterError(key, str(path), f"the output file must end in {' or '.join(suffixes)}")
    if len(os.fsencode(path.name)) + DERIVED_EXTRA > NAME_MAX:
        raise ParameterError(key, str(path), f"the file name is too long (the files written beside it add up to "
                                             f"{DERIVED_EXTRA} characters; at most {NAME_MAX} in all)")
    if os.path.lexists(path):
        if path.is_dir():
            raise ParameterError(key, str(path), "is an existing folder, not a file")
        if not path.is_file():
            raise ParameterError(key, str(path), "exists and is not a regular file")
    _check_folder_path(path.parent, key, path)
    return path


def check_output_dir(path: str | Path, key: str = "--out") -> Path:
    """Check that ``path`` is (or can be created as) a writable folder; returns it. Writes nothing."""
    path = Path(path)
    _check_folder_path(path, key, path)
    return path


def is_replacing(path: str | Path) -> bool:
    """True if writing ``path`` replaces an existing file."""
    return Path(path).is_file()


def check_safe_name(name: str, source: str, key: str = "name") -> str:
    """``name`` is usable as a single file name: the scenario's own rule
    (:func:`cdso_twin.scenario.name_problem`), so that a name ``check`` accepts never fails later."""
    from .scenario import name_problem
    why = name_problem(name)
    if why:
        raise ParameterError(source, key, f"{name!r} is not usable as a file name for the default "
                                          f"output ({why}): rename it or give --out")
    return name


def default_output(root: str | Path, name: str, suffix: str, source: str, key: str = "name") -> Path:
    """``root/<name><suffix>``, refused unless it stays directly inside ``root``."""
    check_safe_name(name, source, key)
    root = Path(root)
    out = root / f"{name}{suffix}"
    if out.parent != root:                     # (not resolved: a symlinked results/<name>.h5 is fine)
        raise ParameterError(source, key, f"{name!r} would write outside '{root}': rename it or give --out")
    return out
