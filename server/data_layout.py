"""Names inside the data folder, spelled once (light: CLIs import it for their help text)."""

from __future__ import annotations

CATALOG_FILE = "catalog.sqlite3"
"""The catalogue's SQLite file (``server.catalog``); the user-study tables live in it too."""
