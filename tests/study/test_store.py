"""The study store: pseudonymity checks, the participant state machine and atomic submissions."""

from __future__ import annotations

import sqlite3

import pytest

from server.study import forms, tlx
from server.study.demo_stats import DemoStats
from server.study.design import Condition, StudyConfig
from server.study.errors import StudyConflictError, StudyInputError, StudyNotFoundError
from server.study.records import comparison_rows, demo_rows, tlx_rows
from server.study.store import StudyStore

GOOD = dict.fromkeys(tlx.SUBSCALES, 50)
STATS = DemoStats(
    ldlj=-8.0, pre_insertion_spread_m=0.01, duration_s=12.0, insertion_index=3, n_samples=10
)


def _answers(pairs, pick: int = 0) -> list[tlx.Comparison]:
    return [tlx.Comparison(left=a, right=b, winner=(a, b)[pick], answered_at=1.5) for a, b in pairs]


def _count(store: StudyStore, table: str) -> int:
    with store.connect() as con:
        return con.execute(f"SELECT COUNT(*) FROM {table}").fetchone()[0]


def test_only_prefixed_tables(store: StudyStore) -> None:
    with sqlite3.connect(store.db_path) as con:
        names = [r[0] for r in con.execute("SELECT name FROM sqlite_master WHERE type='table'")]
    assert names and all(n.startswith("study_") for n in names)


def test_pseudonymous_fields(store: StudyStore, two_method_config: StudyConfig) -> None:
    sid = store.create_study("s", two_method_config)
    with pytest.raises(StudyInputError) as exc:
        store.add_participant(sid, "anna@example.org")
    assert str(exc.value) == (
        "participant code must not contain an e-mail address (studies store pseudonymous data only)"
    )
    with pytest.raises(StudyInputError) as exc:
        store.create_study("u", two_method_config, description="reach me: bob.smith@uni.edu")
    assert str(exc.value) == (
        "description must not contain an e-mail address (studies store pseudonymous data only)"
    )
    with pytest.raises(StudyInputError) as exc:
        store.create_study("t", two_method_config, description="contact x@y.de")
    assert str(exc.value).startswith("description must not contain an e-mail address")
    with pytest.raises(StudyInputError) as exc:
        store.add_participant(sid, "P 01")
    assert str(exc.value) == (
        "participant code must be 1–32 letters, digits, '-' or '_' (a pseudonym such as 'P01'), "
        "got 'P 01'"
    )
    store.add_participant(sid, "P01")
    with pytest.raises(StudyConflictError) as exc:
        store.add_participant(sid, "P01")
    assert str(exc.value) == "participant 'P01' is already in this study"
    with pytest.raises(StudyNotFoundError) as exc:
        store.progress(sid, "P99")
    assert str(exc.value) == f"no participant 'P99' in study {sid}"
    assert _count(store, "study_participants") == 1


def test_orders_alternate_at_enrolment(store: StudyStore, two_method_config: StudyConfig) -> None:
    sid = store.create_study("s", two_method_config)
    orders = [store.add_participant(sid, f"P{i}")["order"] for i in range(4)]
    assert orders == [[0, 1], [1, 0], [0, 1], [1, 0]]


def test_full_flow_and_wrong_steps(store: StudyStore, two_method_config: StudyConfig) -> None:
    sid = store.create_study("s", two_method_config)
    store.add_participant(sid, "P01")  # order: space_mouse then kinesthetic
    with pytest.raises(StudyConflictError) as exc:
        store.link_demo(sid, "P01", 1)
    assert str(exc.value) == (
        "cannot link a demonstration for participant 'P01': next step is waiting for the "
        "experimenter to start block 1"
    )
    store.start_next_block(sid, "P01")
    with pytest.raises(StudyConflictError) as exc:
        store.link_demo(sid, "P01", 1)
    assert str(exc.value) == (
        "cannot link a demonstration for participant 'P01': next step is practice run "
        "(Space-Mouse, standard start), block 1"
    )
    with pytest.raises(StudyConflictError) as exc:
        store.start_next_block(sid, "P01")
    assert str(exc.value) == (
        "cannot start a block for participant 'P01': next step is practice run "
        "(Space-Mouse, standard start), block 1"
    )
    store.complete_practice(sid, "P01")
    with pytest.raises(StudyInputError) as exc:
        store.link_demo(sid, "P01", "7")  # type: ignore[arg-type]
    assert str(exc.value) == "demo_id must be a non-negative integer, got '7'"
    assert store.link_demo(sid, "P01", 7, stats=STATS) == {"demo_id": 7, "trial": 1, "condition": 0}
    with pytest.raises(StudyConflictError) as exc:
        store.link_demo(sid, "P01", 7)
    assert str(exc.value) == "demo 7 is already linked in this study"
    store.link_demo(sid, "P01", 99)
    with pytest.raises(StudyConflictError) as exc:
        store.unlink_demo(sid, "P01", 7)
    assert str(exc.value) == (
        "only the latest demo of an unrated block can be unlinked; demo 7 is trial 1 of a block "
        "with 2 trials"
    )
    store.unlink_demo(sid, "P01", 99)  # e.g. a failed recording: trial 2 is recorded again
    with pytest.raises(StudyNotFoundError) as exc:
        store.unlink_demo(sid, "P01", 99)
    assert str(exc.value) == "demo 99 is not linked to participant 'P01'"
    store.link_demo(sid, "P01", 8)
    # weights are due before the first ratings ("once" mode)
    with pytest.raises(StudyConflictError) as exc:
        forms.submit_tlx(store, sid, "P01", GOOD)
    assert str(exc.value) == (
        "cannot submit TLX ratings for participant 'P01': next step is pairwise comparisons "
        "(TLX weights)"
    )
    view = forms.participant_view(store, sid, "P01")
    assert view["step"] == "weights" and len(view["pairs"]) == 15 and view["subscales"] == []
    pairs = tuple(tuple(p) for p in view["pairs"])
    weights = forms.submit_weights(store, sid, "P01", _answers(pairs))
    assert sum(weights.values()) == 15
    with pytest.raises(tlx.TlxValidationError) as exc:
        forms.submit_tlx(store, sid, "P01", GOOD, comparisons=_answers(pairs))
    assert str(exc.value) == (
        "this study collects the pairwise comparisons once per participant; comparisons are "
        "not expected with the ratings"
    )
    view = forms.participant_view(store, sid, "P01")
    assert view["step"] == "tlx" and view["pairs"] == [] and len(view["marks"]) == 21
    sc = forms.submit_tlx(store, sid, "P01", dict(GOOD, mental=80), started_at=100.0)
    assert sc.weights == weights
    assert sc.raw == pytest.approx((80 + 5 * 50) / 6)
    # second block: kinesthetic, with its own practice run; the participant waits meanwhile
    assert forms.participant_view(store, sid, "P01")["step"] == "waiting"
    store.start_next_block(sid, "P01", new_session=True)
    assert store.progress(sid, "P01").current.kind == "practice"  # type: ignore[union-attr]
    store.complete_practice(sid, "P01")
    store.link_demo(sid, "P01", 9)
    store.link_demo(sid, "P01", 10)
    forms.submit_tlx(store, sid, "P01", GOOD)
    with pytest.raises(StudyConflictError) as exc:
        store.unlink_demo(sid, "P01", 10)
    assert str(exc.value).endswith("is trial 2 of a block with 2 trials and a submitted TLX")
    prog = store.progress(sid, "P01")
    assert prog.current is None and prog.steps_done == prog.steps_total == 9  # 5 + 4 steps
    assert forms.participant_view(store, sid, "P01")["step"] == "finished"
    rows = tlx_rows(store, sid)
    assert [(r["condition"], r["after_trial"], r["ratings"]["mental"]) for r in rows] == [
        ("space_mouse/standard", 2, 80),
        ("kinesthetic/standard", 2, 50),
    ]
    assert rows[0]["started_at"] == 100.0 and rows[0]["submitted_at"] > 0
    assert rows[0]["session_id"] != rows[1]["session_id"]  # new_session=True
    demos = demo_rows(store, sid)
    assert [(d["demo_id"], d["trial"], d["condition"]) for d in demos] == [
        (7, 1, "space_mouse/standard"),
        (8, 2, "space_mouse/standard"),
        (9, 1, "kinesthetic/standard"),
        (10, 2, "kinesthetic/standard"),
    ]
    assert demos[0]["duration_s"] == 12.0 and demos[1]["duration_s"] is None
    comps = comparison_rows(store, sid)
    assert len(comps) == 15 and comps[0]["answered_at"] == 1.5
    assert [c["position"] for c in comps] == list(range(1, 16))


def test_invalid_submission_stores_nothing(store: StudyStore) -> None:
    cfg = StudyConfig(
        conditions=(Condition(method="kinesthetic"),),
        trials_per_condition=1,
        practice_per_method=False,
        weights_mode="per_condition",
        seed=3,
    )
    sid = store.create_study("pc", cfg)
    store.add_participant(sid, "P01")
    store.start_next_block(sid, "P01")
    store.link_demo(sid, "P01", 1)
    pairs = tuple(tuple(p) for p in forms.participant_view(store, sid, "P01")["pairs"])
    bad = _answers(pairs)
    a, b = pairs[4]
    bad[4] = tlx.Comparison(
        left=a, right=b, winner=next(s for s in tlx.SUBSCALES if s not in (a, b))
    )
    with pytest.raises(tlx.TlxValidationError) as exc:
        forms.submit_tlx(store, sid, "P01", dict(GOOD, effort=33), comparisons=bad)
    assert str(exc.value).startswith(
        "rating for effort must be a multiple of 5 (21 marks from 0 to 100), got 33; comparison 5:"
    )
    with pytest.raises(tlx.TlxValidationError) as exc:
        forms.submit_tlx(store, sid, "P01", GOOD)
    assert str(exc.value) == (
        "this study collects the 15 pairwise comparisons with each condition's ratings, but "
        "none were submitted"
    )
    for table in ("study_weightsets", "study_comparisons", "study_tlx", "study_ratings"):
        assert _count(store, table) == 0, table
    sc = forms.submit_tlx(store, sid, "P01", GOOD, comparisons=_answers(pairs, pick=1))
    assert sc.weighted == 50.0
    assert [
        _count(store, t)
        for t in ("study_weightsets", "study_comparisons", "study_tlx", "study_ratings")
    ] == [1, 15, 1, 6]
    expected = dict.fromkeys(tlx.SUBSCALES, 0)
    for _, right in pairs:
        expected[right] += 1
    assert tlx_rows(store, sid)[0]["weights"] == expected
