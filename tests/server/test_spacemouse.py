"""HID report parsing, scaling, sign conventions and the reader thread of ``server.spacemouse``."""

from __future__ import annotations

import struct
import sys
import threading
import time
from collections.abc import Sequence

import numpy as np
import pytest

from server.spacemouse import (
    HidReport,
    RawState,
    ReportError,
    SpaceMouseConfig,
    SpaceMouseReader,
    SpaceMouseUnavailable,
    device_twist,
    is_spacemouse,
    merge,
    normalize,
    open_first_device,
    parse_report,
    scale_twist,
)
from tests.server.conftest import wait_for

NO_DEAD_ZONE = SpaceMouseConfig(dead_zone=0.0)


def report(rid: int, *axes: int) -> bytes:
    return bytes([rid]) + struct.pack(f"<{len(axes)}h", *axes)


def twist_of(*reports: bytes, config: SpaceMouseConfig = NO_DEAD_ZONE) -> np.ndarray:
    state = RawState()
    for r in reports:
        state = merge(state, parse_report(r))
    return device_twist(state, config)


# ------------------------------------------------------------------ parsing
def test_classic_layout_translation_then_rotation() -> None:
    t = bytes.fromhex("01 5e 01 a2 fe 00 00")  # x = +350, y = -350, z = 0
    assert parse_report(t) == HidReport(translation=(350, -350, 0))
    r = bytes.fromhex("02 00 00 e2 ff 07 00")  # y = -30, z = +7
    assert parse_report(r) == HidReport(rotation=(0, -30, 7))
    state = merge(merge(RawState(), parse_report(t)), parse_report(r))
    assert state.axes == (350, -350, 0, 0, -30, 7)


def test_single_report_layout_carries_six_axes() -> None:
    data = report(1, 1, -2, 3, -4, 5, -32768)
    assert len(data) == 13
    assert parse_report(data) == HidReport(translation=(1, -2, 3), rotation=(-4, 5, -32768))


def test_buttons_and_ignored_reports() -> None:
    state = merge(RawState(axes=(1, 2, 3, 4, 5, 6)), parse_report(bytes.fromhex("03 03 00")))
    assert state == RawState(axes=(1, 2, 3, 4, 5, 6), buttons=0b11)
    assert parse_report(bytes.fromhex("03 00 01 00 00")) == HidReport(buttons=256)
    assert parse_report(bytes.fromhex("04 01")) is None  # LED report
    assert parse_report([0x17, 0x55]) is None  # battery / other, as a hidapi list of ints
    assert merge(state, None) is state


@pytest.mark.parametrize("data", [b"", b"\x01\x00\x00", b"\x01" + bytes(5), b"\x02\x01", b"\x03"])
def test_short_reports_are_named_errors(data: bytes) -> None:
    with pytest.raises(ReportError):
        parse_report(data)


# ------------------------------------------------------------------ scaling
def test_normalize_clips_full_scale_and_applies_dead_zone() -> None:
    raw = [400, -800, 10, 40, 220, -220]
    a = normalize(raw, full_scale=400.0, dead_zone=0.1)
    np.testing.assert_allclose(a, [1.0, -1.0, 0.0, 0.0, 0.5, -0.5], atol=1e-9)
    b = normalize(raw, full_scale=400.0, dead_zone=0.0)
    np.testing.assert_allclose(b[:2], [1.0, -1.0])
    assert b[2] == pytest.approx(10 / 400)


def test_dead_zone_is_continuous_at_its_edge() -> None:
    edge = normalize([35, 36, 0, 0, 0, 0], full_scale=350.0, dead_zone=0.1)
    assert edge[0] == 0.0 and 0.0 < edge[1] < 0.01


def test_sign_conventions_map_device_frame_to_bracket_frame() -> None:
    # device frame: x right, y toward the operator, z down; bracket: x forward, y left, z up
    forward = twist_of(report(1, 0, -350, 0))  # cap pushed away from the operator
    np.testing.assert_allclose(forward, [1, 0, 0, 0, 0, 0])
    right = twist_of(report(1, 350, 0, 0))
    np.testing.assert_allclose(right, [0, -1, 0, 0, 0, 0])
    up = twist_of(report(1, 0, 0, -350))  # cap pulled up
    np.testing.assert_allclose(up, [0, 0, 1, 0, 0, 0])
    # tilt forward = negative rotation about device x (right): bracket pitches front-down, +ω_y
    tilt = twist_of(report(1, 0, 0, 0, -350, 0, 0))
    np.testing.assert_allclose(tilt, [0, 0, 0, 0, 1, 0])
    # counter-clockwise seen from above = negative rotation about device z (down): +ω_z (yaw left)
    yaw = twist_of(report(2, 0, 0, -350))
    np.testing.assert_allclose(yaw, [0, 0, 0, 0, 0, 1])
    roll = twist_of(report(2, 0, 350, 0))  # about device y (toward operator) = -x bracket
    np.testing.assert_allclose(roll, [0, 0, 0, -1, 0, 0])
    assert not np.signbit(twist_of(report(1, 0, 0, 0))).any()  # zeros, not -0.0


def test_scale_twist_caps_norms_at_the_speed() -> None:
    cfg = SpaceMouseConfig(max_linear_mps=0.08, max_angular_rps=0.4)
    v = scale_twist(np.array([1.0, 1.0, 0.0, 0.0, 0.0, 0.5]), cfg, speed=0.5)
    assert np.linalg.norm(v[:3]) == pytest.approx(0.04)  # diagonal: norm capped, then halved
    np.testing.assert_allclose(v[:2], [0.04 / np.sqrt(2)] * 2)
    np.testing.assert_allclose(v[3:], [0.0, 0.0, 0.1])


def test_vendor_and_product_matching() -> None:
    assert is_spacemouse(0x256F, 0xC635)  # SpaceMouse Compact
    assert is_spacemouse(0x256F, 0x1234)  # any 3Dconnexion product
    assert is_spacemouse(0x046D, 0xC626)  # SpaceNavigator (Logitech vendor id)
    assert not is_spacemouse(0x046D, 0xC52B)  # a Logitech Unifying receiver
    assert not is_spacemouse(0x1234, 0xC626)


def test_missing_hid_module_is_a_clear_reason(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "hid", None)  # import hid → ImportError
    with pytest.raises(SpaceMouseUnavailable, match=r"bimanual\[spacemouse\]"):
        open_first_device()
    reader = SpaceMouseReader(open_first_device)
    assert reader.start() is False and not reader.available
    assert "hid module is not installed" in (reader.reason or "")


# ------------------------------------------------------------------- reader
class PacedDevice:
    """In-memory HID device: hands out ``reports`` at ``rate_hz``, then times out or fails."""

    def __init__(self, reports: Sequence[bytes], rate_hz: float, *, fail_after: bool) -> None:
        self.reports = list(reports)
        self.period = 1.0 / rate_hz
        self.fail_after = fail_after
        self.next_t = time.monotonic()
        self.sent = 0
        self.closed = threading.Event()

    def read(self, max_length: int, timeout_ms: int = 0) -> list[int]:
        if self.sent >= len(self.reports):
            if self.fail_after:
                raise OSError("read error")
            time.sleep(timeout_ms / 1000)
            return []
        delay = self.next_t - time.monotonic()
        if delay > timeout_ms / 1000:
            time.sleep(timeout_ms / 1000)
            return []
        if delay > 0:
            time.sleep(delay)
        self.next_t += self.period
        self.sent += 1
        return list(self.reports[self.sent - 1][:max_length])

    def close(self) -> None:
        self.closed.set()


def test_reader_keeps_latest_state_at_device_rate() -> None:
    n = 150  # 0.6 s at 250 Hz; the last report differs from all others
    reports = [report(1, 100, 0, 0, 0, 0, 0)] * (n - 2) + [
        bytes.fromhex("03 02 00"),
        report(1, 0, -175, 0, 0, 0, 0),
    ]
    device = PacedDevice(reports, rate_hz=250.0, fail_after=False)
    reader = SpaceMouseReader(lambda: device, NO_DEAD_ZONE)
    t0 = time.monotonic()
    assert reader.start() and reader.available and reader.reason is None
    try:
        wait_for(lambda: (s := reader.latest()) is not None and s.n_reports == n, timeout_s=5.0)
        state = reader.latest()
        assert state is not None
        rate = n / (state.t - t0)
        assert rate >= 125.0, f"processed {rate:.0f} reports/s"
        np.testing.assert_allclose(state.twist, [0.5, 0, 0, 0, 0, 0])  # latest report wins
        assert state.buttons == 0b10  # buttons persist across axis reports
        time.sleep(0.1)  # timeouts keep the state
        assert reader.latest() is state
    finally:
        reader.stop()
    assert device.closed.is_set() and not reader.available and reader.latest() is None


def test_disappearing_device_ends_the_thread_with_a_reason() -> None:
    device = PacedDevice([report(1, 350, 0, 0)], rate_hz=200.0, fail_after=True)
    reader = SpaceMouseReader(lambda: device)
    assert reader.start()
    wait_for(lambda: not reader.available, timeout_s=3.0)
    assert reader.reason == "device disconnected: read error"
    assert reader.latest() is None and device.closed.is_set()
    reader.stop()
    assert reader.reason == "device disconnected: read error"
