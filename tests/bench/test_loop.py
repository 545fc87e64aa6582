"""The control-loop benchmark on a few ticks: which backends it times, and the report's structure."""

from __future__ import annotations

import json
import math

from armctl.bench.loop import benchmark_loop, loop_backends
from tests.helpers import load


def test_the_loop_is_timed_on_the_twin_and_on_a_bus_where_the_arm_has_servos() -> None:
    assert [label for label, _ in loop_backends(load("wx250s"))] == ["sim", "virtual bus"]
    assert [label for label, _ in loop_backends(load("planar_2link"))] == ["sim"]  # no servos: no bus


def test_loop_benchmark_on_the_twin_reports_every_part_of_a_tick() -> None:
    arm = load("wx250s")
    (label, factory), *_ = loop_backends(arm)
    report = benchmark_loop(arm, factory, label=label, ticks=40)
    assert report["arm"] == "wx250s" and report["backend"] == "sim" and report["ticks"] == 40
    parts = ("plan_ik_us", "gate_us", "command_us", "read_us", "physics_us")
    for key in ("tick_median_us", "tick_p99_us", *parts):
        assert report[key] > 0 and math.isfinite(report[key]), key
    assert report["tick_p99_us"] >= report["tick_median_us"]
    assert report["max_rate_hz"] == 1e6 / report["tick_p99_us"]
    json.dumps(report)
