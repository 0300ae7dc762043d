"""The user's files, read and written safely: bounded regular-file reads, durable replaces.

Reading: a path is opened without blocking (a FIFO with no writer would hang a plain read),
refused unless it is a regular file, and read up to a size cap (``--config /dev/zero`` would
read until memory ran out). Writing: the new contents go to a temporary file beside the
target, which is fsync'd, renamed over the target, and the directory fsync'd, so after a
power cut the path holds the old contents or the new, never a torn mix or nothing.

Here because every layer writes or reads user files (config, calibration, plan pictures, bench
reports, images) and the top level of ``graspd/`` has no room for a module of its own.
"""

from __future__ import annotations

import contextlib
import os
import stat
import tempfile
from pathlib import Path

from graspd.errors import GraspdError, InputError


def read_regular(path: str | Path, what: str, max_bytes: int,
                 error: type[GraspdError] = InputError) -> bytes:
    """The bytes of a regular file of at most ``max_bytes``; anything else ``error(one line)``."""
    p = Path(path)
    try:
        fd = os.open(p, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except FileNotFoundError:
        raise error(f"{what}: no such file {p}") from None
    except IsADirectoryError:
        raise error(f"{what}: {p} is a directory, not a file") from None
    except (OSError, ValueError) as err:  # ValueError: a NUL in the path
        raise error(f"{what}: cannot read {p}: {getattr(err, 'strerror', None) or err}") \
            from None
    try:
        st = os.fstat(fd)
        if stat.S_ISDIR(st.st_mode):
            raise error(f"{what}: {p} is a directory, not a file")
        if not stat.S_ISREG(st.st_mode):
            raise error(f"{what}: {p} is not a regular file (a FIFO, socket or device)")
        if st.st_size > max_bytes:
            raise error(f"{what}: {p} is {st.st_size} bytes, over the {max_bytes}-byte limit")
        with os.fdopen(os.dup(fd), "rb") as f:
            data = f.read(max_bytes + 1)
    except OSError as err:
        raise error(f"{what}: cannot read {p}: {err.strerror or err}") from None
    finally:
        os.close(fd)
    if len(data) > max_bytes:  # it grew while we read
        raise error(f"{what}: {p} is over the {max_bytes}-byte limit")
    return data


def write_atomic(path: str | Path, data: bytes | str, what: str,
                 mode: int | None = None) -> None:
    """Replace ``path`` by ``data`` durably (module doc); failures are one-line InputErrors.

    ``mode``: the new file's permissions; default: the old file's, else 0644.
    """
    p = Path(path)
    payload = data.encode("utf-8") if isinstance(data, str) else data
    directory = p.parent if str(p.parent) else Path(".")
    try:
        if mode is None:
            mode = p.stat().st_mode & 0o777 if p.exists() else 0o644
        fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", dir=directory)
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(payload)
                f.flush()
                os.fsync(f.fileno())
            os.chmod(tmp, mode)
            os.replace(tmp, p)
        except BaseException:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
            raise
        _fsync_dir(directory)
    except (OSError, ValueError) as err:
        raise InputError(f"{what}: cannot write {p}: {getattr(err, 'strerror', None) or err}") \
            from None


def _fsync_dir(directory: Path) -> None:
    """Make the rename itself durable (some filesystems refuse to fsync a directory)."""
    fd = os.open(directory, os.O_RDONLY | os.O_DIRECTORY | os.O_CLOEXEC)
    try:
        with contextlib.suppress(OSError):
            os.fsync(fd)
    finally:
        os.close(fd)
