"""The bus benchmark on a few cycles: the wire arithmetic (exact) and the report's structure, never its timings."""

from __future__ import annotations

import json

import pytest

pytest.importorskip("dynamixel_sdk")

from armctl.bench.bus import benchmark_bus, format_bus, reference_arm, wire_bytes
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
