"""``armctl bench --follow``: leader → follower on virtual buses at 1 Mbps (byte timing emulated).

Each leader is a virtual bus in a process of its own whose servos, torque off, are moved by a script (a hand
stand-in: :data:`HOLD` s still, then every joint on a sine of :data:`AMPLITUDE` at :data:`FREQUENCY`, on the
machine's monotonic clock); each follower a virtual bus in another process, driven through the Dynamixel
backend, its gate and the follow loop in this one. Measured per pair count (one, two on one clock):

* ``rate_hz``: ticks per second sustained at ``--rate`` 1000 (the loop runs as fast as the buses let it);
* ``latency_ms`` p50/p99: from the leader's Sync Read going out to the follower's Sync Write sent, per tick;
* ``tracking_deg`` p50/p99/max: |follower measured − leader (mapped)| once the follower reached the leader's
  pose, at the 100 Hz loop rate, the largest over the joints.
"""

from __future__ import annotations

import contextlib
import functools
import math
import pickle
import subprocess
import sys
import time
from collections.abc import Iterator
from typing import TYPE_CHECKING, Any

import numpy as np

from armctl.follow.pair import PairLink
from armctl.text import table

if TYPE_CHECKING:
    from armctl.follow.loop import FollowLoop
    from armctl.model.arm import Arm

__all__ = [
    "benchmark_follow",
    "format_follow",
    "scripted_leader",
    "start_scripted_leader",
    "leader_motion",
    "HOLD",
    "AMPLITUDE",
    "FREQUENCY",
]

HOLD = 1.0  # s the scripted leader holds still first (the operator holds the leader still at start-up)
AMPLITUDE = math.radians(10.0)  # rad, every joint
FREQUENCY = 0.25  # Hz: a peak speed of 15.7 deg/s, a calm hand

_SCRIPT = """
import math, pickle, sys, threading, time
import numpy as np
from armctl.dynamixel.servo_map import ServoMap
from armctl.dynamixel.virtual_bus import VirtualBus
arm, centre, amplitude, frequency, hold, t0 = pickle.load(sys.stdin.buffer)
smap = ServoMap.from_arm(arm)
with VirtualBus.from_arm(arm, baudrate=1_000_000, emulate_byte_timing=True) as bus:
    stop = threading.Event()
    def move():
        while not stop.is_set():
            s = max(0.0, time.monotonic() - t0 - hold)
            q = np.asarray(centre) + np.asarray(amplitude) * math.sin(2 * math.pi * frequency * s)
            for c in smap.channels:
                if c.index < len(q):
                    bus.set_present_position_tick(c.servo_id, c.to_tick(float(q[c.index])))
            time.sleep(0.005)
    threading.Thread(target=move, daemon=True).start()
    print(bus.port, flush=True)
    sys.stdin.buffer.read()
    stop.set()
"""


def leader_motion(centre: Any, amplitude: float, frequency: float, hold: float, t: float) -> Any:
    """The scripted leader's joints (n,) rad at ``t`` s after its start."""
    s = max(0.0, t - hold)
    return np.asarray(centre) + amplitude * math.sin(2 * math.pi * frequency * s)


def start_scripted_leader(
    arm: Arm, centre: Any, *, amplitude: float = AMPLITUDE, frequency: float = FREQUENCY, hold: float = HOLD
) -> tuple[subprocess.Popen[bytes], str, float]:
    """Start the scripted leader's process (it serves until its stdin closes, or it is killed): (the process,
    its port, its start on ``time.monotonic``)."""
    t0 = time.monotonic()
    child = subprocess.Popen([sys.executable, "-c", _SCRIPT], stdin=subprocess.PIPE, stdout=subprocess.PIPE)
    assert child.stdin is not None and child.stdout is not None
    child.stdin.write(pickle.dumps((arm, list(map(float, centre)), amplitude, frequency, hold, t0)))
    child.stdin.flush()
    port = child.stdout.readline().decode().strip()
    if not port:
        child.kill()
        child.wait()
        raise RuntimeError("the scripted leader's virtual bus did not start")
    return child, port, t0


@contextlib.contextmanager
def scripted_leader(
    arm: Arm, centre: Any, *, amplitude: float = AMPLITUDE, frequency: float = FREQUENCY, hold: float = HOLD
) -> Iterator[tuple[str, float]]:
    """A virtual bus of ``arm``'s servos, torque off, moved along :func:`leader_motion` about ``centre`` (n,) rad
    by another process; yields (its port, its start on ``time.monotonic``)."""
    from armctl.bench.bus import served_in_subprocess

    t0 = time.monotonic()
    payload = (arm, list(map(float, centre)), amplitude, frequency, hold, t0)
    with served_in_subprocess(_SCRIPT, payload, "the scripted leader's virtual bus") as port:
        yield port, t0


def benchmark_follow(
    leader: Arm, follower: Arm, *, pairs: int = 1, seconds: float = 4.0, rate_seconds: float = 2.0
) -> dict[str, Any]:
    """Run ``pairs`` pairs of ``leader`` → ``follower`` over virtual buses, ``rate_seconds`` s flat out for the
    rate and latency, then ``seconds`` s at 100 Hz for the tracking; see the module docstring."""
    from armctl.bench.bus import bus_in_subprocess
    from armctl.dynamixel.backend import CloseAction, DynamixelBackend
    from armctl.follow.loop import FollowLoop
    from armctl.follow.mapping import build_map

    centre = follower.home + 0.0
    jmap = build_map(leader, follower)
    out: dict[str, Any] = {"leader": leader.name, "follower": follower.name, "pairs": pairs}
    for label, rate, run_for in (("rate", 1000.0, rate_seconds), ("tracking", 100.0, seconds)):
        with contextlib.ExitStack() as stack:
            links: list[PairLink] = []
            latencies: list[float] = []
            for _ in range(pairs):
                lport, _t0 = stack.enter_context(scripted_leader(leader, centre, hold=0.5))
                fport = stack.enter_context(bus_in_subprocess(follower, 1_000_000))
                lb = stack.enter_context(
                    DynamixelBackend(
                        leader,
                        port=lport,
                        torque=False,
                        on_close=CloseAction.TORQUE_OFF,
                        watchdog=None,
                        calibration_file=False,
                    )
                )
                fb = stack.enter_context(DynamixelBackend(follower, port=fport, calibration_file=False))
                links.append(_TimedPair("p", lb, fb, jmap, 1.0 / rate, latencies))
            errors: list[float] = []
            loop = FollowLoop(links)
            start = time.perf_counter()
            report = loop.run(run_for, functools.partial(_tracking, errors=errors))
            wall = time.perf_counter() - start
            if label == "rate":
                out["rate_hz"] = round(report.ticks / wall, 1)
                lat = np.array(latencies) * 1000.0
                out["latency_ms_p50"] = round(float(np.percentile(lat, 50)), 2)
                out["latency_ms_p99"] = round(float(np.percentile(lat, 99)), 2)
            else:
                e = np.degrees(np.array(errors)) if errors else np.array([np.nan])
                out["tracking_deg_p50"] = round(float(np.percentile(e, 50)), 2)
                out["tracking_deg_p99"] = round(float(np.percentile(e, 99)), 2)
                out["tracking_deg_max"] = round(float(np.max(e)), 2)
                out["approach_s"] = [p.report.approach_s for p in links]
    return out


def _tracking(loop: FollowLoop, errors: list[float]) -> None:
    """Note each tracking pair's largest |follower measured − leader mapped| (rad) of this tick."""
    for p in loop.pairs:
        if p.report.approach_s is not None and p.leader_q is not None:
            errors.append(float(np.max(np.abs(p.q - p.target))))


class _TimedPair(PairLink):
    """A :class:`PairLink` that notes, per tick, the time (s) from the leader's read going out to the follower's
    command sent, into ``sink``."""

    def __init__(self, name: str, leader: Any, follower: Any, joint_map: Any, dt: float, sink: list[float]) -> None:
        super().__init__(name, leader, follower, joint_map, dt)
        self._sink, self._t_read = sink, 0.0

    def read_leader(self) -> None:
        self._t_read = time.monotonic()
        super().read_leader()

    def send(self) -> None:
        super().send()
        self._sink.append(time.monotonic() - self._t_read)


def format_follow(rows: list[dict[str, Any]]) -> str:
    return (
        f"follow (virtual buses at 1 Mbps, leader scripted: {math.degrees(AMPLITUDE):g} deg sine at "
        f"{FREQUENCY:g} Hz on every joint)\n"
        + table(
            ["leader → follower", "pairs", "rate [Hz]", "latency p50/p99 [ms]", "tracking p50/p99/max [deg]"],
            [
                [
                    f"{r['leader']} → {r['follower']}",
                    r["pairs"],
                    r["rate_hz"],
                    f"{r['latency_ms_p50']} / {r['latency_ms_p99']}",
                    f"{r['tracking_deg_p50']} / {r['tracking_deg_p99']} / {r['tracking_deg_max']}",
                ]
                for r in rows
            ],
        )
    )
