"""Server settings: one frozen dataclass shared by ``bimanual serve``, ``create_app`` and tests."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Literal, get_args

from learning.episode import POLICY_HZ, EpisodeSettings
from server.bind import check_bind
from server.errors import SettingsError
from sim.teleop import (
    DRAG_MAX,
    DRAG_STIFFNESS,
    TWIST_LIMIT_ANGULAR_RPS,
    TWIST_LIMIT_LINEAR_MPS,
    TWIST_TIMEOUT_S,
)
from sim.trim import TrimConfig, TrimConfigError
from sim.vocabulary import START_MARGIN_M, TOLERANCE_MM, SceneKind

if TYPE_CHECKING:
    from sim.scene import SceneConfig

SpaceMouseSetting = Literal["auto", "off"]
SPACEMOUSE_SETTINGS: tuple[SpaceMouseSetting, ...] = get_args(SpaceMouseSetting)


@dataclass(frozen=True, kw_only=True)
class ServerSettings:
    """Everything the running server needs to know at start-up."""

    host: str = "127.0.0.1"
    """Interface to bind; loopback by default, never a public address unless asked."""
    port: int = 8000
    """TCP port of the FastAPI app (REST, websockets, /viser/ proxy)."""
    data_dir: Path = field(default_factory=lambda: Path("./bimanual-data"))
    """Data folder: ``catalog.sqlite3``, ``demos/*.hdf5``, ``models/``."""
    scene: SceneKind = "bimanual"
    """Scene the session starts with."""
    tolerance_mm: float | None = None
    """Diametral grommet/peg clearance [mm]; None → the scene's default."""
    start_margin_m: float = 0.01
    """Half-width of the randomised start box [m]."""
    seed: int = 0
    """Seed of the first reset."""
    control_hz: float = 500.0
    """Control tick rate of the world [Hz]."""
    publish_hz: float = 60.0
    """Telemetry frame rate published by the sim thread [Hz]; >= 50 by requirement."""
    policy_hz: float = POLICY_HZ
    """Rate at which a running policy is queried [Hz] (its output is held between queries)."""
    record_hz: float = 50.0
    """Sampling rate of demonstrations [Hz]."""
    pick_up: bool = True
    """Run the waypoint pick-up planner on reset (tests may skip it for speed)."""
    ui: bool = True
    """Start the viser UI (``web.ui.start_ui``) on an internal port and proxy it under /viser/."""
    viser_port: int = 0
    """Internal viser port; 0 → an ephemeral port chosen by the OS."""
    client_queue: int = 8
    """Frames buffered per telemetry client before the oldest is dropped."""
    run_timeout_s: float = EpisodeSettings.timeout_s
    """A policy run that has not ended by itself after this much sim time stops [s]; at least
    2.5 × the model's longest training demo (``learning.rollout.RUN_TIMEOUT_PER_DEMO``)."""
    max_recording_s: float = 300.0
    """Longest demo recording [s]: at this length it stops and is saved, with a notice."""
    trim_keep_s: float | None = TrimConfig().keep_s
    """Idle time kept before the first and after the last motion of a recording [s]
    (``sim.trim``); None keeps every recorded sample."""
    spacemouse: SpaceMouseSetting = "auto"
    """``auto``: drive with a real 3Dconnexion SpaceMouse when one is found (``server.spacemouse``);
    ``off``: never look for one."""
    spacemouse_speed: float = 1.0
    """Hardware SpaceMouse speed factor; 1.0 → 0.08 m/s and 0.4 rad/s at full deflection."""
    token: str | None = field(default=None, repr=False)
    """Access token checked on every request (``server.security``); required off loopback."""
    max_body_bytes: int = 1 << 20
    """Largest request body accepted; bigger ones get 413 before being read (``server.limits``)."""
    max_upload_bytes: int = 256 << 20
    """Largest imported demo or model file (``server.transfer``) [bytes]."""
    seat_heartbeat_s: float = 3.0
    """A driver that sends heartbeats (the page does, every second) and then falls silent this
    long loses the seat (``server.heartbeat``) [s]."""
    gil_switch_s: float = 0.0005
    """Interpreter thread switch interval while the server runs (``sys.setswitchinterval``) [s].
    The sim thread gives up the GIL at every MuJoCo call and must win it back; with Python's
    default 5 ms, any busy thread (websocket floods, REST bursts) makes it wait up to 5 ms each
    time and the sim falls behind real time (GIL convoy). 0.5 ms keeps its pace
    (``bench.load --rest``)."""
    ws_ping_s: float = 2.0
    """Websocket protocol ping interval of ``bimanual serve``; a client that does not answer
    within as long again is disconnected (and so leaves the driver seat) [s]."""

    def __post_init__(self) -> None:
        if not 0 <= self.port <= 65535:
            raise SettingsError(f"port must be in 0..65535, got {self.port}")
        if not 1024 <= self.max_body_bytes <= 1 << 30:
            raise SettingsError(f"max_body_bytes must be in 1024..2**30, got {self.max_body_bytes}")
        if not self.max_body_bytes <= self.max_upload_bytes <= 1 << 32:
            raise SettingsError(
                f"max_upload_bytes must be in max_body_bytes..2**32, got {self.max_upload_bytes}"
            )
        if not 0 <= self.viser_port <= 65535:
            raise SettingsError(f"viser_port must be in 0..65535, got {self.viser_port}")
        if self.tolerance_mm is not None and self.tolerance_mm not in TOLERANCE_MM:
            raise SettingsError(f"tolerance_mm must be in {TOLERANCE_MM}, got {self.tolerance_mm}")
        if self.start_margin_m not in START_MARGIN_M:
            raise SettingsError(
                f"start_margin_m must be in {START_MARGIN_M}, got {self.start_margin_m}"
            )
        for name in ("control_hz", "publish_hz", "policy_hz", "record_hz"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise SettingsError(f"{name} must be a positive finite rate [Hz], got {value}")
        if self.publish_hz > self.control_hz:
            raise SettingsError(
                f"publish_hz ({self.publish_hz}) cannot exceed control_hz ({self.control_hz})"
            )
        if not (math.isfinite(self.run_timeout_s) and self.run_timeout_s > 0):
            raise SettingsError(f"run_timeout_s must be > 0 [s], got {self.run_timeout_s}")
        if not (math.isfinite(self.max_recording_s) and 1.0 <= self.max_recording_s <= 3600.0):
            raise SettingsError(
                f"max_recording_s must be in [1, 3600] s, got {self.max_recording_s}"
            )
        if self.trim_keep_s is not None:
            try:
                TrimConfig(keep_s=self.trim_keep_s)
            except TrimConfigError as exc:
                raise SettingsError(f"trim_keep_s: {exc}") from None
        if self.spacemouse not in SPACEMOUSE_SETTINGS:
            raise SettingsError(
                f"spacemouse must be one of {SPACEMOUSE_SETTINGS}, got {self.spacemouse!r}"
            )
        if not (math.isfinite(self.spacemouse_speed) and 0.0 < self.spacemouse_speed <= 2.0):
            raise SettingsError(f"spacemouse_speed must be in (0, 2], got {self.spacemouse_speed}")
        if not (math.isfinite(self.gil_switch_s) and 1e-5 <= self.gil_switch_s <= 0.1):
            raise SettingsError(f"gil_switch_s must be in [1e-5, 0.1] s, got {self.gil_switch_s}")
        for name in ("seat_heartbeat_s", "ws_ping_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and 0.1 <= value <= 60.0):
                raise SettingsError(f"{name} must be in [0.1, 60] s, got {value}")
        if self.client_queue < 1:
            raise SettingsError(f"client_queue must be >= 1, got {self.client_queue}")
        check_bind(self.host, self.token)


@dataclass(frozen=True, kw_only=True)
class SessionConfig:
    """Rates and limits of the running session."""

    scene: SceneConfig
    """Scene of the world the session owns."""
    control_hz: float = 500.0
    """World control tick rate [Hz]."""
    publish_hz: float = 60.0
    """Frame publish rate [Hz]."""
    policy_hz: float = POLICY_HZ
    """Policy query rate [Hz]."""
    record_hz: float = 50.0
    """Recording sample rate [Hz]."""
    pick_up: bool = True
    """Run the pick-up planner on reset."""
    max_linear_mps: float = TWIST_LIMIT_LINEAR_MPS
    """Largest accepted twist linear speed [m/s]."""
    max_angular_rps: float = TWIST_LIMIT_ANGULAR_RPS
    """Largest accepted twist angular speed [rad/s]."""
    twist_timeout_s: float = TWIST_TIMEOUT_S
    """A twist not refreshed within this wall time decays to zero (dead-man) [s]."""
    drag_stiffness: tuple[float, float] = DRAG_STIFFNESS
    """Kinesthetic spring (translational [N/m], rotational [N m/rad])."""
    drag_max: tuple[float, float] = DRAG_MAX
    """Saturation of the drag wrench (force [N], torque [N m])."""
    max_push_n: float = 50.0
    """Largest accepted push force [N]."""
    max_push_s: float = 5.0
    """Longest accepted push [s]."""
    seed: int = 0
    """Seed of push directions."""
    run: EpisodeSettings = field(default_factory=EpisodeSettings)
    """Policy runs' episode rules (timeout, release phase, settle time, feed-forward), the same
    as ``bimanual eval``'s; resolved per model when a run starts (``EpisodeSettings.for_model``)."""
    max_recording_s: float = 300.0
    """A recording stops and is saved at this length [s of sim time] (``server.autostop``)."""
    trim: TrimConfig = field(default_factory=TrimConfig)
    """How the idle lead-in and tail of a recording are trimmed when it stops (``sim.trim``)."""

    @property
    def policy_every(self) -> int:
        """Control ticks per policy step (a policy is queried every this many ticks)."""
        return max(1, round(self.control_hz / self.policy_hz))
