"""Write failures of the data folder as clear errors: a full disk is ``507 Insufficient Storage``.

Every write the server makes (demo files, model files, the SQLite catalogue) may meet a full disk
(``ENOSPC``, ``EDQUOT``, SQLite's "database or disk is full"). Those become `StorageFullError`,
answered 507 with ``{"detail": ...}`` naming what could not be written and what to do; other
storage errors are a JSON 500 naming the operation. Nothing is ever left half-written: demo and
model files are written atomically (``sim.atomic_write.write_file_atomic``).
"""

from __future__ import annotations

import errno
import logging
import os
import secrets
import sqlite3
from collections.abc import Callable
from pathlib import Path

from fastapi import FastAPI, Request
from fastapi.responses import JSONResponse, Response

from server.errors import ServerError

log = logging.getLogger(__name__)
_FULL_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT})


class StorageFullError(ServerError, OSError):
    """The data folder's disk is full; the message says what was not written and what to do."""

    def __init__(self, message: str) -> None:
        super().__init__(errno.ENOSPC, message)

    def __str__(self) -> str:
        return str(self.strerror)


def is_disk_full(exc: BaseException) -> bool:
    """Is ``exc`` (or what caused it) a full disk or quota?"""
    seen: BaseException | None = exc
    while seen is not None:
        if isinstance(seen, OSError) and seen.errno in _FULL_ERRNOS:
            return True
        if isinstance(seen, sqlite3.OperationalError) and "full" in str(seen).lower():
            return True
        seen = seen.__cause__ or seen.__context__
    return False


def free_bytes(folder: Path) -> int:
    """Bytes an unprivileged writer may still use on ``folder``'s filesystem."""
    st = os.statvfs(folder)
    return int(st.f_bavail * st.f_frsize)


def need_space(folder: Path, n_bytes: int, what: str) -> None:
    """Raise `StorageFullError` unless ``folder`` has room for ``n_bytes`` plus a margin."""
    from sim.atomic_write import WRITE_MARGIN_BYTES

    free = free_bytes(folder)
    if free < n_bytes + WRITE_MARGIN_BYTES:
        raise StorageFullError(
            f"disk full: {what} needs {n_bytes} bytes (+ {WRITE_MARGIN_BYTES} spare) in {folder},"
            f" {free} free"
        )


def save_via_temp(path: Path, write: Callable[[Path], object], what: str) -> None:
    """``write(temp)`` next to ``path``, fsync, rename onto ``path``; the temp goes on failure.

    For writers that only take a path (model files). A full disk raises `StorageFullError`.
    """
    need_space(path.parent, 0, what)
    tmp = path.with_name(f".{path.stem}.{secrets.token_hex(6)}.tmp{path.suffix}")
    try:
        write(tmp)
        fd = os.open(tmp, os.O_RDONLY | os.O_NOFOLLOW)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
    except BaseException as exc:
        tmp.unlink(missing_ok=True)
        if is_disk_full(exc) and not isinstance(exc, StorageFullError):
            raise StorageFullError(f"disk full: could not write {what} {path} ({exc})") from exc
        raise


async def _storage_error(request: Request, exc: Exception) -> Response:
    if is_disk_full(exc):
        detail = str(exc) if isinstance(exc, StorageFullError) else f"disk full: {exc}"
        return JSONResponse({"detail": detail}, status_code=507)
    log.error("storage error on %s %s: %s", request.method, request.url.path, exc)
    what = "catalogue" if isinstance(exc, sqlite3.Error) else "file"
    return JSONResponse(
        {"detail": f"{what} error in the data folder: {type(exc).__name__}: {exc}"},
        status_code=500,
    )


async def _unexpected(request: Request, exc: Exception) -> Response:
    """Last resort: a JSON 500 naming the error type (the traceback goes to the log)."""
    if is_disk_full(exc):
        return await _storage_error(request, exc)
    log.exception("unhandled error on %s %s", request.method, request.url.path, exc_info=exc)
    detail = f"internal error: {type(exc).__name__}: {exc}"
    return JSONResponse({"detail": detail}, status_code=500)


def install_storage_errors(app: FastAPI) -> None:
    """507/500 JSON handlers for OSError and SQLite errors, and a JSON last resort."""
    app.add_exception_handler(OSError, _storage_error)
    app.add_exception_handler(sqlite3.Error, _storage_error)
    app.add_exception_handler(Exception, _unexpected)
