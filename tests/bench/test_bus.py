"""The bus benchmark on a few cycles: the wire arithmetic (exact) and the report's structure, never its timings."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

pytest.importorskip("dynamixel_sdk")

from armctl.bench.bus import benchmark_bus, brake_to_rest, format_bus, reference_arm, wire_bytes
from armctl.model.arm import Arm
from armctl.motion.gate import GatedCommand, SafetyGate
from tests.helpers import load


def test_the_wire_arithmetic() -> None:
    # Sync Write of Goal Position: 14 bytes of header, CRC and start address + 5 per servo;
    # Sync Read of Present Position: 14 + 1 per servo; each servo's status packet: 11 + 4 bytes of data
    assert wire_bytes(6) == 44 + 20 + 6 * 15 == 154
    assert [wire_bytes(k + 1) - wire_bytes(k) for k in range(1, 6)] == [5 + 1 + 15] * 5
    assert reference_arm().n == 6 and len({j.servo.model.name for j in reference_arm().joints if j.servo}) == 1


def test_bus_benchmark_reports_the_wire_and_armctl_share() -> None:
    report = benchmark_bus(load("open_manipulator_x"), cycles=150, warmup=20)
    assert report["arm"] == "open_manipulator_x" and report["servos"] == 5 and report["cycles"] == 150
    assert report["wire_bytes"] == wire_bytes(5)
    assert report["wire_ms"] == pytest.approx(wire_bytes(5) * 10 / report["baudrate"] * 1e3)  # 10 bits per byte
    for key in ("cycle_ms", "cycle_p99_ms", "sdk_cycle_ms", "software_us"):
        assert report[key] > 0, key
    assert report["cycle_p99_ms"] >= report["cycle_ms"]
    assert report["rate_hz"] == pytest.approx(1000.0 / report["cycle_ms"])
    assert report["software_pct"] == pytest.approx(100.0 * report["software_us"] / 1000.0 / report["wire_ms"])
    assert report["sdk_failures"] == 0  # every bare-SDK transaction was answered
    text = format_bus([report])
    assert "open_manipulator_x" in text and "sw / wire [%]" in text
    json.dumps(report)


def _drive_like_the_bench(arm: Arm, ticks: int) -> tuple[SafetyGate, np.ndarray, np.ndarray]:
    """A gate at 1 ms driven along the bench's sine (20 % of each joint's half range, 0.4 s period) for ``ticks``;
    returns it (moving), the centre of the sine and the last command's joints, each (n,) rad."""
    gate = SafetyGate(arm, 0.001)
    centre, amplitude = (arm.upper + arm.lower) / 2.0, 0.2 * (arm.upper - arm.lower) / 2.0
    gate.reset(centre)
    for k in range(ticks):
        last = gate(centre + amplitude * math.sin(2 * math.pi * k / 400.0))
    return gate, centre, np.array(last.q)


@pytest.mark.parametrize("name", ["reference", "open_manipulator_x"])
@pytest.mark.parametrize("ticks", [70, 170, 300])  # at full speed up, past the crest, at full speed down
def test_to_rest_brakes_to_a_fixed_point_and_never_reaches_the_limits(name: str, ticks: int) -> None:
    arm = reference_arm() if name == "reference" else load(name)
    gate, centre, q_before = _drive_like_the_bench(arm, ticks)
    assert gate.moving
    rest = gate.stopping_point()  # where the joints stop if they brake now: v²/2a (+ half a tick) ahead
    sent: list[GatedCommand] = []
    commands = brake_to_rest(gate, None, sent.append)
    assert [c.seq for c in commands] == [c.seq for c in sent]  # every command went to the backend, in order
    q = np.vstack([q_before, *(c.q for c in commands)])
    # the braking distance is a few tenths of a radian here: nowhere near a limit
    half_range = (arm.upper - arm.lower) / 2.0
    assert np.all(q > arm.lower + 0.3 * half_range) and np.all(q < arm.upper - 0.3 * half_range)
    # each joint ends at rest where it was going to stop when the brake began, and never strays from the way
    # there by more than one tick at its velocity limit (the gate lets the first tick to a new target accelerate)
    np.testing.assert_allclose(q[-1], rest, atol=1e-9)
    assert not gate.moving
    tick = gate.max_velocity * gate.dt
    assert np.all(q >= np.minimum(q_before, rest) - tick) and np.all(q <= np.maximum(q_before, rest) + tick)
