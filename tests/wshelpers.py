"""Waiting helpers shared by the server and reliability tests (websocket messages, conditions)."""

from __future__ import annotations

import json
import time
from collections.abc import Callable

from starlette.testclient import WebSocketTestSession


def receive_json(ws: WebSocketTestSession) -> dict:
    """The next websocket text message, parsed as JSON."""
    return json.loads(ws.receive_text())


def receive_until(
    ws: WebSocketTestSession, pred: Callable[[dict], bool], *, limit: int = 500
) -> dict:
    """First message satisfying ``pred`` within ``limit`` messages."""
    for _ in range(limit):
        msg = receive_json(ws)
        if pred(msg):
            return msg
    raise AssertionError(f"no matching message within {limit} messages")


def wait_for(pred: Callable[[], bool], timeout_s: float = 10.0, what: str = "condition") -> None:
    """Poll ``pred`` every 20 ms until it holds, or fail after ``timeout_s`` [s]."""
    deadline = time.monotonic() + timeout_s
    while not pred():
        if time.monotonic() > deadline:
            raise AssertionError(f"{what} not met within {timeout_s} s")
        time.sleep(0.02)
