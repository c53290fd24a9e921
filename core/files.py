"""Files written so that a crash never leaves half of one: a temporary file beside it, then a rename.

Every output of sephyr (results, study tables, study definitions) goes
through :func:`write_atomically`.  Each writer gets its own temporary file
(two processes writing one folder never share one), the file takes the mode
the umask gives any new file (``mkstemp`` alone would make it 0600), and a
failed write leaves no temporary file behind.
"""

from __future__ import annotations

import contextlib
import errno
import os
import stat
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
    _replace_with(path, write)


def _replace_with(path: Path, write: Callable[[Path], None]) -> None:
    """``write(tmp)`` into a fresh temporary file beside ``path``, renamed over ``path`` (the entry itself)."""
    fd, name = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    tmp = Path(name)
    try:
        write(tmp)
        os.chmod(tmp, 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException as exc:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        if isinstance(exc, OSError) and exc.errno is not None and exc.filename is None:  # write() names no file
            exc.filename = str(path)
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


# -- files inside a folder sephyr owns (a study's results) -------------------------------------------------------
# A study folder may come from someone else: a link in it must never make sephyr write (or read) elsewhere,
# and a FIFO must never make it wait forever. These helpers look at the entry itself (lstat, O_NOFOLLOW),
# never through it.


def _kind(mode: int) -> str:
    if stat.S_ISLNK(mode):
        return "a symbolic link"
    if stat.S_ISDIR(mode):
        return "a folder"
    if stat.S_ISFIFO(mode):
        return "a FIFO"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "a device or special file"


def _refuse(path: Path, mode: int) -> ConfigError:
    return ConfigError(
        str(path),
        f"is {_kind(mode)}, not a file sephyr wrote",
        accepted="a regular file inside the folder (remove it, or use a new folder: sephyr never writes or reads "
        "through links or special files in a study folder)",
    )


def regular_file_exists(path: str | Path) -> bool:
    """Whether ``path`` is a regular file; False when nothing is there; anything else (a link, a FIFO) is refused."""
    path = Path(path)
    try:
        mode = os.lstat(path).st_mode
    except FileNotFoundError:
        return False
    if not stat.S_ISREG(mode):
        raise _refuse(path, mode)
    return True


def open_regular(path: str | Path, flags: int = os.O_RDONLY, mode: int = 0o666) -> int:
    """A descriptor of the regular file ``path``, opened without following a link or blocking on a FIFO."""
    path = Path(path)
    try:
        fd = os.open(path, flags | os.O_NOFOLLOW | os.O_NONBLOCK, mode)
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise _refuse(path, stat.S_IFLNK) from None
        if exc.errno == errno.ENXIO:  # a FIFO opened for writing with no reader
            raise _refuse(path, stat.S_IFIFO) from None
        raise
    info = os.fstat(fd)
    if not stat.S_ISREG(info.st_mode):
        os.close(fd)
        raise _refuse(path, info.st_mode)
    os.set_blocking(fd, True)
    return fd


def read_regular_text(path: str | Path, limit: int) -> str:
    """The text of the regular file ``path`` (UTF-8, undecodable bytes replaced), refused beyond ``limit`` bytes."""
    with os.fdopen(open_regular(path), "rb") as fh:
        data = fh.read(limit + 1)
    if len(data) > limit:
        raise ConfigError(str(path), f"is larger than {limit:,} bytes", accepted="a file as sephyr writes it")
    return data.decode("utf-8", errors="replace")


def write_in_folder(path: str | Path, write: Callable[[Path], None]) -> None:
    """Like :func:`write_atomically`, but never through what is at ``path``: a link or special file there is
    refused, and the rename replaces the entry itself."""
    path = Path(path)
    regular_file_exists(path)
    _replace_with(path, write)


def write_text_in_folder(path: str | Path, text: str) -> None:
    write_in_folder(path, lambda tmp: tmp.write_text(text, encoding="utf-8"))
