"""Websockets: ``/ws/telemetry`` (frames to every viewer) and ``/ws/control`` (the driver seat).

Frames reach the event loop through one ``call_soon_threadsafe`` per frame; each client has a
bounded queue that drops its oldest frame when full, so a stalled client never stalls the sim
thread nor other clients.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import uuid
from collections.abc import Callable
from typing import TYPE_CHECKING

from fastapi import APIRouter, WebSocket
from starlette.requests import HTTPConnection
from starlette.websockets import WebSocketDisconnect, WebSocketState

from server.frames import Frame, InvalidCommandError, NotDriverError
from server.heartbeat import HEARTBEAT, Heartbeat, watch
from server.viewer_gate import ViewerKeys

if TYPE_CHECKING:
    from server.session import Session

log = logging.getLogger(__name__)
MAX_MESSAGE_CHARS = 4096
"""Control messages longer than this are rejected unparsed."""


class Hub:
    """Per-client bounded queues fed from the sim thread (frames) and from driver changes."""

    def __init__(
        self,
        session: Session,
        loop: asyncio.AbstractEventLoop,
        *,
        queue_size: int,
        heartbeat_s: float = 3.0,
    ):
        self.session = session
        self.loop = loop
        self.queue_size = queue_size
        self.heartbeat_s = heartbeat_s
        """Silence after which a heartbeating driver loses the seat [s] (``server.heartbeat``)."""
        self.dropped = 0  # frames dropped for slow viewers, all clients together
        self._viewers: dict[asyncio.Queue[str], int] = {}  # queue → seq of its newest frame
        self._controls: dict[str, asyncio.Queue[str]] = {}
        self.viewer_keys = ViewerKeys()
        """View keys binding each control client's 3D view to it (``server.viewer_gate``)."""
        self._unsubscribe = session.subscribe(self._on_frame)
        session.on_driver_change.append(self._on_driver)

    def close(self) -> None:
        """Detach from the session."""
        self._unsubscribe()
        with contextlib.suppress(ValueError):
            self.session.on_driver_change.remove(self._on_driver)

    # sim thread → loop
    def _on_frame(self, frame: Frame) -> None:
        if self._viewers:
            with contextlib.suppress(RuntimeError):  # loop closed during shutdown
                self.loop.call_soon_threadsafe(self._deliver, frame)

    def _deliver(self, frame: Frame) -> None:
        """Queue ``frame`` for every viewer that has not had it or a newer one: a viewer that
        joined with the latest frame never gets an older one still in flight (seq increases)."""
        text: str | None = None
        for q, last in self._viewers.items():
            if frame.seq > last:
                text = text or frame_message(frame)
                self.put(q, text)
                self._viewers[q] = frame.seq

    def put(self, q: asyncio.Queue[str], text: str) -> None:
        if q.full():
            q.get_nowait()
            self.dropped += 1
        q.put_nowait(text)

    def _on_driver(self, driver: str | None) -> None:
        with contextlib.suppress(RuntimeError):
            self.loop.call_soon_threadsafe(self._broadcast_driver, driver)

    def _broadcast_driver(self, driver: str | None) -> None:
        for client_id, q in self._controls.items():
            self.put(q, driver_message(driver, client_id))

    # clients
    def add_viewer(self, first: Frame) -> asyncio.Queue[str]:
        """A viewer's queue, holding ``first`` (the latest frame) to begin with."""
        q: asyncio.Queue[str] = asyncio.Queue(maxsize=self.queue_size)
        self.put(q, frame_message(first))
        self._viewers[q] = first.seq
        return q

    def remove_viewer(self, q: asyncio.Queue[str]) -> None:
        self._viewers.pop(q, None)

    def add_control(self, client_id: str) -> asyncio.Queue[str]:
        q: asyncio.Queue[str] = asyncio.Queue(maxsize=self.queue_size)
        self._controls[client_id] = q
        return q

    def remove_control(self, client_id: str) -> None:
        self._controls.pop(client_id, None)


def frame_message(frame: Frame) -> str:
    """``{"type": "frame", ...}`` (``Frame.to_json``)."""
    return json.dumps({"type": "frame", **frame.to_json()})


def driver_message(driver: str | None, client_id: str) -> str:
    """``{"type": "driver", "driver": id|null, "you": bool}``."""
    return json.dumps({"type": "driver", "driver": driver, "you": driver == client_id})


def error_message(message: str, *, request: str | None = None) -> str:
    """``{"type": "error", "message": ...}`` (``request`` names the offending message type)."""
    return json.dumps({"type": "error", "message": message, "request": request})


async def _pump(ws: WebSocket, q: asyncio.Queue[str]) -> None:
    while True:
        await ws.send_text(await q.get())


async def _until_disconnect(ws: WebSocket) -> None:
    while (await ws.receive())["type"] != "websocket.disconnect":
        pass


def handle_control(
    session: Session, client_id: str, raw: str, beat: Heartbeat | None = None
) -> str | None:
    """Apply one control message; returns the reply to send (None = no reply). ``beat`` hears
    of every well-formed message (``server.heartbeat``)."""
    if len(raw) > MAX_MESSAGE_CHARS:
        return error_message(f"message too long: expected <= {MAX_MESSAGE_CHARS} chars")
    try:
        msg = json.loads(raw)
    except json.JSONDecodeError as exc:
        return error_message(f"malformed JSON: {exc.msg} at char {exc.pos}")
    except RecursionError:
        return error_message("malformed JSON: nested too deeply")
    if not isinstance(msg, dict) or not isinstance(msg.get("type"), str):
        return error_message('expected a JSON object with a string "type"')
    kind: str = msg["type"]
    if beat is not None:
        beat.saw(kind)
    if kind == HEARTBEAT:
        return None
    try:
        # A change of driver is broadcast to every control client (this one included); a
        # claim/release that changes nothing is answered directly.
        if kind == "claim":
            before = session.driver
            force = msg.get("force", False)
            if not isinstance(force, bool):
                return error_message(f'"force" must be true or false, got {force!r}', request=kind)
            if force and before != client_id:
                session.take_driver(client_id)  # the change is broadcast
                return None
            if not session.claim_driver(client_id):
                return error_message(f"driver seat taken by {session.driver!r}", request=kind)
            return driver_message(client_id, client_id) if before == client_id else None
        if kind == "release":
            before = session.driver
            session.release_driver(client_id)
            return None if before == client_id else driver_message(session.driver, client_id)
        if kind == "twist":
            if "v" not in msg:
                return error_message('twist needs "v": [6 numbers]', request=kind)
            session.command_twist(client_id, msg["v"])
            return None
        if kind == "mode":
            session.set_mode(client_id, msg.get("mode"))  # type: ignore[arg-type]
            return None
        if kind == "gripper":
            session.set_gripper(client_id, msg.get("action"))  # type: ignore[arg-type]
            return None
        if kind == "drag":
            if "pose" not in msg:
                return error_message('drag needs "pose": [7 numbers] or null', request=kind)
            session.set_drag_target(client_id, msg["pose"])
            return None
    except (InvalidCommandError, NotDriverError) as exc:
        return error_message(str(exc), request=kind)
    return error_message(
        f"unknown type {kind!r}: expected claim, release, twist, mode, drag, gripper or heartbeat",
        request=kind,
    )


def ws_router(hub_of: Callable[[HTTPConnection], Hub]) -> APIRouter:
    """The two websockets; ``hub_of(ws)`` is the running app's ``Hub``."""
    router = APIRouter()

    @router.websocket("/ws/telemetry")
    async def telemetry(ws: WebSocket) -> None:
        hub = hub_of(ws)
        await ws.accept()
        q = hub.add_viewer(hub.session.latest())
        await _serve(ws, q)
        hub.remove_viewer(q)

    @router.websocket("/ws/control")
    async def control(ws: WebSocket) -> None:
        hub = hub_of(ws)
        session = hub.session
        client_id = uuid.uuid4().hex[:12]
        await ws.accept()
        q = hub.add_control(client_id)
        view_key = hub.viewer_keys.issue(client_id)
        hello = {
            "type": "hello",
            "client_id": client_id,
            "driver": session.driver,
            "view_key": view_key,  # secret: binds this page's 3D view to this client
        }
        await ws.send_text(json.dumps(hello))
        pump = asyncio.ensure_future(_pump(ws, q))
        beat = Heartbeat(hub.heartbeat_s)

        def free_seat() -> None:
            session.release_driver(client_id)
            hub.put(q, error_message(f"driver seat freed: no heartbeat for {beat.timeout_s:g} s"))

        watchdog = asyncio.ensure_future(
            watch(beat, is_driver=lambda: session.driver == client_id, free=free_seat)
        )
        try:
            while True:
                msg = await ws.receive()
                if msg["type"] == "websocket.disconnect":
                    break
                text = msg.get("text")
                reply: str | None
                if text is None:
                    reply = error_message("expected a text (JSON) message, got binary")
                else:
                    reply = handle_control(session, client_id, text, beat)
                if reply is not None:
                    hub.put(q, reply)
        except WebSocketDisconnect:
            pass
        finally:
            hub.remove_control(client_id)
            hub.viewer_keys.revoke(client_id)
            session.release_driver(client_id)
            watchdog.cancel()
            pump.cancel()
            with contextlib.suppress(asyncio.CancelledError, WebSocketDisconnect, RuntimeError):
                await pump
            with contextlib.suppress(asyncio.CancelledError):
                await watchdog

    return router


async def _serve(ws: WebSocket, q: asyncio.Queue[str]) -> None:
    tasks = [asyncio.ensure_future(_pump(ws, q)), asyncio.ensure_future(_until_disconnect(ws))]
    try:
        await asyncio.wait(tasks, return_when=asyncio.FIRST_COMPLETED)
    finally:
        for t in tasks:
            t.cancel()
        for t in tasks:
            with contextlib.suppress(asyncio.CancelledError, WebSocketDisconnect, RuntimeError):
                await t
        if ws.client_state == WebSocketState.CONNECTED:
            with contextlib.suppress(RuntimeError, WebSocketDisconnect):
                await ws.close()
