"""The access token never reaches a log: ``?token=...`` in a logged path is masked.

uvicorn logs every request line (``uvicorn.access``) and websocket handshake (``uvicorn.error``)
with its query string; a browser opened on ``/?token=...`` (``server.security``) would leave the
token in any log file. ``redact_token_logs`` adds a filter to both loggers that replaces the
value of every ``token`` query parameter in a record's arguments by ``REDACTED``.
"""

from __future__ import annotations

import logging
import re

from server.security import COOKIE_NAME

REDACTED = "***"
"""What a logged token value becomes."""
LOGGERS = ("uvicorn.access", "uvicorn.error")
"""uvicorn's request-line and websocket-handshake loggers."""
_QUERY_TOKEN = re.compile(rf"([?&;]{COOKIE_NAME}=)[^&;#\s\"]*", re.IGNORECASE)


def redact(text: str) -> str:
    """``text`` with every ``token`` query value masked."""
    return _QUERY_TOKEN.sub(rf"\g<1>{REDACTED}", text)


class TokenRedactionFilter(logging.Filter):
    """Masks query tokens in a record's message and string arguments (never drops a record)."""

    def filter(self, record: logging.LogRecord) -> bool:
        if isinstance(record.msg, str):
            record.msg = redact(record.msg)
        if isinstance(record.args, tuple):
            record.args = tuple(redact(a) if isinstance(a, str) else a for a in record.args)
        return True


def redact_token_logs() -> None:
    """Install the filter on uvicorn's loggers (idempotent)."""
    for name in LOGGERS:
        logger = logging.getLogger(name)
        if not any(isinstance(f, TokenRedactionFilter) for f in logger.filters):
            logger.addFilter(TokenRedactionFilter())
