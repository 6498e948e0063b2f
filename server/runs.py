"""A policy run inside the sim thread: a ``learning.episode.Episode`` plus its catalogue ids.

The episode decides everything about the run (policy step, release, settle, timeout, outcome
words); the session's sim thread is only its host: it calls :meth:`PolicyRun.due` to know when
the next policy step is due and ``episode.step()`` then, under the world lock.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from learning.episode import Episode


@dataclass
class PolicyRun:
    """One active run, stepped by the sim thread every ``every`` control ticks from ``tick0``."""

    run_id: int
    """Catalogue id of the run."""
    model_id: int
    """Catalogue id of the model."""
    episode: Episode
    """The episode the run executes."""
    tick0: int
    """The session clock's tick count when the run began."""
    every: int
    """Control ticks per policy step."""

    def ticks_to_step(self, ticks: int) -> int:
        """Control ticks from clock count ``ticks`` to the next policy step (0: due now)."""
        return -(ticks - self.tick0) % self.every
