"""Which address the server may bind: loopback freely, anything else only with a valid token.

``ServerSettings`` calls :func:`check_bind` when it is built, so an unsafe setting fails before
anything starts; ``server.security`` enforces the same policy on every request.
"""

from __future__ import annotations

import functools
import ipaddress
import re

from server.errors import SettingsError

TOKEN_ENV = "BIMANUAL_TOKEN"
"""Environment variable ``bimanual serve`` reads the token from (``--token`` wins)."""
TOKEN_PATTERN = re.compile(r"[A-Za-z0-9._~-]{16,256}")
"""URL- and cookie-safe characters, at least 16 of them (``secrets.token_urlsafe(24)`` fits)."""


class InsecureBindError(SettingsError):
    """A non-loopback address was to be bound without an access token."""


class InvalidTokenError(SettingsError):
    """The configured access token is too short or holds characters unsafe in a cookie/URL."""


@functools.lru_cache(maxsize=256)  # asked per request with the Host header's few values
def is_loopback(host: str) -> bool:
    """True for ``localhost``, 127.0.0.0/8 and ``::1`` (brackets allowed)."""
    name = host.strip().strip("[]").lower()
    if name in ("localhost", "localhost."):
        return True
    try:
        return ipaddress.ip_address(name).is_loopback
    except ValueError:
        return False


def check_token(token: str | None) -> None:
    """Raise ``InvalidTokenError`` unless ``token`` is None or matches ``TOKEN_PATTERN``."""
    if token is None:
        return
    if not TOKEN_PATTERN.fullmatch(token):
        raise InvalidTokenError(
            "token must be 16..256 characters from A-Z a-z 0-9 . _ ~ -, got "
            f"{len(token)} characters; generate one with "
            "python -c 'import secrets; print(secrets.token_urlsafe(24))'"
        )


def check_bind(host: str, token: str | None) -> None:
    """Refuse a non-loopback ``host`` without a token (and any malformed token)."""
    check_token(token)
    if token is None and not is_loopback(host):
        raise InsecureBindError(
            f"host {host!r} is not a loopback address: binding it exposes the robot, the demos "
            f"and the study data to the network; set an access token with --token or "
            f"{TOKEN_ENV}, or bind 127.0.0.1"
        )
