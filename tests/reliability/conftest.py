"""Helpers of the reliability tests: in-process apps, real ``bimanual serve`` subprocesses."""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import httpx
import pytest
from fastapi.testclient import TestClient
from starlette.testclient import WebSocketTestSession

from server.app import create_app
from server.settings import ServerSettings
from tests import wshelpers
from tests.wshelpers import receive_json, wait_for  # noqa: F401 (re-exported)

TOKEN = "reliability-test-token-0123456789"
"""Access token of the token-protected test servers (fixed: tests are deterministic)."""


def receive_until(
    ws: WebSocketTestSession, pred: Callable[[dict], bool], *, limit: int = 2000
) -> dict:
    """``wshelpers.receive_until`` with room for the floods these tests send first."""
    return wshelpers.receive_until(ws, pred, limit=limit)


def make_client(data_dir: Path, **overrides: object) -> TestClient:
    """A TestClient on an app with the single-arm scene, no 3D view, no pick-up (fast)."""
    options: dict[str, object] = {
        "scene": "single",
        "ui": False,
        "pick_up": False,
        "spacemouse": "off",
        **overrides,
    }
    settings = ServerSettings(data_dir=data_dir, **options)  # type: ignore[arg-type]
    return TestClient(create_app(settings))


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    with make_client(tmp_path_factory.mktemp("data")) as c:
        yield c


def free_port() -> int:
    """A TCP port on 127.0.0.1 free right now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def bimanual_command() -> list[str]:
    """The installed ``bimanual`` script, else ``python -m server.cli``."""
    exe = shutil.which("bimanual")
    return [exe] if exe else [sys.executable, "-m", "server.cli"]


class ServeProcess:
    """A real ``bimanual serve`` subprocess on 127.0.0.1 (always killed on exit)."""

    def __init__(self, data_dir: Path, *, port: int | None = None, args: tuple[str, ...] = ()):
        self.data_dir = data_dir
        self.port = port or free_port()
        self.args = args
        self.log_path = data_dir.parent / f"serve-{self.port}.log"
        self.proc: subprocess.Popen[bytes] | None = None

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def start(self, timeout_s: float = 60.0) -> ServeProcess:
        cmd = [
            *bimanual_command(), "serve", "--host", "127.0.0.1", "--port", str(self.port),
            "--data", str(self.data_dir), "--scene", "single", "--no-ui", "--spacemouse", "off",
            *self.args,
        ]  # fmt: skip
        env = {k: v for k, v in os.environ.items() if k != "BIMANUAL_TOKEN"}
        with self.log_path.open("ab") as log:
            self.proc = subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT, env=env)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise AssertionError(f"server exited with {self.proc.returncode}:\n{self.log()}")
            try:
                if httpx.get(f"{self.url}/api/health", timeout=1.0).status_code == 200:
                    return self
            except httpx.HTTPError:
                pass
            time.sleep(0.1)
        self.kill()
        raise AssertionError(f"server not up within {timeout_s} s:\n{self.log()}")

    def log(self) -> str:
        return self.log_path.read_text(errors="replace")[-4000:]

    def kill(self, sig: int = signal.SIGKILL) -> None:
        """Send ``sig`` (default SIGKILL, i.e. ``kill -9``) and reap the process."""
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(sig)
            try:
                self.proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=5)

    def __enter__(self) -> ServeProcess:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.kill(signal.SIGTERM)
        self.kill()
