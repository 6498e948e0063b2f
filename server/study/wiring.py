"""How the study routes reach their host app: ``StudyWiring`` on ``app.state``.

``install_study(app, StudyWiring(store=...))`` gives the routes their ``StudyStore`` (the
``get_study_store`` dependency, overridable in tests) and the optional demo lookups;
``catalog_stats_loader`` builds the ``demo_id -> DemoStats`` loader from a demo-file lookup.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

from fastapi import Depends, FastAPI, HTTPException, Request

from server.study.demo_stats import DemoStats, demo_stats, load_bracket_path
from server.study.store import StudyStore

DemoStatsLoader = Callable[[int], DemoStats]
"""``demo_id -> DemoStats`` of a catalogue demo."""


WIRING_ATTR = "study"
"""The ``app.state`` attribute holding the ``StudyWiring`` (read only through ``study_wiring``)."""


@dataclass
class StudyWiring:
    """What the study routes need from the app that hosts them."""

    store: StudyStore
    """The study tables (the catalogue's SQLite file in the app)."""
    demo_stats: DemoStatsLoader | None = None
    """``demo_id -> DemoStats`` of a linked demo; None: demos are linked without statistics."""
    demo_mode: Callable[[int], str | None] | None = None
    """The input mode a catalogue demo was recorded in (None: no such demo); None: any id may
    be linked, unchecked."""


def install_study(app: FastAPI, wiring: StudyWiring) -> None:
    """Give ``app``'s study routes their store and demo lookups."""
    setattr(app.state, WIRING_ATTR, wiring)


def study_wiring(app: FastAPI) -> StudyWiring | None:
    """The app's ``StudyWiring``; None before ``install_study``."""
    wiring = getattr(app.state, WIRING_ATTR, None)
    return wiring if isinstance(wiring, StudyWiring) else None


def get_study_store(request: Request) -> StudyStore:
    """The app's ``StudyStore``; override in tests if you like."""
    wiring = study_wiring(request.app)
    if wiring is None:
        raise HTTPException(
            500, "study store not configured: install_study(app, StudyWiring(store=...))"
        )
    return wiring.store


def get_demo_stats_loader(request: Request) -> DemoStatsLoader | None:
    """Optional ``demo_id -> DemoStats`` callable (``StudyWiring.demo_stats``)."""
    wiring = study_wiring(request.app)
    return None if wiring is None else wiring.demo_stats


def catalog_stats_loader(demo_path: Callable[[int], Path]) -> DemoStatsLoader:
    """A stats loader reading the demo file that ``demo_path(demo_id)`` names (robomimic HDF5)."""

    def load(demo_id: int) -> DemoStats:
        pos, t = load_bracket_path(demo_path(demo_id))
        return demo_stats(pos, t)

    return load


Store = Annotated[StudyStore, Depends(get_study_store)]
