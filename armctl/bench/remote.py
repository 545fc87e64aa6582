"""Remote benchmark (``armctl bench --remote``): what serving an arm over Zenoh costs, on loopback.

A child process serves the arm's twin in real time (:class:`~armctl.remote.server.ArmServer`, peer mode,
multicast scouting off, ``tcp/127.0.0.1`` on a free port); this process is the client. Measured:

* the round trip of a streamed target: from sending the query until its reply (the server has decoded it
  with bounds, checked the lease and queued it for the next tick), p50 and p99 in ms, over targets sent at the
  control rate;
* the state publish rate a subscriber sees (Hz), and its p99 gap between samples (ms);
* the cost publishing adds to each control tick on the server — sampling the state (FK for the tool pose), the
  CDR encoding of JointState and PoseStamped and two Zenoh puts with their attachments — p50 and p99 in µs of
  the control thread's CPU time (what it costs) and of wall-clock time (what a busy machine makes of it), and
  the CPU p50 as a share of the control period.
"""

from __future__ import annotations

import multiprocessing
import socket
import time
from pathlib import Path
from typing import Any

import numpy as np

from armctl.text import table

__all__ = ["benchmark_remote", "format_remote"]


def _free_endpoint() -> str:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return f"tcp/127.0.0.1:{s.getsockname()[1]}"


def _serve(config: str, endpoint: str, rate_hz: float, ready: Any, stop: Any, results: Any) -> None:
    """The child: serve the twin until ``stop``, then report the server's per-tick publishing cost (s)."""
    from armctl.model.arm_file import load_arm
    from armctl.remote.server import ArmServer, ServeOptions, prepare
    from armctl.twin.backend import MujocoBackend

    arm = load_arm(config)
    prepare(arm)
    backend = MujocoBackend(arm, realtime=True)
    backend.connect()
    server = ArmServer(arm, backend, ServeOptions(listen=(endpoint,), rate_hz=rate_hz, deadman=1.0), log=lambda _: None)
    try:
        server.start()
        ready.set()
        stop.wait(600)
        assert server.served is not None
        stats = server.served.stats
        results.put({"publish_s": list(stats.wall), "publish_cpu_s": list(stats.cpu)})
    finally:
        server.close()
        backend.close()


def _percentiles(values: list[float], scale: float) -> tuple[float, float]:
    array = np.asarray(values) * scale
    return float(np.percentile(array, 50)), float(np.percentile(array, 99))


def benchmark_remote(config: str | Path, *, targets: int = 1000, rate_hz: float = 100.0) -> dict[str, Any]:
    """Serve ``config``'s twin in a child process and measure it from here (see the module docstring); returns
    a JSON-serialisable dict."""
    from armctl.remote.client import ArmClient
    from armctl.remote.transport import callback

    context = multiprocessing.get_context("spawn")
    ready, stop, results = context.Event(), context.Event(), context.Queue()
    endpoint = _free_endpoint()
    child = context.Process(target=_serve, args=(str(config), endpoint, rate_hz, ready, stop, results), daemon=True)
    child.start()
    try:
        if not ready.wait(300):
            raise RuntimeError("the benchmark's server did not start")
        arrivals: list[float] = []
        with ArmClient(endpoint, client_name="bench") as client:
            assert client.info is not None
            subscriber = client._session.declare_subscriber(
                client.info.joint_states_key, callback(lambda _sample: arrivals.append(time.perf_counter()))
            )
            client.acquire()
            q = client.state().q
            dt = 1.0 / rate_hz
            rtt: list[float] = []
            start = time.perf_counter()
            for k in range(targets):
                sent = time.perf_counter()
                client.stream(q, t=k * dt, wait=True)
                rtt.append(time.perf_counter() - sent)
                time.sleep(max(0.0, start + (k + 1) * dt - time.perf_counter()))
            window = time.perf_counter() - start
            client.end_stream()
            client.release()
            subscriber.undeclare()
            arm_name = client.info.arm
        stop.set()
        costs = results.get(timeout=60)
    finally:
        stop.set()
        child.join(30)
        if child.is_alive():
            child.kill()
    inside = [t for t in arrivals if start <= t <= start + window]
    gaps = np.diff(inside) if len(inside) > 1 else np.zeros(1)
    rtt_p50, rtt_p99 = _percentiles(rtt, 1e3)
    pub_p50, pub_p99 = _percentiles(costs["publish_s"], 1e6)
    cpu_p50, cpu_p99 = _percentiles(costs["publish_cpu_s"], 1e6)
    return {
        "arm": arm_name,
        "endpoint": endpoint,
        "targets": targets,
        "rate_hz": rate_hz,
        "stream_rtt_p50_ms": rtt_p50,
        "stream_rtt_p99_ms": rtt_p99,
        "publish_rate_hz": len(inside) / window,
        "publish_gap_p99_ms": float(np.percentile(gaps, 99) * 1e3),
        "publish_cost_p50_us": pub_p50,
        "publish_cost_p99_us": pub_p99,
        "publish_cpu_p50_us": cpu_p50,
        "publish_cpu_p99_us": cpu_p99,
        "publish_cpu_share_of_tick": cpu_p50 * 1e-6 * rate_hz,
    }


def format_remote(rows: list[dict[str, Any]]) -> str:
    return (
        "remote (Zenoh over loopback, server and client in two processes): streamed-target round trip, state "
        "publish rate, and what publishing costs each control tick (CPU; wall clock)\n"
        + table(
            [
                "arm",
                "rate [Hz]",
                "target RTT p50 [ms]",
                "p99 [ms]",
                "state [Hz]",
                "gap p99 [ms]",
                "publish CPU p50 [us]",
                "p99 [us]",
                "share of tick",
                "wall p50 [us]",
                "p99 [us]",
            ],
            [
                [
                    r["arm"],
                    f"{r['rate_hz']:g}",
                    f"{r['stream_rtt_p50_ms']:.2f}",
                    f"{r['stream_rtt_p99_ms']:.2f}",
                    f"{r['publish_rate_hz']:.1f}",
                    f"{r['publish_gap_p99_ms']:.1f}",
                    f"{r['publish_cpu_p50_us']:.0f}",
                    f"{r['publish_cpu_p99_us']:.0f}",
                    f"{100 * r['publish_cpu_share_of_tick']:.2f}%",
                    f"{r['publish_cost_p50_us']:.0f}",
                    f"{r['publish_cost_p99_us']:.0f}",
                ]
                for r in rows
            ],
        )
    )
