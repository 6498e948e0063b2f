"""``bimanual study``: list, synth, export and report studies (db at ``DATA/catalog.sqlite3``)."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING

from server.data_layout import CATALOG_FILE
from sim.config_flags import ConfigFlags

if TYPE_CHECKING:
    from server.study.store import StudyStore
    from server.study.synth import SynthConfig

DEFAULT_DATA = Path("bimanual-data")
Command = Callable[[argparse.Namespace], int]


def _store(args: argparse.Namespace) -> StudyStore:
    from server.study.store import StudyStore

    return StudyStore(Path(args.data) / CATALOG_FILE)


def _run(fn: Command) -> Command:
    """Wrap a command: study errors print one line to stderr and exit with code 2."""

    def wrapped(args: argparse.Namespace) -> int:
        from server.study.errors import StudyError

        try:
            return fn(args)
        except StudyError as exc:
            print(f"bimanual study: error: {exc}", file=sys.stderr)
            return 2

    return wrapped


@_run
def _cmd_list(args: argparse.Namespace) -> int:
    for s in _store(args).list_studies():
        print(f"{s['id']}\t{s['name']}\t{s['n_participants']} participants")
    return 0


@_run
def _cmd_synth(args: argparse.Namespace) -> int:
    from server.study.errors import StudyInputError
    from server.study.synth import create_synthetic_study

    flags = _synth_flags()
    try:
        cfg = flags.build(args)
    except StudyInputError as exc:
        raise StudyInputError(flags.explain(str(exc))) from None
    name = args.name or f"synthetic-seed{args.seed}"
    sid = create_synthetic_study(_store(args), name, cfg)
    print(f"created synthetic study {sid} {name!r} with {args.participants} participants")
    return 0


@_run
def _cmd_export(args: argparse.Namespace) -> int:
    from server.study.export import export_study

    store = _store(args)
    paths = export_study(store, store.resolve(args.study), Path(args.out))
    for p in paths:
        print(p)
    return 0


@_run
def _cmd_report(args: argparse.Namespace) -> int:
    from server.study.report import write_report

    store = _store(args)
    paths = write_report(store, store.resolve(args.study), Path(args.out))
    for p in paths:
        print(p)
    return 0


@cache
def _synth_flags() -> ConfigFlags[SynthConfig]:
    """``bimanual study synth``'s flags of `SynthConfig`."""
    from server.study.synth import SynthConfig

    fields = ("participants", "seed", "trials_per_condition")
    return ConfigFlags(SynthConfig, fields, rename={"trials_per_condition": "--trials"})


def _data_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--data",
        default=str(DEFAULT_DATA),
        help=f"data folder holding {CATALOG_FILE} (default: ./{DEFAULT_DATA})",
    )


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    """Add this package's sub-commands to the ``bimanual`` parser."""
    study = sub.add_parser("study", help="user studies: synthetic study, export, report")
    cmds = study.add_subparsers(dest="study_command", required=True, metavar="STUDY_COMMAND")

    p = cmds.add_parser("list", help="list the studies in the data folder")
    _data_arg(p)
    p.set_defaults(func=_cmd_list)

    p = cmds.add_parser("synth", help="create a synthetic study with scripted participants")
    _synth_flags().add_to(p)
    p.add_argument("--name", default=None, help="study name (default: synthetic-seed<SEED>)")
    _data_arg(p)
    p.set_defaults(func=_cmd_synth)

    for name, fn, what in (
        ("export", _cmd_export, "CSV and JSON of TLX and demo statistics"),
        ("report", _cmd_report, "PNG figures and summary table"),
    ):
        p = cmds.add_parser(name, help=f"write {what}")
        p.add_argument("study", metavar="STUDY", help="study id or name")
        p.add_argument("--out", required=True, help="output folder")
        _data_arg(p)
        p.set_defaults(func=fn)
