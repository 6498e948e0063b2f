"""The server's error root and the few bases ``create_app`` maps to HTTP status codes.

Every named server error subclasses :class:`ServerError`; those a request can cause subclass one
of the bases below (keeping their builtin base, e.g. ``LookupError``, for ``except`` clauses):

- :class:`InvalidInputError` → 422 (a command or setting out of range),
- :class:`ForbiddenError` → 403 (not the driver),
- :class:`NotFoundError` → 404 (no such catalogue row or job),
- :class:`ConflictError` → 409 (not possible in the current state, or unusable stored data).
"""

from __future__ import annotations


class ServerError(Exception):
    """Root of the server's named errors."""


class InvalidInputError(ServerError, ValueError):
    """A request's value is out of range or malformed (HTTP 422)."""


class ForbiddenError(ServerError, PermissionError):
    """The client may not do this now (HTTP 403)."""


class NotFoundError(ServerError, LookupError):
    """No catalogue row, job or file of that id (HTTP 404)."""


class ConflictError(ServerError, RuntimeError):
    """Not possible in the session's current state, or stored data cannot be used (HTTP 409)."""


class SettingsError(ServerError, ValueError):
    """A server setting is out of range; the message names the setting, the expected and the got."""


HTTP_STATUS: dict[type[ServerError], int] = {
    InvalidInputError: 422,
    ForbiddenError: 403,
    NotFoundError: 404,
    ConflictError: 409,
}
"""Status code of each base; ``create_app`` installs one handler per entry."""
