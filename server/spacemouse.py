"""A real 3Dconnexion SpaceMouse read on the server: HID report parsing and a reader thread.

The device is opened through the optional ``hid`` module (PyPI ``hidapi``, extra
``bimanual[spacemouse]``), imported lazily. ``server.spacemouse_bridge`` turns the reader's latest
state into driver twists for the session.

Report layouts (the first byte of a hidapi read is the report id):

- classic (SpaceNavigator and older): report 1 = translation x, y, z; report 2 = rotation
  x, y, z; each as three little-endian int16 after the id (7 bytes);
- newer single-report devices (SpaceMouse Compact/Wireless/Pro...): report 1 carries all six
  axes, translation then rotation (13 bytes);
- report 3 = buttons, a little-endian bit mask (bit i = button i). Other ids (LED, battery) are
  ignored.

Sign conventions. The device frame of the HID report is right-handed: x to the operator's right,
y toward the operator, z down; rotations follow the right-hand rule about those axes (this is
what spacenavd and pyspacemouse read too). The bracket frame, as the virtual space-mouse uses it
(``web/static/spacemouse.js``), has x away from the operator ("forward", key W), y to the left
(key A) and z up (key R). So ``v_b = DEVICE_TO_BRACKET @ v_dev`` with the proper rotation
``[[0, -1, 0], [-1, 0, 0], [0, 0, -1]]``, the same matrix for the angular axes: pushing the cap
forward moves the bracket +x, pulling it up moves +z, tilting it forward pitches the bracket's
front down (+ω_y), twisting it counter-clockwise seen from above yaws +ω_z.
"""

from __future__ import annotations

import contextlib
import logging
import struct
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from server.errors import ServerError
from sim.teleop import PAGE_MAX_ANGULAR_RPS, PAGE_MAX_LINEAR_MPS

SPACEMOUSE_CLIENT = "spacemouse"
"""Driver-seat client id of the hardware SpaceMouse (``server.spacemouse_bridge``)."""

log = logging.getLogger(__name__)

VENDOR_3DCONNEXION = 0x256F
"""3Dconnexion's own USB vendor id (every product under it is a 3Dconnexion device)."""
VENDOR_LOGITECH = 0x046D
"""Logitech's vendor id, used by older 3Dconnexion devices (only the products below)."""
LOGITECH_3DX_PRODUCTS = frozenset(
    {0xC603, 0xC605, 0xC606, 0xC621, 0xC623, 0xC625, 0xC626, 0xC627, 0xC628, 0xC629, 0xC62B}
    | {0xC62E, 0xC62F, 0xC631, 0xC632, 0xC633, 0xC635, 0xC636, 0xC640, 0xC652}
)
"""3Dconnexion product ids under the Logitech vendor id (Logitech mice must not match)."""
DEVICE_TO_BRACKET = np.array([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
"""Device-frame (x right, y toward operator, z down) → bracket-frame axes; see module docstring."""
READ_SIZE = 64
"""Bytes asked for per read (reports are at most 13 bytes)."""


class SpaceMouseUnavailable(ServerError, RuntimeError):  # noqa: N818 (the name the issue specifies)
    """No SpaceMouse can be used; the message says why (module missing, no device, no access)."""


class ReportError(ServerError, ValueError):
    """A HID report is too short for its report id."""


@dataclass(frozen=True, kw_only=True)
class SpaceMouseConfig:
    """Scaling and timing of the hardware space-mouse."""

    full_scale: float = 350.0
    """Raw axis count mapped to ±1 (3Dconnexion devices report about ±350)."""
    dead_zone: float = 0.05
    """Normalised magnitude below which an axis reads 0; above it the axis is rescaled to [0, 1]."""
    read_timeout_ms: int = 20
    """Timeout of one blocking read, so the thread notices ``stop()`` quickly [ms]."""
    max_linear_mps: float = PAGE_MAX_LINEAR_MPS
    """Bracket speed at full deflection (linear norm capped at this) [m/s]."""
    max_angular_rps: float = PAGE_MAX_ANGULAR_RPS
    """Bracket angular speed at full deflection (angular norm capped at this) [rad/s]."""
    release_after_s: float = 0.5
    """The server gives the driver seat back after the device has been idle this long [s]."""


@dataclass(frozen=True)
class HidReport:
    """What one report changes; None fields are left as they were."""

    translation: tuple[int, int, int] | None = None
    """Raw device-frame translation counts."""
    rotation: tuple[int, int, int] | None = None
    """Raw device-frame rotation counts."""
    buttons: int | None = None
    """Button bit mask (bit i = button i)."""


@dataclass(frozen=True)
class RawState:
    """Accumulated raw device state (the classic layout splits it over two reports)."""

    axes: tuple[int, int, int, int, int, int] = (0, 0, 0, 0, 0, 0)
    """Raw counts: translation x, y, z then rotation x, y, z, device frame."""
    buttons: int = 0
    """Button bit mask."""


@dataclass(frozen=True)
class SpaceMouseState:
    """The reader's latest state."""

    twist: np.ndarray
    """(6,) normalised bracket-frame twist [linear, angular], each axis in [-1, 1]."""
    buttons: int
    """Button bit mask."""
    t: float
    """``time.monotonic()`` of the report that produced this state [s]."""
    n_reports: int
    """Reports processed since the device was opened."""


def _int16s(data: bytes, start: int) -> tuple[int, int, int]:
    x, y, z = struct.unpack_from("<3h", data, start)
    return (x, y, z)


def parse_report(data: bytes | Sequence[int]) -> HidReport | None:
    """Decode one report (id byte first); None for report ids that carry no axes or buttons."""
    b = bytes(data)
    if not b:
        raise ReportError("empty HID report")
    rid, n = b[0], len(b)
    if rid == 1 and n >= 13:
        return HidReport(translation=_int16s(b, 1), rotation=_int16s(b, 7))
    if rid in (1, 2) and n >= 7:
        axes = _int16s(b, 1)
        return HidReport(translation=axes) if rid == 1 else HidReport(rotation=axes)
    if rid in (1, 2):
        raise ReportError(f"report {rid} needs 7 (or 13) bytes, got {n}: {b.hex(' ')}")
    if rid == 3:
        if n < 2:
            raise ReportError(f"button report needs >= 2 bytes, got {n}")
        return HidReport(buttons=int.from_bytes(b[1:], "little"))
    return None


def merge(state: RawState, report: HidReport | None) -> RawState:
    """``state`` with the fields ``report`` carries replaced."""
    if report is None:
        return state
    t = report.translation if report.translation is not None else state.axes[:3]
    r = report.rotation if report.rotation is not None else state.axes[3:]
    buttons = state.buttons if report.buttons is None else report.buttons
    return RawState(axes=(*t, *r), buttons=buttons)


def normalize(axes: Sequence[int], *, full_scale: float, dead_zone: float) -> np.ndarray:
    """(6,) raw counts → [-1, 1] per axis: clip at ``full_scale``, zero inside the dead zone and
    rescale the rest so the output is continuous at its edge."""
    a = np.clip(np.asarray(axes, dtype=float) / full_scale, -1.0, 1.0)
    mag = np.maximum(np.abs(a) - dead_zone, 0.0) / (1.0 - dead_zone)
    return np.sign(a) * mag


def to_bracket(device: np.ndarray) -> np.ndarray:
    """(6,) device-frame [linear, angular] → bracket frame (``DEVICE_TO_BRACKET`` on both)."""
    return np.concatenate([DEVICE_TO_BRACKET @ device[:3], DEVICE_TO_BRACKET @ device[3:]])


def device_twist(state: RawState, config: SpaceMouseConfig) -> np.ndarray:
    """(6,) normalised bracket-frame twist of a raw state."""
    axes = normalize(state.axes, full_scale=config.full_scale, dead_zone=config.dead_zone)
    return to_bracket(axes) + 0.0  # + 0.0 turns -0.0 into 0.0


def scale_twist(twist: np.ndarray, config: SpaceMouseConfig, speed: float = 1.0) -> np.ndarray:
    """Normalised twist → [m/s, rad/s]: each part's norm capped at 1, times ``speed`` × max."""
    out = np.zeros(6)
    for sl, top in ((slice(0, 3), config.max_linear_mps), (slice(3, 6), config.max_angular_rps)):
        part = np.asarray(twist[sl], dtype=float)
        out[sl] = part / max(1.0, float(np.linalg.norm(part))) * top * speed
    return out


def is_spacemouse(vendor_id: int, product_id: int) -> bool:
    """True for a 3Dconnexion device id pair."""
    if vendor_id == VENDOR_3DCONNEXION:
        return True
    return vendor_id == VENDOR_LOGITECH and product_id in LOGITECH_3DX_PRODUCTS


class HidDevice(Protocol):
    """The part of ``hid.device`` (hidapi) the reader uses."""

    def read(self, max_length: int, timeout_ms: int = 0) -> Sequence[int]: ...

    def close(self) -> None: ...


OpenDevice = Callable[[], HidDevice]
"""Opens the device or raises ``SpaceMouseUnavailable`` (the hardware seam)."""


def open_first_device() -> HidDevice:
    """Open the first 3Dconnexion device found through hidapi (multi-axis interface first)."""
    try:
        import hid
    except ImportError:
        raise SpaceMouseUnavailable(
            "the hid module is not installed (pip install 'bimanual[spacemouse]')"
        ) from None
    try:
        found = [d for d in hid.enumerate() if is_spacemouse(d["vendor_id"], d["product_id"])]
    except (OSError, KeyError) as exc:
        raise SpaceMouseUnavailable(f"could not list HID devices: {exc}") from None
    if not found:
        raise SpaceMouseUnavailable("no 3Dconnexion device found (USB vendor 0x256f or 0x046d)")
    found.sort(key=lambda d: (d.get("usage_page"), d.get("usage")) != (1, 8))
    info: dict[str, Any] = found[0]
    name = (
        f"{info.get('product_string') or 'device'} {info['vendor_id']:04x}:{info['product_id']:04x}"
    )
    dev = hid.device()
    try:
        dev.open_path(info["path"])
    except OSError as exc:
        raise SpaceMouseUnavailable(
            f"cannot open {name}: {exc} (on Linux: read access to /dev/hidraw*, a udev rule)"
        ) from None
    log.info("SpaceMouse opened: %s", name)
    device: HidDevice = dev
    return device


@dataclass
class SpaceMouseReader:
    """Reads reports as fast as the device sends them and keeps the latest state."""

    open_device: OpenDevice = open_first_device
    config: SpaceMouseConfig = field(default_factory=SpaceMouseConfig)

    def __post_init__(self) -> None:
        self.reason: str | None = "not started"
        """Why the device is not in use (None while the reader runs)."""
        self._latest: SpaceMouseState | None = None
        self._device: HidDevice | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()

    @property
    def available(self) -> bool:
        """True while the reader thread runs on an open device."""
        return self._thread is not None and self._thread.is_alive() and self.reason is None

    def latest(self) -> SpaceMouseState | None:
        """Most recent state, None before the first report."""
        return self._latest

    def start(self) -> bool:
        """Open the device and start the thread; False (``reason`` set) when unavailable."""
        try:
            self._device = self.open_device()
        except SpaceMouseUnavailable as exc:
            self.reason = str(exc)
            log.info("SpaceMouse not used: %s", exc)
            return False
        self.reason = None
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="bimanual-spacemouse", daemon=True)
        self._thread.start()
        return True

    def stop(self) -> None:
        """Stop the thread, wait for it and close the device."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        self._thread = None
        if self.reason is None:
            self.reason = "stopped"

    def _run(self) -> None:
        dev, cfg = self._device, self.config
        assert dev is not None
        raw, n = RawState(), 0
        ended: str | None = None
        try:
            while not self._stop.is_set():
                data = dev.read(READ_SIZE, cfg.read_timeout_ms)
                if not data:
                    continue  # timeout: nothing new
                try:
                    raw = merge(raw, parse_report(data))
                except ReportError as exc:
                    log.debug("ignoring HID report: %s", exc)
                    continue
                n += 1
                twist = device_twist(raw, cfg)
                self._latest = SpaceMouseState(twist, raw.buttons, time.monotonic(), n)
        except (OSError, ValueError) as exc:
            ended = f"device disconnected: {exc}"
        except Exception as exc:  # a bug must still leave a reason behind
            ended = f"reader failed: {type(exc).__name__}: {exc}"
        finally:
            self._latest = None  # no stale deflection survives the reader
            with contextlib.suppress(OSError):
                dev.close()
        if ended is not None:
            self.reason = ended
            log.warning("SpaceMouse reader ended: %s", ended)
