"""Counterbalancing and participant plans."""

from __future__ import annotations

from collections import Counter

import pytest

from server.study.design import (
    Condition,
    StudyConfig,
    StudyDesignError,
    condition_order,
    latin_square,
    plan,
)


def test_two_conditions_alternate() -> None:
    assert [condition_order(2, k) for k in range(4)] == [[0, 1], [1, 0], [0, 1], [1, 0]]


def test_williams_square_for_four() -> None:
    assert latin_square(4) == [[0, 1, 3, 2], [1, 2, 0, 3], [2, 3, 1, 0], [3, 0, 2, 1]]


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 6])
def test_each_condition_equally_often_in_each_position(n: int) -> None:
    rows = latin_square(n)
    assert len(rows) == (2 * n if n % 2 and n > 1 else n)
    for pos in range(n):
        counts = Counter(row[pos] for row in rows)
        assert set(counts) == set(range(n))
        assert len(set(counts.values())) == 1
    # carry-over balance: every ordered neighbour pair occurs equally often
    pairs = Counter((row[i], row[i + 1]) for row in rows for i in range(n - 1))
    if n > 1:
        assert len(pairs) == n * (n - 1)
        assert len(set(pairs.values())) == 1


def test_eight_participants_are_balanced_over_positions() -> None:
    orders = [condition_order(4, k) for k in range(8)]
    for pos in range(4):
        assert Counter(o[pos] for o in orders) == {0: 2, 1: 2, 2: 2, 3: 2}


def test_plan_practice_once_per_method_and_weights_before_first_ratings() -> None:
    cfg = StudyConfig(
        conditions=(
            Condition(method="space_mouse"),
            Condition(method="kinesthetic"),
            Condition(method="space_mouse", variant="varied_start"),
        ),
        trials_per_condition=2,
        weights_mode="once",
    )
    steps = plan(cfg, [1, 2, 0])
    kinds = [(s.block, s.kind, s.trial) for s in steps]
    assert kinds == [
        (0, "practice", 0),
        (0, "trial", 1),
        (0, "trial", 2),
        (0, "weights", 0),
        (0, "tlx", 0),
        (1, "practice", 0),  # first space-mouse block
        (1, "trial", 1),
        (1, "trial", 2),
        (1, "tlx", 0),
        (2, "trial", 1),  # space-mouse again: no second practice run
        (2, "trial", 2),
        (2, "tlx", 0),
    ]
    per_condition = StudyConfig(weights_mode="per_condition", trials_per_condition=1)
    assert [s.kind for s in plan(per_condition, [0, 1])] == [
        "practice",
        "trial",
        "tlx",
        "practice",
        "trial",
        "tlx",
    ]


def test_config_errors_and_round_trip() -> None:
    with pytest.raises(StudyDesignError) as exc:
        StudyConfig(conditions=(Condition(method="kinesthetic"), Condition(method="kinesthetic")))
    assert str(exc.value) == (
        "conditions must be distinct, got duplicates: ['kinesthetic/standard']"
    )
    with pytest.raises(StudyDesignError) as exc:
        StudyConfig(trials_per_condition=0)
    assert str(exc.value) == "trials_per_condition must be 1–100, got 0"
    cfg = StudyConfig(weights_mode="per_condition", performance_scale="poor_to_good", seed=5)
    assert StudyConfig.from_json(cfg.to_json()) == cfg
