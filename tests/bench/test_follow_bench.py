"""``armctl bench --follow``'s measurement runs end to end (one short pair) and reports what it says; the figures
themselves are the benchmark's business, never asserted here."""

from __future__ import annotations

import math

from armctl.bench.follow import benchmark_follow, format_follow, leader_motion
from tests.helpers import load


def test_the_scripted_leader_motion_holds_then_swings() -> None:
    centre = load("wx250s").home
    assert (leader_motion(centre, 0.2, 0.25, 1.0, 0.5) == centre).all()
    assert leader_motion(centre, 0.2, 0.25, 1.0, 2.0)[0] == centre[0] + 0.2  # a quarter period after the hold


def test_one_pair_reports_rate_latency_and_tracking() -> None:
    row = benchmark_follow(load("wx250s"), load("vx300s"), pairs=1, seconds=1.5, rate_seconds=0.5)
    assert row["rate_hz"] > 0
    assert 0 < row["latency_ms_p50"] <= row["latency_ms_p99"]
    assert row["approach_s"][0] is not None  # it reached the leader's pose and tracked
    assert 0 <= row["tracking_deg_p50"] <= row["tracking_deg_p99"] <= row["tracking_deg_max"]
    assert math.isfinite(row["tracking_deg_max"])
    assert "wx250s → vx300s" in format_follow([row])
