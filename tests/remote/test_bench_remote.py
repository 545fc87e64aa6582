"""``armctl bench --remote`` runs end to end: a served twin in a child process, measured from this one (the
numbers themselves belong to the benchmark, not to the tests)."""

from __future__ import annotations

from armctl.bench.remote import benchmark_remote, format_remote
from tests.remote.helpers import CONFIG


def test_remote_benchmark_measures_round_trips_publishing_and_tick_cost() -> None:
    report = benchmark_remote(CONFIG, targets=20)
    assert report["arm"] == "wx250s" and report["targets"] == 20
    assert 0 < report["stream_rtt_p50_ms"] <= report["stream_rtt_p99_ms"]
    assert report["publish_rate_hz"] > 0 and 0 < report["publish_cpu_p50_us"] <= report["publish_cpu_p99_us"]
    assert "target RTT p50 [ms]" in format_remote([report])
