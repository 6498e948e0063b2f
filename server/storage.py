"""Write failures of the data folder as clear errors: a full disk is ``507 Insufficient Storage``.

Every write the server makes (demo files, model files, the SQLite catalogue) may meet a full disk
(``ENOSPC``, ``EDQUOT``, SQLite's "database or disk is full"). Those become `StorageFullError`,
answered 507 with ``{"detail": ...}`` naming what could not be written and what to do; other
storage errors are a JSON 500 naming the operation. Nothing is ever left half-written: demo and
model files are written atomically (``sim.atomic_write.write_file_atomic``).
"""

from __future__ import annotations

import contextlib
import errno
import logging
import os
import secrets
import sqlite3
from collections.abc import Callable
from pathlib import Path
from typing import cast

from fastapi import FastAPI, WebSocket
from fastapi.responses import JSONResponse, Response
from starlette.requests import HTTPConnection
from starlette.types import ExceptionHandler
from starlette.websockets import WebSocketState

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


async def _close_socket(ws: WebSocket, exc: Exception) -> None:
    """A websocket handler failed (e.g. its client vanished mid-send: uvicorn raises an
    ``OSError``): log it and close the socket with 1011 if it is still open. No HTTP response."""
    log.warning("websocket %s ended by %s: %s", ws.url.path, type(exc).__name__, exc)
    if ws.application_state == WebSocketState.CONNECTED and (
        ws.client_state == WebSocketState.CONNECTED
    ):
        with contextlib.suppress(OSError, RuntimeError):  # the peer is gone already
            await ws.close(code=1011, reason=type(exc).__name__)
    elif ws.application_state == WebSocketState.CONNECTING:
        with contextlib.suppress(OSError, RuntimeError):
            await ws.close(code=1011)  # refuses the handshake


async def _storage_error(conn: HTTPConnection, exc: Exception) -> Response | None:
    if isinstance(conn, WebSocket):
        await _close_socket(conn, exc)
        return None
    if is_disk_full(exc):
        detail = str(exc) if isinstance(exc, StorageFullError) else f"disk full: {exc}"
        return JSONResponse({"detail": detail}, status_code=507)
    method = conn.scope.get("method", "?")
    log.error("storage error on %s %s: %s", method, conn.url.path, exc)
    what = "catalogue" if isinstance(exc, sqlite3.Error) else "file"
    return JSONResponse(
        {"detail": f"{what} error in the data folder: {type(exc).__name__}: {exc}"},
        status_code=500,
    )


async def _unexpected(conn: HTTPConnection, exc: Exception) -> Response | None:
    """Last resort: a JSON 500 naming the error type (the traceback goes to the log); a
    websocket is closed with 1011 instead."""
    if isinstance(conn, WebSocket) or is_disk_full(exc):
        return await _storage_error(conn, exc)
    method = conn.scope.get("method", "?")
    log.exception("unhandled error on %s %s", method, conn.url.path, exc_info=exc)
    detail = f"internal error: {type(exc).__name__}: {exc}"
    return JSONResponse({"detail": detail}, status_code=500)


def install_storage_errors(app: FastAPI) -> None:
    """507/500 JSON handlers for OSError and SQLite errors, and a JSON last resort."""
    # Starlette calls one handler for requests and websockets alike (its type says either-or).
    storage, unexpected = (
        cast(ExceptionHandler, _storage_error),
        cast(ExceptionHandler, _unexpected),
    )
    app.add_exception_handler(OSError, storage)
    app.add_exception_handler(sqlite3.Error, storage)
    app.add_exception_handler(Exception, unexpected)
