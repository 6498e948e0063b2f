"""NASA-TLX scoring and validation against hand-computed cases."""

from __future__ import annotations

import itertools

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from server.study import tlx
from server.study.tlx import Comparison, TlxValidationError

RATINGS = {
    "mental": 70,
    "physical": 20,
    "temporal": 50,
    "performance": 30,
    "effort": 60,
    "frustration": 40,
}
# physical is never chosen; weights sum to 15
WEIGHTS = {
    "mental": 5,
    "physical": 0,
    "temporal": 3,
    "performance": 2,
    "effort": 4,
    "frustration": 1,
}


def test_weighted_and_raw_by_hand() -> None:
    sc = tlx.score(RATINGS, WEIGHTS)
    # (5*70 + 0*20 + 3*50 + 2*30 + 4*60 + 1*40) / 15 = 840 / 15
    assert sc.weighted == pytest.approx(56.0)
    # (70 + 20 + 50 + 30 + 60 + 40) / 6 = 270 / 6
    assert sc.raw == pytest.approx(45.0)
    assert sc.adjusted["mental"] == pytest.approx(70.0)  # 5 * 70 / 5
    assert sc.adjusted["physical"] == 0.0  # never chosen: contributes nothing
    assert sc.adjusted["effort"] == pytest.approx(48.0)  # 4 * 60 / 5
    assert sum(sc.adjusted.values()) / 3 == pytest.approx(sc.weighted)


def test_performance_scale_poor_to_good_is_flipped() -> None:
    sc = tlx.score(RATINGS, WEIGHTS, performance_scale="poor_to_good")
    assert sc.ratings["performance"] == 30  # stored as marked
    assert sc.workload["performance"] == 70.0
    assert sc.weighted == pytest.approx((350 + 0 + 150 + 2 * 70 + 240 + 40) / 15)
    assert sc.raw == pytest.approx((70 + 20 + 50 + 70 + 60 + 40) / 6)


@pytest.mark.parametrize("value", [0, 100])
def test_all_ratings_at_an_endpoint(value: int) -> None:
    sc = tlx.score(dict.fromkeys(tlx.SUBSCALES, value), WEIGHTS)
    assert sc.weighted == value
    assert sc.raw == value


def test_tally_counts_wins() -> None:
    # mental beats everything, physical loses everything, others decided alphabetically
    winners = []
    for a, b in itertools.combinations(tlx.SUBSCALES, 2):
        if "mental" in (a, b):
            winners.append("mental")
        elif "physical" in (a, b):
            winners.append(a if b == "physical" else b)
        else:
            winners.append(min(a, b))
    w = tlx.tally(winners)
    assert w == {
        "mental": 5,
        "physical": 0,
        "temporal": 1,  # beats physical only
        "performance": 2,  # physical, temporal
        "effort": 4,  # physical, temporal, performance, frustration
        "frustration": 3,  # physical, temporal, performance
    }
    assert sum(w.values()) == 15


def test_tally_needs_fifteen_winners() -> None:
    with pytest.raises(TlxValidationError, match=r"^expected 15 winners to tally, got 3$"):
        tlx.tally(["mental"] * 3)


def test_presented_pairs_are_all_fifteen_seeded_and_sided() -> None:
    pairs = tlx.presented_pairs(3)
    assert len(pairs) == 15
    assert {frozenset(p) for p in pairs} == {
        frozenset(p) for p in itertools.combinations(tlx.SUBSCALES, 2)
    }
    assert tlx.presented_pairs(3) == pairs
    assert tlx.presented_pairs(4) != pairs
    canonical = set(itertools.combinations(tlx.SUBSCALES, 2))
    flipped = [p for p in pairs if p not in canonical]
    assert 0 < len(flipped) < 15


def test_endpoints() -> None:
    assert tlx.endpoints("mental", "good_to_poor") == ("Low", "High")
    assert tlx.endpoints("performance", "good_to_poor") == ("Good", "Poor")
    assert tlx.endpoints("performance", "poor_to_good") == ("Poor", "Good")


def test_ratings_validation_messages() -> None:
    with pytest.raises(TlxValidationError) as exc:
        tlx.validate_ratings({"mental": 50, "physical": 10})
    assert str(exc.value) == "missing ratings for: temporal, performance, effort, frustration"

    bad = dict(RATINGS, mental=105, effort=42, frustration=-5)
    with pytest.raises(TlxValidationError) as exc:
        tlx.validate_ratings(bad)
    assert str(exc.value) == (
        "rating for mental must be between 0 and 100, got 105; "
        "rating for effort must be a multiple of 5 (21 marks from 0 to 100), got 42; "
        "rating for frustration must be between 0 and 100, got -5"
    )

    with pytest.raises(TlxValidationError) as exc:
        tlx.validate_ratings(dict(RATINGS, fun=5))
    assert str(exc.value) == (
        "unknown subscale 'fun' (expected one of mental, physical, temporal, performance, "
        "effort, frustration)"
    )
    assert tlx.validate_ratings(dict(RATINGS, mental=55.0))["mental"] == 55


def _answers(pairs: tuple[tuple[str, str], ...]) -> list[Comparison]:
    return [Comparison(left=a, right=b, winner=a) for a, b in pairs]


def test_comparison_validation_messages() -> None:
    pairs = tlx.presented_pairs(0)
    ok = _answers(pairs)
    assert tlx.validate_comparisons(ok, pairs) == ok

    a, b = pairs[0]
    swapped = [Comparison(left=b, right=a, winner=a), *ok[1:]]
    with pytest.raises(TlxValidationError) as exc:
        tlx.validate_comparisons(swapped, pairs)
    assert str(exc.value) == (
        f"comparison 1: pair ({b}, {a}) was not presented (pairs must match the form's "
        f"(left, right) pairs); unanswered pairs: ({a}, {b})"
    )

    c, d = pairs[1]
    duplicated = [*ok[:14], ok[1]]
    with pytest.raises(TlxValidationError) as exc:
        tlx.validate_comparisons(duplicated, pairs)
    e, f = pairs[14]
    assert str(exc.value) == (
        f"comparison 15: pair ({c}, {d}) appears more than once; unanswered pairs: ({e}, {f})"
    )

    outsider = next(s for s in tlx.SUBSCALES if s not in (a, b))
    wrong_winner = [Comparison(left=a, right=b, winner=outsider), *ok[1:]]
    with pytest.raises(TlxValidationError) as exc:
        tlx.validate_comparisons(wrong_winner, pairs)
    assert str(exc.value) == f"comparison 1: winner '{outsider}' is not in its pair ({a}, {b})"

    with pytest.raises(TlxValidationError) as exc:
        tlx.validate_comparisons(ok[:13], pairs)
    (g, h), (i, j) = pairs[13], pairs[14]
    assert str(exc.value) == (
        f"expected 15 pairwise comparisons, got 13; unanswered pairs: ({g}, {h}), ({i}, {j})"
    )


def test_score_rejects_inconsistent_weights() -> None:
    with pytest.raises(TlxValidationError, match=r"^weights must be six tallies 0–5 summing"):
        tlx.score(RATINGS, dict(WEIGHTS, mental=4))


@settings(max_examples=60, deadline=None, derandomize=True)
@given(
    marks=st.lists(st.integers(0, 20), min_size=6, max_size=6),
    picks=st.lists(st.booleans(), min_size=15, max_size=15),
    seed=st.integers(0, 2**31 - 1),
)
def test_scores_stay_within_the_ratings(marks: list[int], picks: list[bool], seed: int) -> None:
    pairs = tlx.presented_pairs(seed)
    answers = [
        Comparison(left=a, right=b, winner=b if p else a)
        for (a, b), p in zip(pairs, picks, strict=True)
    ]
    tlx.validate_comparisons(answers, pairs)
    weights = tlx.tally([c.winner for c in answers])
    assert sum(weights.values()) == 15 and max(weights.values()) <= 5
    ratings = {s: 5 * m for s, m in zip(tlx.SUBSCALES, marks, strict=True)}
    sc = tlx.score(ratings, weights)
    assert min(ratings.values()) - 1e-9 <= sc.weighted <= max(ratings.values()) + 1e-9
    assert min(ratings.values()) <= sc.raw <= max(ratings.values())
    assert all(0.0 <= v <= 100.0 for v in sc.adjusted.values())
    assert sum(sc.adjusted.values()) / 3 == pytest.approx(sc.weighted)
