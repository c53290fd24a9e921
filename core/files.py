"""Files written so that a crash never leaves half of one: a temporary file beside it, then a rename.

Every output of sephyr (results, study tables, study definitions) goes
through :func:`write_atomically`.  Each writer gets its own temporary file
(two processes writing one folder never share one), the file takes the mode
the umask gives any new file (``mkstemp`` alone would make it 0600), and a
failed write leaves no temporary file behind.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Callable
from pathlib import Path

from .errors import ConfigError


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def write_atomically(path: str | Path, write: Callable[[Path], None]) -> None:
    """``write(tmp)`` fills a temporary file beside ``path``, which then replaces ``path`` in one rename.

    A symlink is written through to its target (the link stays a link); a device or FIFO (``/dev/null``)
    is written directly, never replaced by a regular file.
    """
    path = _target(Path(path))
    if is_special(path):
        write(path)
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    tmp = Path(name)
    try:
        write(tmp)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise


def write_text_atomically(path: str | Path, text: str) -> None:
    write_atomically(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))


def _target(path: Path) -> Path:
    """Where writing ``path`` lands: a symlink is written through to its target (the link stays)."""
    return Path(os.path.realpath(path)) if path.is_symlink() else path


def is_special(path: Path) -> bool:
    """An existing path that is not a regular file (a device such as /dev/null, a FIFO, a socket)."""
    target = _target(path)
    return target.exists() and not target.is_file() and not target.is_dir()


def check_output_path(path: str | Path, key: str) -> None:
    """Refuse, before any work, an output path sephyr could not write: a folder, a missing or read-only parent.

    Devices and FIFOs (``--out /dev/null``) are written through, not replaced.
    """
    target = _target(Path(path))
    if target.is_dir():
        raise ConfigError(key, f"{path} is a folder", accepted="a file path")
    if is_special(target):
        return
    parent = target.parent
    if not parent.is_dir():
        raise ConfigError(key, f"the folder {parent} does not exist", accepted="a path in an existing folder")
    if not os.access(parent, os.W_OK | os.X_OK) or (target.exists() and not os.access(target, os.W_OK)):
        raise ConfigError(key, f"{path} is not writable", accepted="a path in a folder you can write")
