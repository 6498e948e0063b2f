"""NASA Task Load Index: subscales, the pairwise-comparison form, validation and scoring.

The procedure follows Hart & Staveland (1988): six subscales rated on a 0–100 line with 21 marks
(steps of 5), plus 15 pairwise comparisons ("which contributed more to the workload?") whose tallies
give each subscale a weight 0–5 (weights sum to 15). The weighted workload is Σ wᵢ·rᵢ / 15 and the
Raw TLX is the plain mean of the six ratings. Ratings are stored as the participant marked them;
``performance_scale`` records the Performance endpoints; scoring converts to workload direction.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

Subscale = Literal["mental", "physical", "temporal", "performance", "effort", "frustration"]
PerformanceScale = Literal["good_to_poor", "poor_to_good"]

SUBSCALES: tuple[Subscale, ...] = (
    "mental",
    "physical",
    "temporal",
    "performance",
    "effort",
    "frustration",
)
N_PAIRS = 15
RATING_MIN, RATING_MAX, RATING_STEP = 0, 100, 5

TITLES: dict[Subscale, str] = {
    "mental": "Mental Demand",
    "physical": "Physical Demand",
    "temporal": "Temporal Demand",
    "performance": "Performance",
    "effort": "Effort",
    "frustration": "Frustration",
}

# Definitions in our own words, following the meaning given by Hart & Staveland (1988).
DEFINITIONS: dict[Subscale, str] = {
    "mental": (
        "How much thinking, deciding, remembering, looking and searching the task asked of you. "
        "Was it simple and undemanding, or complex and demanding?"
    ),
    "physical": (
        "How much bodily activity the task required, such as pushing, pulling, turning or "
        "holding. Was it easy and restful, or strenuous and tiring?"
    ),
    "temporal": (
        "How much time pressure you felt from the pace at which the task, or parts of it, had to "
        "be done. Was the pace slow and leisurely, or rapid and frantic?"
    ),
    "performance": (
        "How well you think you reached the goal of the task, and how satisfied you are with "
        "what you achieved."
    ),
    "effort": (
        "How hard you had to work, mentally and physically together, to reach the level of "
        "performance you achieved."
    ),
    "frustration": (
        "How irritated, stressed, annoyed or discouraged, as opposed to secure, content and "
        "relaxed, you felt while doing the task."
    ),
}


class TlxValidationError(ValueError):
    """A TLX submission is incomplete or inconsistent; the message lists every problem."""


def endpoints(subscale: Subscale, performance_scale: PerformanceScale) -> tuple[str, str]:
    """Return the (left, right) labels of a subscale's rating line (left is rating 0)."""
    if subscale != "performance":
        return ("Low", "High")
    return ("Good", "Poor") if performance_scale == "good_to_poor" else ("Poor", "Good")


def presented_pairs(seed: int) -> tuple[tuple[Subscale, Subscale], ...]:
    """The 15 pairs of the six subscales in a seeded random order, each side randomised.

    Returns a tuple of (left, right) pairs; the same seed always gives the same presentation.
    """
    rng = np.random.default_rng(seed)
    pairs = list(itertools.combinations(SUBSCALES, 2))
    out: list[tuple[Subscale, Subscale]] = []
    for k in rng.permutation(len(pairs)):
        a, b = pairs[int(k)]
        out.append((b, a) if rng.random() < 0.5 else (a, b))
    return tuple(out)


@dataclass(frozen=True, kw_only=True)
class Comparison:
    """One answered pairwise comparison."""

    left: Subscale
    """Subscale shown on the left."""
    right: Subscale
    """Subscale shown on the right."""
    winner: Subscale
    """The subscale the participant judged the more important source of workload."""
    answered_at: float | None = None
    """Client time of the answer [s since the Unix epoch], if the form reported it."""


def _fmt_pair(a: str, b: str) -> str:
    return f"({a}, {b})"


def validate_ratings(
    ratings: Mapping[str, float | None] | Mapping[Subscale, float | None],
) -> dict[Subscale, int]:
    """Check six ratings (0–100, multiples of 5) and return them as integers.

    Raises ``TlxValidationError`` listing unknown, missing, out-of-range and off-mark ratings.
    """
    problems: list[str] = []
    for key in ratings:
        if key not in SUBSCALES:
            problems.append(f"unknown subscale {key!r} (expected one of {', '.join(SUBSCALES)})")
    missing = [s for s in SUBSCALES if ratings.get(s) is None]
    if missing:
        problems.append(f"missing ratings for: {', '.join(missing)}")
    out: dict[Subscale, int] = {}
    for s in SUBSCALES:
        value = ratings.get(s)
        if value is None:
            continue
        try:
            v = float(value)
        except (OverflowError, TypeError, ValueError):
            v = float("nan")
        if not np.isfinite(v) or v < RATING_MIN or v > RATING_MAX:
            problems.append(f"rating for {s} must be between 0 and 100, got {value}")
        elif v % RATING_STEP != 0:
            problems.append(
                f"rating for {s} must be a multiple of 5 (21 marks from 0 to 100), got {value}"
            )
        else:
            out[s] = int(v)
    if problems:
        raise TlxValidationError("; ".join(problems))
    return out


def validate_comparisons(
    comparisons: Sequence[Comparison], presented: Sequence[tuple[str, str]]
) -> list[Comparison]:
    """Check answers against the presented pairs: each presented pair answered once, winner in pair.

    ``presented``: the (left, right) pairs the form showed. Raises ``TlxValidationError``.
    """
    problems: list[str] = []
    shown = {(a, b) for a, b in presented}
    seen: set[frozenset[str]] = set()
    for i, c in enumerate(comparisons, start=1):
        names = [n for n in (c.left, c.right, c.winner) if n not in SUBSCALES]
        if names:
            problems.append(
                f"comparison {i}: unknown subscale {names[0]!r} "
                f"(expected one of {', '.join(SUBSCALES)})"
            )
            continue
        key = frozenset((c.left, c.right))
        if (c.left, c.right) not in shown:
            problems.append(
                f"comparison {i}: pair {_fmt_pair(c.left, c.right)} was not presented "
                "(pairs must match the form's (left, right) pairs)"
            )
            continue
        if key in seen:
            problems.append(
                f"comparison {i}: pair {_fmt_pair(c.left, c.right)} appears more than once"
            )
            continue
        seen.add(key)
        if c.winner not in key:
            problems.append(
                f"comparison {i}: winner {c.winner!r} is not in its pair "
                f"{_fmt_pair(c.left, c.right)}"
            )
    if len(comparisons) != len(presented):
        problems.append(f"expected {len(presented)} pairwise comparisons, got {len(comparisons)}")
    missing = [(a, b) for a, b in presented if frozenset((a, b)) not in seen]
    if missing:
        problems.append("unanswered pairs: " + ", ".join(_fmt_pair(a, b) for a, b in missing))
    if problems:
        raise TlxValidationError("; ".join(problems))
    return list(comparisons)


def tally(winners: Sequence[str]) -> dict[str, int]:
    """Weights from the 15 winners: how often each subscale was chosen (0–5, summing to 15)."""
    if len(winners) != N_PAIRS:
        raise TlxValidationError(f"expected {N_PAIRS} winners to tally, got {len(winners)}")
    counts: dict[str, int] = dict.fromkeys(SUBSCALES, 0)
    for w in winners:
        if w not in counts:
            raise TlxValidationError(
                f"unknown subscale {w!r} (expected one of {', '.join(SUBSCALES)})"
            )
        counts[w] += 1
    if max(counts.values()) > len(SUBSCALES) - 1:
        raise TlxValidationError(
            f"a subscale can win at most 5 comparisons, got {max(counts.values())}"
        )
    return counts


@dataclass(frozen=True, kw_only=True)
class TlxScore:
    """Scores of one TLX administration. All values in workload direction (high = more load)."""

    ratings: dict[Subscale, int]
    """Ratings as marked on the form, 0–100."""
    workload: dict[Subscale, float]
    """Ratings converted to workload direction (Performance flipped for ``poor_to_good``)."""
    weights: dict[Subscale, int]
    """Tallies of the pairwise comparisons, 0–5, sum 15."""
    adjusted: dict[Subscale, float]
    """Per-subscale weighted score wᵢ·rᵢ / 5, normalised to [0, 100]."""
    weighted: float
    """Weighted workload Σ wᵢ·rᵢ / 15, in [0, 100]."""
    raw: float
    """Raw TLX: mean of the six workload-direction ratings, in [0, 100]."""


def score(
    ratings: Mapping[str, float | None] | Mapping[Subscale, float | None],
    weights: Mapping[str, int],
    *,
    performance_scale: PerformanceScale = "good_to_poor",
) -> TlxScore:
    """Weighted and raw workload of one administration (inputs are validated first)."""
    r = validate_ratings(ratings)
    w = {s: int(weights.get(s, -1)) for s in SUBSCALES}
    if any(v < 0 or v > 5 for v in w.values()) or sum(w.values()) != N_PAIRS:
        raise TlxValidationError(
            f"weights must be six tallies 0–5 summing to 15, got {dict(weights)}"
        )
    load = {s: float(r[s]) for s in SUBSCALES}
    if performance_scale == "poor_to_good":
        load["performance"] = 100.0 - load["performance"]
    return TlxScore(
        ratings=r,
        workload=load,
        weights=w,
        adjusted={s: w[s] * load[s] / 5.0 for s in SUBSCALES},
        weighted=sum(w[s] * load[s] for s in SUBSCALES) / N_PAIRS,
        raw=sum(load.values()) / len(SUBSCALES),
    )
