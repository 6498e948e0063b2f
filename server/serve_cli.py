"""``bimanual serve``: run the app (REST, websockets, /viser/ proxy, static page) with uvicorn."""

from __future__ import annotations

import argparse
from functools import cache
from typing import TYPE_CHECKING

from server.bind import TOKEN_ENV
from sim.config_flags import ConfigFlags
from sim.trim import TrimConfig

if TYPE_CHECKING:
    from server.settings import ServerSettings


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add ``serve`` to the ``bimanual`` parser."""
    p = sub.add_parser(
        "serve",
        help="run the browser app (sim, teleoperation, recording, training, runs)",
        description="Serve the Bimanual app; open http://HOST:PORT/ in a browser.",
    )
    flags = _serve_flags()
    flags.add_to(p)
    p.add_argument(
        "--keep-idle",
        type=float,
        default=None,
        metavar="S",
        help="idle time kept before a demo's first and after its last motion [s]; the rest of "
        f"the lead-in and tail is trimmed (default {TrimConfig().keep_s}; -1 keeps every sample)",
    )
    p.set_defaults(func=_serve)


@cache
def _serve_flags() -> ConfigFlags[ServerSettings]:
    """``bimanual serve``'s flags of `ServerSettings` (``--keep-idle`` is explicit: -1 means
    None; ``--token`` falls back on ``$BIMANUAL_TOKEN``)."""
    from server.settings import ServerSettings

    return ConfigFlags(
        ServerSettings,
        ("host", "port", "data_dir", "scene", "tolerance_mm", "max_recording_s", "ui",
         "spacemouse", "token"),
        rename={"data_dir": "--data"},
        notes={"token": f"default: ${TOKEN_ENV}"},
    )  # fmt: skip


def _trim_keep(keep_idle: float | None) -> float | None:
    """``ServerSettings.trim_keep_s`` for ``--keep-idle`` [s] (absent: the settings' default;
    negative: None, keep every sample)."""
    if keep_idle is None:
        from server.settings import ServerSettings

        default: float | None = ServerSettings.trim_keep_s
        return default
    return None if keep_idle < 0 else keep_idle


def _token(args: argparse.Namespace) -> str | None:
    """``--token``, else ``$BIMANUAL_TOKEN``; empty means none."""
    import os

    token = getattr(args, "token", None) or os.environ.get(TOKEN_ENV, "")
    return token or None


def _serve(args: argparse.Namespace) -> int:
    import uvicorn

    from server.app import create_app
    from server.errors import SettingsError
    from server.http_options import uvicorn_options

    flags = _serve_flags()
    try:
        settings = flags.build(args, trim_keep_s=_trim_keep(args.keep_idle), token=_token(args))
    except SettingsError as exc:
        print(f"bimanual serve: {flags.explain(str(exc))}")
        return 2
    from server.catalog import Catalog, CatalogError

    try:  # a catalogue that cannot be opened is named here, not in a start-up traceback
        Catalog(settings.data_dir).close()
    except CatalogError as exc:
        print(f"bimanual serve: {exc}")
        return 2
    print(f"Bimanual: http://{settings.host}:{settings.port}/  (API docs at /docs)")
    uvicorn.run(create_app(settings), **uvicorn_options(settings))
    return 0
