"""Opening files that come from outside without hanging on them.

A path given by a user may name a FIFO, a terminal or a device: opening it
for reading blocks until someone writes, and reading it never ends. Readers
of profiles, captures, point files and checkpoints therefore go through
:func:`regular_file` or :func:`open_untrusted`, which refuse anything that is
not a regular file, checked on the opened descriptor (opened non-blocking, so
the check itself cannot hang). Reading a stream is an explicit choice that
the caller makes (for example ``-`` for standard input).

Examples
--------
>>> import os, tempfile
>>> d = tempfile.mkdtemp()
>>> os.mkfifo(os.path.join(d, "pipe"))
>>> regular_file(os.path.join(d, "pipe"), what="profile")
Traceback (most recent call last):
...
fmcw.untrusted.NotARegularFileError: profile .../pipe is a FIFO, not a regular file; refusing to read it
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from .errors import FmcwError

__all__ = ["NotARegularFileError", "regular_file", "open_untrusted", "describe_file_mode", "read_bounded", "excerpt",
           "EXCERPT_CHARS"]

#: Characters of a value from outside that a message may quote (:func:`excerpt`).
EXCERPT_CHARS = 40


class NotARegularFileError(FmcwError, ValueError):
    """A path given as a file names a FIFO, a device, a socket or a folder."""


def describe_file_mode(mode: int) -> str:
    """What a ``st_mode`` names, for messages: ``"a FIFO"``, ``"a folder"``, ... or ``"not a regular file"``."""
    for test, name in (
        (stat.S_ISFIFO, "a FIFO"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISSOCK, "a socket"),
        (stat.S_ISDIR, "a folder"),
    ):
        if test(mode):
            return name
    return "not a regular file"


def _refuse(path, what, mode):
    raise NotARegularFileError(
        f"{what} {path} is {describe_file_mode(mode)}, not a regular file; refusing to read it")


def regular_file(path, *, what: str = "file") -> Path:
    """``Path(path)`` if it names an existing regular file (links followed), else a clear error.

    Raises
    ------
    FmcwError
        ``NotARegularFileError`` for FIFOs, devices, sockets and folders; ``FmcwError``
        when the path does not exist or cannot be examined.
    """
    p = Path(path)
    try:
        st = p.stat()
    except FileNotFoundError:
        raise FmcwError(f"{what} {p} does not exist") from None
    except OSError as exc:
        raise FmcwError(f"{what} {p} cannot be examined: {exc.strerror or exc}") from None
    if not stat.S_ISREG(st.st_mode):
        _refuse(p, what, st.st_mode)
    return p


def open_untrusted(path, mode: str = "rb", *, what: str = "file", buffering: int = -1):
    """Open a regular file for binary reading without ever blocking on a FIFO or device.

    The file is opened with ``O_NONBLOCK`` and checked with ``fstat`` on the
    descriptor (so a path swapped between check and open is still refused);
    the returned object is an ordinary blocking binary file (``buffering=0``:
    unbuffered, so ``readinto`` goes straight to the caller's buffer).
    """
    if mode != "rb":
        raise FmcwError(f"open_untrusted mode = {mode!r}: only 'rb' is supported")
    p = Path(path)
    try:
        fd = os.open(p, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise FmcwError(f"{what} {p} does not exist") from None
    except IsADirectoryError:
        raise NotARegularFileError(f"{what} {p} is a folder, not a regular file; refusing to read it") from None
    except OSError as exc:
        raise FmcwError(f"{what} {p} cannot be opened: {exc.strerror or exc}") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            _refuse(p, what, st.st_mode)
        if hasattr(os, "set_blocking"):
            os.set_blocking(fd, True)
        return os.fdopen(fd, mode, buffering=buffering)
    except BaseException:
        os.close(fd)
        raise


def excerpt(value, max_chars: int = EXCERPT_CHARS) -> str:
    """A short, escaped excerpt of a value from outside, for messages.

    Strings are cut to ``max_chars`` characters and written with :func:`ascii`
    (control characters, newlines and non-ASCII escaped, so a message stays
    one line and short); other values by their ``repr``, cut the same way
    (a huge list is never turned into text whole).

    Examples
    --------
    >>> print(excerpt("root:x:0:0:root"))
    'root:x:0:0:root'
    >>> print(excerpt("x" * 100, 8))
    'xxxxxxxx'... (100 characters)
    >>> print(excerpt(list(range(200000)), 12))
    [0, 1, 2, 3,...
    """
    if isinstance(value, str):
        if len(value) <= max_chars:
            return ascii(value)
        return f"{ascii(value[:max_chars])}... ({len(value)} characters)"
    text = ascii(_safe_repr(value, max_chars))[1:-1]
    return text if len(text) <= max_chars else text[:max_chars] + "..."


def _safe_repr(value, max_chars):
    """``repr(value)``, computed without building the repr of a huge container first."""
    if isinstance(value, (list, tuple)) and len(value) > max_chars:
        head = repr(type(value)(value[:max_chars]))
        return head[:-1] + ", ...]" if isinstance(value, list) else head[:-1] + ", ...)"
    if isinstance(value, dict) and len(value) > max_chars:
        return "{" + ", ".join(f"{k!r}: ..." for k in list(value)[:max_chars]) + ", ...}"
    try:
        return repr(value)
    except (RecursionError, ValueError):  # deep nesting; an int too long to print
        return f"<{type(value).__name__}>"


def _inside(real: str, folder: str) -> bool:
    try:
        return os.path.commonpath([real, folder]) == folder
    except ValueError:
        return False


def read_bounded(path, *, max_bytes: int, what: str = "file", folder=None) -> bytes:
    """The bytes of a small regular file from outside, or a clear error; never hangs, never reads more.

    Parameters
    ----------
    path : path-like
    max_bytes : int
        The file may hold at most this many bytes (checked on the opened
        descriptor before reading, and again on what was read).
    what : str
        What the file is, for messages (``"capture sidecar"``).
    folder : path-like, optional
        The file must lie in this folder: a symbolic link that leads out of
        it is refused without being opened (the message does not name where
        it leads).

    Raises
    ------
    FmcwError
        Missing, not a regular file (a FIFO, a device: refused without
        blocking), a link out of ``folder``, unreadable, or over ``max_bytes``.
    """
    p = Path(path)
    target = os.fspath(p)
    if folder is not None:
        base = os.path.realpath(folder)
        target = os.path.realpath(p)
        if not _inside(target, base):
            raise NotARegularFileError(f"{what} {p} is a link to a file outside its folder {folder}; refusing to "
                                       "read it")
    try:
        fd = os.open(target, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0) | getattr(os, "O_CLOEXEC", 0)
                     | (getattr(os, "O_NOFOLLOW", 0) if folder is not None else 0))
    except FileNotFoundError:
        raise FmcwError(f"{what} {p} does not exist") from None
    except IsADirectoryError:
        raise NotARegularFileError(f"{what} {p} is a folder, not a regular file; refusing to read it") from None
    except OSError as exc:
        raise FmcwError(f"{what} {p} cannot be opened: {exc.strerror or exc}") from None
    with os.fdopen(fd, "rb", buffering=0) as handle:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            _refuse(p, what, st.st_mode)
        if st.st_size > max_bytes:
            raise FmcwError(f"{what} {p}: {st.st_size} bytes is over the limit of {max_bytes} bytes")
        os.set_blocking(fd, True)
        try:
            data = handle.read(max_bytes + 1)  # the file may grow between fstat and read
        except OSError as exc:
            raise FmcwError(f"{what} {p} cannot be read: {exc.strerror or exc}") from None
    if len(data) > max_bytes:
        raise FmcwError(f"{what} {p}: over the limit of {max_bytes} bytes")
    return data
