"""Session behaviour behind the websockets: kinesthetic drag, twist dead-man, failing policies."""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import pytest
from fastapi.testclient import TestClient

from server.frames import InvalidCommandError, NotDriverError
from tests.server.conftest import wait_for


@pytest.fixture
def driving(client: TestClient):
    session = client.app.state.bm.session
    client.post("/api/reset", json={"seed": 0})
    assert session.claim_driver("tester")
    yield session
    session.release_driver("tester")
    wait_for(lambda: session.latest().driver is None)


def test_kinesthetic_drag_pulls_bracket_toward_target(driving) -> None:
    session = driving
    session.set_mode("tester", "kinesthetic")
    wait_for(lambda: session.latest().mode == "kinesthetic")
    start = session.latest().bracket.copy()
    target = start.copy()
    target[0] += 0.03
    session.set_drag_target("tester", target.tolist())
    time.sleep(0.8)
    mid = session.latest().bracket.copy()
    session.set_drag_target("tester", None)
    assert mid[0] - start[0] > 0.005  # moved >= 5 mm toward the target along +x
    assert abs(mid[0] - start[0]) > 2 * abs(mid[1] - start[1])
    wait_for(lambda: not np.any(session.world.observe().user_wrench))  # released: no wrench


def test_twist_dead_man_stops_motion(driving) -> None:
    session = driving
    session.set_mode("tester", "space_mouse")
    wait_for(lambda: session.latest().mode == "space_mouse")
    session.command_twist("tester", [0.0, 0.0, 0.02, 0.0, 0.0, 0.0])
    wait_for(lambda: session.latest().twist_cmd[2] > 0)
    # no refresh: the command decays to zero after twist_timeout_s
    wait_for(lambda: not np.any(session.latest().twist_cmd), timeout_s=2.0)
    with session.lock:
        ref0 = session.world.bracket_reference()
    time.sleep(0.3)
    with session.lock:
        ref1 = session.world.bracket_reference()
    np.testing.assert_allclose(ref1, ref0, atol=1e-9)  # the reference no longer integrates


def test_commands_validate_before_acting(driving) -> None:
    session = driving
    with pytest.raises(InvalidCommandError, match="6 numbers"):
        session.command_twist("tester", [0.0] * 5)
    with pytest.raises(NotDriverError):
        session.command_twist("someone-else", [0.0] * 6)
    with pytest.raises(InvalidCommandError, match="target must be one of"):
        session.push("ur10_gripper_typo")


@dataclass
class _Out:
    control: np.ndarray
    phase_mean: float
    phase_var: float


class ExplodingPolicy:
    """Gives a few valid outputs (holding the current references), then NaN."""

    def __init__(self, refs: np.ndarray) -> None:
        self.observed = ("ft[0]",)
        self.inputs = self.observed
        self.refs = refs
        self.calls = 0

    def reset(self, *, seed: int) -> None:
        self.calls = 0

    def act(self, y: np.ndarray, dt: float) -> _Out:
        self.calls += 1
        bad = self.calls > 5
        ctrl = np.full(self.refs.size, np.nan) if bad else self.refs.ravel()
        return _Out(ctrl, 0.01 * self.calls, 0.1)


def test_failing_policy_ends_run_not_sim(client: TestClient) -> None:
    st = client.app.state.bm
    session = st.session
    client.post("/api/reset", json={"seed": 0})
    run = st.catalog.add_run(model_id=0)
    policy = ExplodingPolicy(session.world.observe().ref)
    session.start_run(policy, run_id=run.id, model_id=0)
    wait_for(lambda: session.run_id is None, timeout_s=5)
    frame = session.latest()
    wait_for(lambda: session.latest().last_error is not None)
    assert "finite references" in session.latest().last_error
    assert st.catalog.get_run(run.id).outcome == "policy_error"
    wait_for(lambda: session.latest().mode == "idle")
    t0 = session.latest().t
    time.sleep(0.1)
    assert session.latest().t > t0 and frame is not None


def test_the_sim_host_is_small_and_imports_no_service() -> None:
    """The host (world, lock, thread, clock, queue, subscribers) has at most 15 public names,
    and the services hook into it: it imports none of them."""
    import ast
    import inspect

    import server.sim_host as host_module
    from server.sim_host import SimHost

    public = [n for n in vars(SimHost) if not n.startswith("_")]
    assert len(public) <= 15, public
    tree = ast.parse(inspect.getsource(host_module))
    imported = {
        node.module for node in ast.walk(tree) if isinstance(node, ast.ImportFrom) and node.module
    }
    services = {"server.session", "server.session_runs", "server.session_teleop",
                "server.session_recording", "server.runs", "server.inputs",
                "server.driver"}  # fmt: skip
    assert not imported & services, imported & services
