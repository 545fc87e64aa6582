"""Bus benchmark (``armctl bench --bus``): the Dynamixel backend's control cycle on the virtual bus, next to the wire.

One cycle is what a control loop does each tick on the bus: one Sync Write of Goal Position and one Sync Read of
Present Position, here :meth:`DynamixelBackend.command_positions` + :meth:`~DynamixelBackend.read_positions`
(pre-gated commands along a smooth path; the gate is not part of the cycle). The virtual bus runs in a process of
its own (so it does not share the interpreter lock with the code being timed), at 1 Mbps with byte timing emulated
and Return Delay Time 0 (which connect() sets), and the servos follow their profiles.

:func:`benchmark_bus` reports, per arm (``servos`` = every servo the cycle addresses):

* ``wire_bytes``/``wire_ms``: the arithmetic. Sync Write 14 + 5·k bytes, Sync Read instruction 14 + k bytes,
  k status packets of 11 + 4 bytes, 10 bits per byte: k = 6 gives 44 + 20 + 90 = 154 bytes, 1.54 ms at 1 Mbps.
* ``cycle_ms`` (median, and ``cycle_p99_ms``) and ``rate_hz``: measured through armctl; ``sdk_cycle_ms``: the same
  two transactions through the bare SDK (``GroupSyncWrite``/``GroupSyncRead``, prepared once) on the same port.
* ``software_us``: armctl's own work per cycle, without I/O: checking the command, rad → ticks, filling the Sync
  Write, decoding the replies and ticks → rad. ``software_pct`` = that against ``wire_ms`` (goal: < 10 %), and
  ``overhead_ms`` = ``cycle_ms`` − ``sdk_cycle_ms`` (armctl's extra, as measured end to end).
"""

from __future__ import annotations

import contextlib
import math
import pickle
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from typing import TYPE_CHECKING, Any

import numpy as np

from armctl.text import table

if TYPE_CHECKING:
    from armctl.dynamixel.backend import DynamixelBackend
    from armctl.model.arm import Arm
    from armctl.motion.gate import GatedCommand, SafetyGate

__all__ = ["benchmark_bus", "brake_to_rest", "bus_in_subprocess", "format_bus", "wire_bytes", "reference_arm"]

SYNC_WRITE_OVERHEAD = 14  # header 4, id, length 2, instruction, address 2, data length 2, CRC 2
SYNC_READ_OVERHEAD = 14
STATUS_OVERHEAD = 11  # header 4, id, length 2, instruction, error, CRC 2
POSITION_BYTES = 4


def wire_bytes(servos: int, data_bytes: int = POSITION_BYTES) -> int:
    """Bytes on the wire for one Sync Write of ``data_bytes`` per servo and one Sync Read of as many."""
    return (
        SYNC_WRITE_OVERHEAD
        + servos * (1 + data_bytes)
        + SYNC_READ_OVERHEAD
        + servos
        + servos * (STATUS_OVERHEAD + data_bytes)
    )


def reference_arm() -> Arm:
    """A 6-joint arm of six XM430-W350 on one bus (the benchmark's reference case: 154 bytes per cycle)."""
    from armctl.model.arm_file import parse_arm

    joints = [
        {
            "name": f"j{i + 1}",
            "a": 0.1,
            "alpha": 90.0 if i % 2 else 0.0,
            "d": 0.0,
            "lower": -150.0,
            "upper": 150.0,
            "max_velocity": 180.0,
            "servo": {"id": i + 1, "model": "XM430-W350"},
        }
        for i in range(6)
    ]
    return parse_arm(
        {
            "name": "bench_6xm430",
            "dh": "standard",
            "joints": joints,
            "description": "six XM430-W350 in a chain (bus benchmark)",
        }
    )


_SERVE = """
import pickle, sys
from armctl.dynamixel.virtual_bus import VirtualBus
arm, baudrate = pickle.load(sys.stdin.buffer)
with VirtualBus.from_arm(arm, baudrate=baudrate, emulate_byte_timing=True) as bus:
    print(bus.port, flush=True)
    sys.stdin.buffer.read()  # until the parent closes the pipe
"""


@contextlib.contextmanager
def served_in_subprocess(script: str, payload: object, what: str, stop_timeout: float = 5.0) -> Iterator[str]:
    """Run ``script`` (Python source that reads a pickled ``payload`` from stdin, prints a port and serves until
    stdin closes) in another process, so that it does not compete with the code being timed for this process's
    GIL; yields the port path it printed. ``what`` names it in the error when it does not start."""
    child = subprocess.Popen([sys.executable, "-c", script], stdin=subprocess.PIPE, stdout=subprocess.PIPE)
    try:
        assert child.stdin is not None and child.stdout is not None
        child.stdin.write(pickle.dumps(payload))
        child.stdin.flush()
        port = child.stdout.readline().decode().strip()
        if not port:
            raise RuntimeError(f"{what} did not start")
        yield port
    finally:
        if child.stdin:
            child.stdin.close()
        try:
            child.wait(timeout=stop_timeout)
        except subprocess.TimeoutExpired:  # pragma: no cover
            child.kill()


@contextlib.contextmanager
def bus_in_subprocess(arm: Arm, baudrate: int) -> Iterator[str]:
    """A virtual bus of ``arm``'s servos (byte timing emulated) served by another process; yields the port path."""
    with served_in_subprocess(_SERVE, (arm, baudrate), "the virtual bus process") as port:
        yield port


def benchmark_bus(
    arm: Arm | None = None, *, cycles: int = 2000, warmup: int = 200, baudrate: int = 1_000_000
) -> dict[str, Any]:
    """Time ``cycles`` control cycles of ``arm`` (default :func:`reference_arm`) on a virtual bus; see the module
    docstring for the keys of the returned (JSON-serialisable) dict."""
    from dynamixel_sdk import COMM_SUCCESS, GroupSyncRead, GroupSyncWrite

    from armctl.dynamixel.backend import DynamixelBackend
    from armctl.dynamixel.control_table import Item

    arm = arm or reference_arm()
    with bus_in_subprocess(arm, baudrate) as port:
        backend = DynamixelBackend(arm, port=port, baudrate=baudrate, calibration_file=False)
        with backend:
            smap = backend.servo_map
            gate = backend.safety_gate(0.001)  # cycles come ~1 ms apart, not waited: the gate must know
            amplitude = 0.2 * (arm.upper - arm.lower) / 2.0
            centre = (arm.upper + arm.lower) / 2.0
            g = arm.gripper
            grip = None if smap.gripper is None or g is None else (g.open + g.closed) / 2.0
            times = []
            for k in range(cycles + warmup):
                command = gate(centre + amplitude * math.sin(2 * math.pi * k / 400.0), grip)  # not timed
                t0 = time.perf_counter()
                backend.command_positions(command)
                backend.read_positions()
                if k >= warmup:
                    times.append(time.perf_counter() - t0)
                backend.wait(gate.dt)  # not timed: the gate's period between commands

            def send(command: GatedCommand) -> None:
                backend.command_positions(command)
                backend.wait(gate.dt)

            command = brake_to_rest(gate, grip, send)[-1]  # the checks timed below then all hold one pose
            # the same transactions through the bare SDK, on the same port
            link = backend.link
            ids, ticks = smap.goal_ticks(command.q, grip)
            writer = GroupSyncWrite(link.port, link.ph, backend.regs.address(Item.GOAL_POSITION), 4)
            for servo_id, tick in zip(ids, ticks.tolist()):
                writer.addParam(servo_id, list(tick.to_bytes(4, "little", signed=True)))
            reader = GroupSyncRead(link.port, link.ph, backend.regs.address(Item.PRESENT_POSITION), 4)
            for servo_id in smap.ids:
                reader.addParam(servo_id)
            sdk_times, failures = [], 0
            for k in range(cycles + warmup):
                t0 = time.perf_counter()
                writer.txPacket()
                if reader.txRxPacket() != COMM_SUCCESS:
                    failures += 1
                if k >= warmup:
                    sdk_times.append(time.perf_counter() - t0)
            software = _software_time(backend, command, cycles)
            retried = link.retried
    k = len(smap)
    nbytes = wire_bytes(k)
    wire_ms = nbytes * 10.0 / baudrate * 1000.0
    cycle = float(np.median(times)) * 1000.0
    sdk_cycle = float(np.median(sdk_times)) * 1000.0
    return {
        "arm": arm.name,
        "servos": k,
        "baudrate": baudrate,
        "cycles": cycles,
        "wire_bytes": nbytes,
        "wire_ms": wire_ms,
        "cycle_ms": cycle,
        "cycle_p99_ms": float(np.percentile(times, 99)) * 1000.0,
        "rate_hz": 1000.0 / cycle,
        "sdk_cycle_ms": sdk_cycle,
        "overhead_ms": cycle - sdk_cycle,
        "software_us": software * 1e6,
        "software_pct": 100.0 * software * 1000.0 / wire_ms,
        "retries": retried,
        "sdk_failures": failures,
    }


def brake_to_rest(
    gate: SafetyGate, gripper: float | None, send: Callable[[GatedCommand], object], timeout: float = 10.0
) -> list[GatedCommand]:
    """Bring ``gate``'s arm to rest: brake, within the gate's limits, to the point where the joints stop if they
    brake now, fixed once (a stopping point recomputed each tick lies ahead of the joints by their braking
    distance, which grows as they speed up to reach it: chased, it runs away to the limits). Each command goes to
    ``send``; returns them, the last at rest. ``timeout`` s of gate time without coming to rest is a RuntimeError."""
    rest = gate.stopping_point()
    commands: list[GatedCommand] = []
    while gate.moving:
        if len(commands) * gate.dt > timeout:
            raise RuntimeError(f"the arm did not come to rest at {rest.tolist()} within {timeout:g} s")
        commands.append(gate(rest, gripper))
        send(commands[-1])
    if not commands:  # already at rest: one command holding where the arm is
        commands.append(gate(rest, gripper))
        send(commands[-1])
    return commands


def _software_time(backend: DynamixelBackend, command: GatedCommand, cycles: int) -> float:
    """Median s per cycle of armctl's own work (no I/O): check, encode, decode, convert."""
    smap = backend.servo_map
    replies = {i: ((2048).to_bytes(4, "little", signed=True), 0) for i in smap.ids}
    samples, gate = [], backend.gate
    assert gate is not None  # the cycles above went through it
    for _ in range(cycles):
        command = gate(command.q, command.gripper)  # each command is taken once: a fresh one (not timed)
        t0 = time.perf_counter()
        q = backend._check_command(command)
        ids, ticks = smap.goal_ticks(q, command.gripper)
        backend._encode_goal(ids, ticks).makeParam()
        smap.positions(backend._decode_present(replies))
        samples.append(time.perf_counter() - t0)
    return float(np.median(samples))


def format_bus(rows: list[dict[str, Any]]) -> str:
    """The rows of :func:`benchmark_bus` as a text table with a one-line legend."""
    head = (
        "bus (virtual, byte timing emulated, bus in its own process): one cycle = Sync Write of Goal "
        "Position + Sync Read of Present Position; armctl's software time should stay under 10 % of the wire "
        "time"
    )
    return (
        head
        + "\n"
        + table(
            [
                "arm",
                "servos",
                "baud",
                "wire [B]",
                "wire [ms]",
                "cycle [ms]",
                "p99 [ms]",
                "rate [Hz]",
                "bare SDK [ms]",
                "armctl sw [us]",
                "sw / wire [%]",
            ],
            [
                [
                    r["arm"],
                    r["servos"],
                    r["baudrate"],
                    r["wire_bytes"],
                    r["wire_ms"],
                    r["cycle_ms"],
                    r["cycle_p99_ms"],
                    r["rate_hz"],
                    r["sdk_cycle_ms"],
                    r["software_us"],
                    r["software_pct"],
                ]
                for r in rows
            ],
        )
    )
