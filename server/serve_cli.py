"""``bimanual serve``: run the app (REST, websockets, /viser/ proxy, static page) with uvicorn."""

from __future__ import annotations

import argparse
from pathlib import Path

from sim.trim import TrimConfig
from sim.vocabulary import SCENE_KINDS


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add ``serve`` to the ``bimanual`` parser."""
    p = sub.add_parser(
        "serve",
        help="run the browser app (sim, teleoperation, recording, training, runs)",
        description="Serve the Bimanual app; open http://HOST:PORT/ in a browser.",
    )
    p.add_argument("--host", default="127.0.0.1", help="interface to bind (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=8000, help="TCP port (default 8000)")
    p.add_argument(
        "--data",
        type=Path,
        default=Path("./bimanual-data"),
        help="data folder: catalog.sqlite3, demos/, models/ (default ./bimanual-data)",
    )
    p.add_argument(
        "--scene",
        choices=SCENE_KINDS,
        default="bimanual",
        help="scene to start with: bimanual (UR5 + UR10) or single (UR5 alone); default bimanual",
    )
    p.add_argument(
        "--tolerance",
        type=float,
        default=None,
        metavar="MM",
        help="diametral grommet/peg clearance [mm] (default: 6 bimanual, 5 single)",
    )
    p.add_argument(
        "--max-recording",
        type=float,
        default=300.0,
        metavar="S",
        help="a demo recording stops and is saved at this length [s] (default 300)",
    )
    p.add_argument(
        "--keep-idle",
        type=float,
        default=None,
        metavar="S",
        help="idle time kept before a demo's first and after its last motion [s]; the rest of "
        f"the lead-in and tail is trimmed (default {TrimConfig().keep_s}; -1 keeps every sample)",
    )
    p.add_argument("--no-ui", action="store_true", help="do not start the viser 3D view")
    p.add_argument(
        "--spacemouse",
        choices=("auto", "off"),
        default="auto",
        help="drive with a real 3Dconnexion SpaceMouse when one is found (needs the"
        " 'spacemouse' extra, hidapi); off: only the virtual one (default auto)",
    )
    p.add_argument(
        "--token",
        default=None,
        help="access token required on every request (default: $BIMANUAL_TOKEN);"
        " needed to bind a non-loopback --host",
    )
    p.set_defaults(func=_serve)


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

    from server.bind import TOKEN_ENV

    token = getattr(args, "token", None) or os.environ.get(TOKEN_ENV, "")
    return token or None


def _serve(args: argparse.Namespace) -> int:
    import uvicorn

    from server.app import create_app
    from server.errors import SettingsError
    from server.http_options import uvicorn_options
    from server.settings import ServerSettings

    try:
        settings = ServerSettings(
            host=args.host,
            port=args.port,
            data_dir=args.data,
            scene=args.scene,
            tolerance_mm=args.tolerance,
            max_recording_s=args.max_recording,
            trim_keep_s=_trim_keep(args.keep_idle),
            ui=not args.no_ui,
            spacemouse=args.spacemouse,
            token=_token(args),
        )
    except SettingsError as exc:
        print(f"bimanual serve: {exc}")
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
