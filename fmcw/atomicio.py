"""Writing output files without destroying anything and without half-written results.

Every command that writes a file goes through :func:`atomic_output` (a file
object) or :func:`atomic_path` (a path, for writers that want a name, such as
``matplotlib``'s ``savefig`` or ``np.savez``):

- the target's folder must exist and the target must not be a folder: a
  clear :class:`OutputError` naming the path, before any work is done;
- a regular target (or a new one) is written to a temporary file beside it,
  flushed and ``fsync``-ed, then renamed over the target, so that a reader
  never sees a half-written file and an interrupted or failed write leaves
  the target as it was;
- on any failure, Ctrl-C included, only the temporary file is removed: never
  the target, and never anything the toolkit did not create;
- a target that exists and is not a regular file (``/dev/null``, a FIFO, a
  terminal) is written to directly and never renamed or removed;
- write errors (a full device, a read-only file system, permissions) become
  :class:`OutputError` naming the path and the reason.

Examples
--------
>>> import os, tempfile
>>> d = tempfile.mkdtemp()
>>> with atomic_output(os.path.join(d, "a.txt"), "w") as f:
...     _ = f.write("hello")
>>> open(os.path.join(d, "a.txt")).read()
'hello'
>>> with atomic_output(os.path.join(d, "missing", "a.txt")) as f:
...     pass
Traceback (most recent call last):
...
fmcw.atomicio.OutputError: output .../missing/a.txt: folder .../missing does not exist
"""

from __future__ import annotations

import contextlib
import errno
import os
import secrets
import stat
from pathlib import Path

from .errors import FmcwError

__all__ = ["OutputError", "check_output_path", "check_output_folder", "atomic_output", "atomic_path"]

#: errno values that say the output, not the input, failed.
_WRITE_ERRNOS = {errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EROFS}


class OutputError(FmcwError):
    """An output file cannot be written (missing folder, a folder, full device, permissions)."""


def _why(exc: OSError) -> str:
    return exc.strerror or str(exc)


def check_output_path(path, *, what: str = "output") -> tuple[Path, bool]:
    """Check that ``path`` can be an output file; return ``(target, special)``.

    ``target`` is the path with symbolic links resolved (the file that will be
    written); ``special`` is True when it exists and is not a regular file
    (``/dev/null``, a FIFO), which is then written to directly.

    Raises
    ------
    OutputError
        When the path is empty, names a folder, or its folder does not exist
        or is not a folder.
    """
    text = os.fspath(path)
    if not text:
        raise OutputError(f"{what}: the path is empty")
    p = Path(text)
    try:
        st = p.stat()
    except FileNotFoundError:
        st = None
    except OSError as exc:
        raise OutputError(f"{what} {p}: cannot be examined: {_why(exc)}") from None
    if st is not None:
        if stat.S_ISDIR(st.st_mode):
            raise OutputError(f"{what} {p} is a folder; give a file name")
        if not stat.S_ISREG(st.st_mode):
            return p, True
        return Path(os.path.realpath(p)), False
    if p.is_symlink():  # a dangling link: write where it points
        p = Path(os.path.realpath(p))
    parent = p.parent
    if not parent.exists():
        raise OutputError(f"{what} {p}: folder {parent} does not exist")
    if not parent.is_dir():
        raise OutputError(f"{what} {p}: {parent} is not a folder")
    return p, False


def _temp_beside(target: Path) -> Path:
    # the target's suffix is kept: np.savez and savefig go by it
    return target.with_name(f".{target.name}.{os.getpid()}-{secrets.token_hex(4)}.tmp{target.suffix}")


def _convert(exc: OSError, what: str, target: Path):
    return OutputError(f"{what} {target}: cannot write: {_why(exc)}")


def _is_ours(exc: BaseException, temp: Path | None, target: Path) -> bool:
    """Whether an OSError raised inside the block is about writing the output."""
    if not isinstance(exc, OSError):
        return False
    if exc.errno in _WRITE_ERRNOS:
        return True
    names = {os.fspath(target)} | ({os.fspath(temp)} if temp is not None else set())
    return exc.filename is not None and os.fspath(exc.filename) in names


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_path(path, *, what: str = "output"):
    """Yield a temporary path beside ``path``; on success it replaces ``path``.

    For writers that take a file name (``np.savez``, ``savefig``,
    ``torch.save``). The temporary name ends with the target's suffix. When
    ``path`` names an existing non-regular file (``/dev/null``, a FIFO), a
    path in a scratch folder of the system's temporary folder is yielded and
    what the writer wrote there is copied into the target on success; the
    target is never renamed or removed.
    """
    target, special = check_output_path(path, what=what)
    if special:
        # written to a scratch file first, in a scratch folder (a writer may add a suffix to a
        # name without one: np.save("/dev/null") would write "/dev/null.npy"), then copied into
        # the FIFO or device; the target itself is never renamed or removed
        import shutil
        import tempfile

        scratch_dir = Path(tempfile.mkdtemp(prefix="fmcw-out-"))
        scratch = scratch_dir / ("out" + target.suffix)
        try:
            yield scratch
            written = sorted(scratch_dir.iterdir())
            if len(written) != 1:
                raise OutputError(f"{what} {target}: the writer left {len(written)} files, expected one")
            with open(written[0], "rb") as src, open(target, "wb") as dst:
                shutil.copyfileobj(src, dst)
        except OSError as exc:
            if _is_ours(exc, scratch, target):
                raise _convert(exc, what, target) from None
            raise
        finally:
            shutil.rmtree(scratch_dir, ignore_errors=True)
        return
    temp = _temp_beside(target)
    try:
        keep_mode = stat.S_IMODE(target.stat().st_mode)  # a file replaced keeps its permissions
    except OSError:
        keep_mode = None
    try:
        yield temp
        if not temp.exists():
            raise OutputError(f"{what} {target}: nothing was written")
        fd = os.open(temp, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        if keep_mode is not None:
            os.chmod(temp, keep_mode)
        os.replace(temp, target)
        _fsync_dir(target.parent)
    except OSError as exc:
        _remove(temp)
        if _is_ours(exc, temp, target):
            raise _convert(exc, what, target) from None
        raise
    except BaseException:
        _remove(temp)
        raise


@contextlib.contextmanager
def atomic_output(path, mode: str = "wb", *, what: str = "output", encoding: str | None = None,
                  newline: str | None = None):
    """Yield a file object open for writing; on success it replaces ``path``.

    Parameters
    ----------
    path : path-like
        The output file.
    mode : {"wb", "w"}
        Binary or text.
    what : str
        What the file is, for error messages (``"point file"``, ``"-o"``).
    encoding, newline
        For text mode, as in :func:`open`.
    """
    if mode not in ("wb", "w"):
        raise OutputError(f"atomic_output mode = {mode!r}: only 'wb' and 'w' are supported")
    if mode == "wb" and (encoding is not None or newline is not None):
        raise OutputError("atomic_output: encoding and newline are for text mode")
    target, special = check_output_path(path, what=what)
    if special:  # /dev/null, a FIFO: written directly, never renamed or removed
        try:
            handle = open(target, mode, encoding=encoding, newline=newline)
        except OSError as exc:
            raise _convert(exc, what, target) from None
        try:
            yield handle
        except BaseException as exc:  # a failed write, Ctrl-C, a failure of the caller
            _abandon(handle)
            if isinstance(exc, OSError) and _is_ours(exc, None, target):
                raise _convert(exc, what, target) from None
            raise
        try:
            handle.close()
        except OSError as exc:
            raise _convert(exc, what, target) from None
        return
    with atomic_path(target, what=what) as temp:
        try:
            handle = open(temp, mode, encoding=encoding, newline=newline)
        except OSError as exc:
            raise _convert(exc, what, Path(path)) from None
        try:
            yield handle
            handle.flush()
        except OSError as exc:
            _close_quietly(handle)
            if _is_ours(exc, temp, Path(path)):
                raise _convert(exc, what, Path(path)) from None
            raise
        except BaseException:
            _close_quietly(handle)
            raise
        try:
            handle.close()
        except OSError as exc:
            raise _convert(exc, what, Path(path)) from None


def _abandon(handle) -> None:
    """Close a FIFO's or device's handle after a failure without waiting to flush what is still buffered.

    A reader that stopped reading (the other end of a FIFO, a paused
    terminal) would otherwise block the final flush, and with it an
    interrupted command, forever: the descriptor is made non-blocking first,
    so the flush fails at once (that data is dropped: the write failed anyway)
    and the descriptor is closed.
    """
    try:
        os.set_blocking(handle.fileno(), False)
    except (OSError, ValueError):
        pass
    _close_quietly(handle)


def _close_quietly(handle) -> None:
    """Close ``handle``, ignoring the error a full device gives again on the final flush."""
    try:
        handle.close()
    except OSError:
        pass


def _remove(temp: Path) -> None:
    try:
        temp.unlink()
    except FileNotFoundError:
        pass
    except OSError:  # pragma: no cover - e.g. the folder went away
        pass


def check_output_folder(path, *, overwrite: bool = False, option: str = "-o") -> Path:
    """Check that ``path`` can be an output folder without overwriting anything by accident.

    A folder that does not exist, or an empty one, is fine. A folder that
    holds files already (a capture folder of an earlier run, say) is refused
    unless ``overwrite``: then files of the same names are replaced and the
    others are left.

    Raises
    ------
    OutputError
        When ``path`` is a file, or a folder with files in it and not
        ``overwrite`` (naming a few of them and the option that allows it).
    """
    folder = Path(path)
    if folder.exists() and not folder.is_dir():
        raise OutputError(f"{option} {folder}: exists and is not a folder")
    if overwrite or not folder.is_dir():
        return folder
    try:
        names = sorted(entry.name for entry in os.scandir(folder))
    except OSError as exc:
        raise OutputError(f"{option} {folder}: cannot list the folder: {_why(exc)}") from None
    if names:
        shown = ", ".join(names[:4]) + (f" and {len(names) - 4} more" if len(names) > 4 else "")
        raise OutputError(f"{option} {folder}: the folder holds files already ({shown}); refusing to overwrite "
                          f"them: give a new folder, or add --overwrite to replace them")
    return folder
