"""Tests of armctl.dynamixel.link's answer timeouts: the budget a silent servo gets, counted in time spent watching.

No wall-clock bound is asserted: the budget is read from the packet timeouts the link sets (hand-derived from the
SDK's formula), and host pauses are simulated with a fake clock.
"""

from __future__ import annotations

import time
from typing import Any

import pytest

pytest.importorskip("dynamixel_sdk")

from armctl.dynamixel import link as link_module
from armctl.dynamixel.link import STALL_CAP_S, Link, _ExclusivePortHandler
from armctl.dynamixel.virtual_bus import VirtualBus
from armctl.errors import CommunicationError
from tests.helpers import load


class FakeClock:
    """``time.monotonic`` stand-in that moves only when told to (s)."""

    def __init__(self) -> None:
        self.now = 1000.0

    def __call__(self) -> float:
        return self.now


@pytest.fixture
def clock(monkeypatch: pytest.MonkeyPatch) -> FakeClock:
    fake = FakeClock()
    monkeypatch.setattr(link_module.time, "monotonic", fake)
    return fake


def _port(clock: FakeClock, timeout_ms: float) -> _ExclusivePortHandler:
    port = _ExclusivePortHandler("/dev/null")
    port.setPacketTimeoutMillis(timeout_ms)
    return port


def test_a_host_pause_does_not_count_towards_the_packet_timeout(clock: FakeClock) -> None:
    port = _port(clock, 34.0)
    clock.now += 5.0  # the host ran something else for 5 s between two looks at the port
    assert not port.isPacketTimeout()
    assert port.watched_s == pytest.approx(STALL_CAP_S)


def test_watched_silence_times_out_after_the_packet_timeout(clock: FakeClock) -> None:
    port = _port(clock, 34.0)
    looks = 0
    while not port.isPacketTimeout():
        clock.now += 0.001  # a look at the port every ms, nothing there
        looks += 1
        assert looks < 1000
    assert looks == 35  # 34 ms watched: the 35th look is past it
    assert port.isPacketTimeout()  # and it stays timed out (the SDK zeroes the timeout)


def test_a_silent_servo_is_declared_lost_after_the_stated_budget() -> None:
    """34 + 250 + 500 ms at 1 Mbps (plus the bytes at 10 µs): the SDK's 2 × 16 ms latency + 2 ms, then the
    retries' floors (k times the SDK's timeout is less at 1 Mbps)."""
    arm = load("open_manipulator_x")
    with VirtualBus.from_arm(arm) as bus, Link(bus.port, bus.baudrate) as link:
        ids = tuple(bus.ids)
        reader = link.sync_reader(132, 4, ids)
        assert set(link.sync_read(reader)) == set(ids)
        set_timeouts: list[float] = []
        original = link.port.setPacketTimeout

        def spy(packet_length: int) -> None:
            original(packet_length)
            set_timeouts.append(link.port.packet_timeout)

        link.port.setPacketTimeout = spy  # type: ignore[method-assign]
        bus.remove_servo(ids[1])
        with pytest.raises(CommunicationError, match=f"servo {ids[1]}: .*3 attempts.*timeout"):
            link.sync_read(reader)
    per_attempt = 0.01 * (11 + 4) * len(ids) + 2 * 16.0 + 2.0  # ms: the SDK's formula for this Sync Read
    assert set_timeouts == pytest.approx([per_attempt, 250.0, 500.0])
    assert 784.0 < sum(set_timeouts) < 786.0  # ms: the budget the module docstring states (+ wire time)


def test_an_emulated_bus_not_run_for_over_half_a_second_is_waited_for() -> None:
    """The emulator's thread paused 0.6 s before answering (what a loaded host does to ``armctl sim-bus``: 0.66 s
    measured at load 12 on 2 cores): the retries' longer timeouts wait for it, and the late first answer is not
    taken for the retry's."""
    arm = load("open_manipulator_x")
    with VirtualBus.from_arm(arm) as bus, Link(bus.port, bus.baudrate) as link:
        ids = tuple(bus.ids)
        reader = link.sync_reader(132, 4, ids)
        process, paused = bus._process, [False]

        def late(packet: Any, t_rx: float) -> Any:
            if not paused[0]:
                paused[0] = True
                time.sleep(0.6)
            return process(packet, t_rx)

        bus._process = late  # type: ignore[method-assign,assignment]
        first = link.sync_read(reader)
        assert paused[0] and link.retried >= 1 and set(first) == set(ids)
        bus.set_present_position_tick(ids[0], 1234)
        assert link.sync_read(reader)[ids[0]][0] == (1234).to_bytes(4, "little")  # a fresh answer, not a late one
