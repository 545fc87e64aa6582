"""Safe file input and output: read only regular files, within a size limit; write only regular files, atomically.

Reading (:func:`open_regular`, :func:`read_bytes`, :func:`read_text`) opens without blocking and checks the open
file (``fstat``), so a FIFO, a device such as ``/dev/zero`` or a directory is refused before a byte is read, and a
file above the caller's size limit is refused rather than read until memory runs out. A UTF-8 byte-order mark is
dropped.

Writing (:func:`atomic_write`, :func:`open_new`) refuses an existing output that is not a regular file (a symlink
is followed: a link to a regular file is written through, a link to anything else refused), writes a temporary
file beside the target, ``fsync``s it, renames it over the target and ``fsync``s the directory, so a crash or a
power cut leaves either the old file or the whole new one. :func:`check_output` also refuses to overwrite an
input or (unless forced) an existing file.

Each function takes ``error``, which builds the caller's own error class from a reason ("not a regular file (a
FIFO)"), so a message names the file the way its format does. :func:`shorten` and :func:`quoted` bound quoted
input in messages.
"""

from __future__ import annotations

import contextlib
import os
import stat
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import IO

__all__ = [
    "MAX_CONFIG_BYTES",
    "QUOTE_LIMIT",
    "shorten",
    "quoted",
    "open_regular",
    "read_bytes",
    "read_text",
    "check_output",
    "atomic_write",
    "open_new",
]

ErrorFactory = Callable[[str], Exception]

MAX_CONFIG_BYTES = 1 << 20  # 1 MiB: an arm description, deformation or calibration file (the shipped ones are < 8 kB)
QUOTE_LIMIT = 80  # characters of file content quoted in a message
_BOM = "\ufeff"


def shorten(text: str, limit: int = QUOTE_LIMIT) -> str:
    """``text`` cut to ``limit`` characters plus "…" when longer (for quoting input in a message)."""
    return text if len(text) <= limit else text[:limit] + "…"


def quoted(text: str, limit: int = QUOTE_LIMIT) -> str:
    r"""``text`` :func:`shorten`\ ed and quoted as Python would (``'abc…'``; control characters escaped)."""
    return repr(shorten(text, limit))


def _kind(mode: int) -> str:
    """What a non-regular file is, in words."""
    for test, name in (
        (stat.S_ISDIR, "a directory"),
        (stat.S_ISFIFO, "a FIFO"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISSOCK, "a socket"),
    ):
        if test(mode):
            return name
    return "not a plain file"


def _reason(exc: OSError) -> str:
    return exc.strerror or str(exc)


def open_regular(path: str | Path, error: ErrorFactory) -> IO[bytes]:
    """``path`` opened for binary reading if it is a regular file (symlinks followed), else ``error(reason)``:
    "no such file", "not a regular file (a FIFO)", "cannot read: ...". Opening never blocks (O_NONBLOCK, so a FIFO
    without a writer cannot hang it) and the type is checked on the open file, not on a name that could change."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except FileNotFoundError:
        raise error("no such file") from None
    except OSError as exc:
        raise error(f"cannot read: {_reason(exc)}") from None
    except ValueError:  # a NUL in the name
        raise error("not a valid file name") from None
    try:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            raise error(f"not a regular file ({_kind(mode)})")
        os.set_blocking(fd, True)
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise


def read_bytes(path: str | Path, error: ErrorFactory, *, limit: int = MAX_CONFIG_BYTES) -> bytes:
    """The bytes of the regular file at ``path`` (see :func:`open_regular`); ``error`` when it exceeds ``limit``
    bytes (checked before reading, and again while reading in case it grows)."""
    with open_regular(path, error) as f:
        size = os.fstat(f.fileno()).st_size
        if size > limit:
            raise error(f"too large ({size} bytes; the limit is {limit})")
        try:
            data = f.read(limit + 1)
        except OSError as exc:
            raise error(f"cannot read: {_reason(exc)}") from None
    if len(data) > limit:
        raise error(f"too large (over {limit} bytes)")
    return data


def read_text(path: str | Path, error: ErrorFactory, *, limit: int = MAX_CONFIG_BYTES, refuse_nul: bool = False) -> str:
    """The UTF-8 text of the regular file at ``path`` (at most ``limit`` bytes; a leading byte-order mark dropped),
    else ``error(reason)``: as :func:`read_bytes`, "not UTF-8 text (byte k)", and with ``refuse_nul`` "not a text
    file (NUL byte at offset k)" (for a format whose parser would not say so itself)."""
    raw = read_bytes(path, error, limit=limit)
    nul = raw.find(b"\x00") if refuse_nul else -1
    if nul >= 0:
        raise error(f"not a text file (NUL byte at offset {nul})")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise error(f"not UTF-8 text (byte {exc.start})") from None
    return text.removeprefix(_BOM)


# ------------------------------------------------------------------------------------------------------ writing


def _same_file(a: Path, b: Path) -> bool:
    try:
        return a.exists() and b.exists() and os.path.samefile(a, b)
    except (OSError, ValueError):
        return False


def check_output(
    path: str | Path, error: ErrorFactory, *, force: bool = True, inputs: Sequence[str | Path] = ()
) -> Path:
    """The file to write for output ``path``: ``path`` itself, or the regular file a symlink there points to.

    ``error(reason)`` when an existing ``path`` is not a regular file, when it is one of ``inputs`` (it would be
    overwritten while still needed) or, unless ``force``, when it exists at all."""
    path = Path(path)
    for source in inputs:
        if _same_file(path, Path(source)):
            raise error("is also an input of this command; write to another file")
    try:
        mode = os.stat(path).st_mode
    except FileNotFoundError:
        if path.is_symlink():
            raise error("is a dangling symbolic link") from None
        return path
    except OSError as exc:
        raise error(f"cannot write: {_reason(exc)}") from None
    except ValueError:  # a NUL in the name
        raise error("not a valid file name") from None
    if not stat.S_ISREG(mode):
        raise error(f"not a regular file ({_kind(mode)}); refusing to replace it")
    if not force:
        raise error("already exists (keeping it)")
    return Path(os.path.realpath(path)) if path.is_symlink() else path


def _umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


def _fsync_dir(directory: Path) -> None:
    """Make a rename in ``directory`` durable (best effort: some file systems cannot open a directory)."""
    try:
        fd = os.open(directory, os.O_RDONLY | os.O_DIRECTORY | os.O_CLOEXEC)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_write(
    path: str | Path, error: ErrorFactory, *, force: bool = True, inputs: Sequence[str | Path] = ()
) -> Iterator[IO[str]]:
    """A text file (UTF-8, "\\n" newlines) that replaces ``path`` only when the ``with`` block completes.

    ``path`` is checked by :func:`check_output` first. The temporary file lives beside the target, gets the
    permissions of the file it replaces (a new one: 0666 less the umask), is ``fsync``ed before the rename, and
    the directory after it. On any error the temporary file is removed and ``path`` is as it was; an ``OSError``
    becomes ``error("cannot write: ...")``."""
    import tempfile  # here, not at the top: it pulls in shutil, random and the compressors, which `import armctl` need not

    target = check_output(path, error, force=force, inputs=inputs)
    try:
        mode = stat.S_IMODE(os.stat(target).st_mode)
    except FileNotFoundError:
        mode = 0o666 & ~_umask()
    except OSError as exc:
        raise error(f"cannot write: {_reason(exc)}") from None
    directory = target.parent
    try:
        fd, tmp = tempfile.mkstemp(dir=directory, prefix=f".{target.name}.", suffix=".tmp")
    except OSError as exc:
        raise error(f"cannot write: {_reason(exc)}") from None
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="\n") as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, mode)
        os.replace(tmp, target)
        _fsync_dir(directory)
    except OSError as exc:
        raise error(f"cannot write: {_reason(exc)}") from None
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)


def open_new(path: str | Path, error: ErrorFactory, *, force: bool = False) -> IO[str]:
    """``path`` opened for writing text (UTF-8, "\\n" newlines), for a file written live (a recording).

    An existing file is refused unless ``force`` (then emptied), and in any case refused when it is not a regular
    file: the type is checked on the open file before anything is truncated. Opening never blocks."""
    target = check_output(path, error, force=force)
    flags = os.O_WRONLY | os.O_CREAT | os.O_NONBLOCK | os.O_CLOEXEC | (0 if force else os.O_EXCL)
    try:
        fd = os.open(target, flags, 0o666)
    except FileExistsError:
        raise error("already exists (keeping it)") from None
    except OSError as exc:
        raise error(f"cannot write: {_reason(exc)}") from None
    try:
        mode = os.fstat(fd).st_mode
        if not stat.S_ISREG(mode):
            raise error(f"not a regular file ({_kind(mode)}); refusing to write to it")
        os.set_blocking(fd, True)
        os.ftruncate(fd, 0)
        return os.fdopen(fd, "w", encoding="utf-8", newline="\n")
    except OSError as exc:
        os.close(fd)
        raise error(f"cannot write: {_reason(exc)}") from None
    except BaseException:
        os.close(fd)
        raise
