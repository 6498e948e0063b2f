"""A push armed for the pegs (``server.armed_push``): the page's "when over the pegs" starts the
push eval's ``--push-trigger over_pegs`` does, at the same point of the task, in any mode.

The session tests never start the sim thread: they step the world through ``advance``, with the
bracket's reference set directly (``scripted`` mode) to hover above the pegs, then descend.
"""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest
from fastapi.testclient import TestClient

from server.frames import InvalidCommandError
from server.session import Session
from server.settings import SessionConfig
from sim.disturbance import over_pegs
from sim.scene import SceneConfig
from sim.world import World
from tests.server.conftest import wait_for
from tests.sim.test_push_trigger import _pose_over_pegs


@pytest.fixture(scope="module")
def session() -> Iterator[Session]:
    s = Session(SessionConfig(scene=SceneConfig(scene="single")))
    yield s
    s.stop()


def _frame(s: Session):
    with s.lock:
        return s.publish_locked()


def _hover(s: Session, above_tips_m: float) -> None:
    """Reference of the bracket centred over the pegs, plate bottom ``above_tips_m`` over them."""
    _, pose = _pose_over_pegs(s.config.scene.scene, above_tips_m=above_tips_m)

    def command(w: World) -> None:
        w.set_mode("scripted")
        w.set_bracket_reference(pose)

    s.enqueue(command)


def test_armed_push_waits_for_the_pegs_then_starts_for_its_duration(session: Session) -> None:
    s = session
    s.reset(seed=2)
    seen: list[tuple[float, bool]] = []  # (sim time, over the pegs) at every chunk's start

    def log(w: World, _ticks: int) -> None:
        seen.append((w.time, over_pegs(w.scene.layout, w.bracket_pose())))

    s.hooks.before_chunk.append(log)
    try:
        _hover(s, 0.03)  # where operators hover to align: not "over the pegs" yet
        s.push("bracket", force_n=3.0, duration_s=0.8, trigger="over_pegs")
        s.advance(750)  # 1.5 s
        f = _frame(s)
        assert f.push_armed and f.to_json()["push_armed"] is True
        assert not f.pushing and s.teleop.armed.started_t is None
        assert not any(over for _, over in seen)
        _hover(s, 0.002)  # the descent: the bracket arrives just above the tips
        for _ in range(20):
            s.advance(100)
            if not s.teleop.armed.armed:
                break
        started = s.teleop.armed.started_t
        assert started is not None and not _frame(s).push_armed
    finally:
        s.hooks.before_chunk.remove(log)
    assert dict(seen)[started]  # over the pegs when it started
    assert not any(over for t, over in seen if t < started - 1e-9)  # and at no check before
    push = s.world.forces.pushes[-1]
    assert push.t_start == pytest.approx(started)
    assert push.t_end - push.t_start == pytest.approx(0.8)
    assert np.linalg.norm(push.force_w) == pytest.approx(3.0) and push.force_w[2] == 0.0
    assert _frame(s).pushing
    s.advance(450)  # 0.9 s: over
    assert not _frame(s).pushing


def test_reset_and_cancel_disarm_and_a_second_arm_replaces_the_first(session: Session) -> None:
    s = session
    s.reset(seed=2)
    s.push("ur5_gripper", force_n=1.0, duration_s=0.5, trigger="over_pegs")
    s.advance(1)
    assert _frame(s).push_armed
    s.reset(seed=2)
    assert not _frame(s).push_armed
    n_pushes = len(s.world.forces.pushes)
    s.push("ur5_gripper", force_n=1.0, duration_s=0.5, trigger="over_pegs")
    s.push("bracket", force_n=2.0, duration_s=0.5, trigger="over_pegs")
    s.advance(1)
    assert s.cancel_armed_push() is True and s.cancel_armed_push() is False
    _hover(s, 0.002)
    s.advance(1000)
    assert not _frame(s).push_armed and len(s.world.forces.pushes) == n_pushes  # never started


def test_unknown_trigger_is_named_and_nothing_is_queued(session: Session) -> None:
    with pytest.raises(
        InvalidCommandError, match=r"trigger must be one of \['time', 'over_pegs'\], got 'later'"
    ):
        session.push("bracket", trigger="later")  # type: ignore[arg-type]
    assert not session._pending


def test_api_arms_reports_and_cancels(client: TestClient) -> None:
    body = {"target": "bracket", "force_n": 2.0, "duration_s": 1.0, "trigger": "over_pegs"}
    assert client.post("/api/disturbance/push", json=body).json() == {"ok": True}
    wait_for(lambda: client.get("/api/disturbance").json()["push_armed"], what="armed")
    assert client.delete("/api/disturbance/push").json() == {"was_armed": True}
    assert client.get("/api/disturbance").json()["push_armed"] is False
    assert client.delete("/api/disturbance/push").json() == {"was_armed": False}
    r = client.post("/api/disturbance/push", json={**body, "trigger": "later"})
    assert r.status_code == 422 and "trigger" in r.json()["detail"][0]["loc"]
