"""Atomic file writes: temp file in the same folder, fsync, ``os.replace``, fsync of the folder.

Demos and models are written through ``write_file_atomic``, so a crash or a full disk leaves
the previous file (or none) and never a truncated one.
"""

from __future__ import annotations

import errno
import os
import secrets
from pathlib import Path

WRITE_MARGIN_BYTES = 1 << 20
"""Free space left over after a write (for the catalogue and logs) that `write_file_atomic`
insists on [bytes]."""


def write_file_atomic(path: str | os.PathLike[str], content: bytes) -> Path:
    """Write ``content`` to ``path`` atomically: temp file in the same folder, fsync,
    ``os.replace``, fsync of the folder. Checks free space first.

    Raises:
        OSError: ``errno.ENOSPC`` naming the bytes needed and free when the disk cannot hold
            ``content`` plus `WRITE_MARGIN_BYTES`; any write error. The target is then untouched
            and the temp file removed.
    """
    path = Path(path)
    st = os.statvfs(path.parent)
    free = st.f_bavail * st.f_frsize
    if free < len(content) + WRITE_MARGIN_BYTES:
        raise OSError(
            errno.ENOSPC,
            f"not enough free space to write {path.name}: need {len(content)} bytes"
            f" + {WRITE_MARGIN_BYTES} spare, {free} free",
            str(path),
        )
    tmp = path.parent / f".{path.name}.{secrets.token_hex(6)}.tmp"
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | os.O_NOFOLLOW, 0o666)  # umask
    try:
        try:
            view = memoryview(content)
            while view:
                view = view[os.write(fd, view) :]
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    dir_fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(dir_fd)
    finally:
        os.close(dir_fd)
    return path
