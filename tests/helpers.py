"""Code the tests share: where things are, the shipped arms, the installed ``armctl`` command, and comparisons.

Test modules import from here (never from ``conftest`` or from another test module); fixtures live in
``conftest.py``.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import IO, TYPE_CHECKING

import numpy as np

import armctl

if TYPE_CHECKING:
    from armctl.motion.trajectory import Trajectory

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = sorted((ROOT / "hardware_configs").glob("*.toml"))
CONFIG_IDS = [p.stem for p in CONFIGS]
DATA = ROOT / "tests" / "data"


def config(name: str) -> str:
    """The path of the shipped arm description ``hardware_configs/<name>.toml``, as a CLI argument."""
    return str(ROOT / "hardware_configs" / f"{name}.toml")


def load(name: str) -> armctl.Arm:
    """The shipped arm ``hardware_configs/<name>.toml``."""
    return armctl.load_arm(config(name))


def hand_moved(arm: armctl.Arm) -> str | None:
    """Why ``arm``'s own servos cannot hold it against gravity (a leader arm, moved by hand with torque off), or
    None for an arm they can drive: the twin's worst-case gravity torque per joint against the stall torque."""
    from armctl.dynamics.bodies import load_bounds

    gravity, _ = load_bounds(arm)
    for joint, torque in zip(arm.joints, gravity):
        if joint.servo is not None and torque > len(joint.servo.ids) * joint.servo.model.stall_torque:
            return (
                f"{arm.name}: {joint.name} needs up to {torque:.2f} N·m against gravity, its "
                f"{joint.servo.model.name} stalls at {joint.servo.model.stall_torque} N·m (a hand-moved leader)"
            )
    return None


# ---------------------------------------------------------------------------------- the installed command


def command_line() -> list[str]:
    """The console script installed beside this interpreter, as a user runs it."""
    script = Path(sys.executable).with_name("armctl")
    return [str(script)] if script.exists() else [shutil.which("armctl") or "armctl"]


def run_armctl(*args: str, cwd: Path = ROOT, timeout: float = 120.0) -> subprocess.CompletedProcess[str]:
    """Run ``armctl ARGS...`` to completion; stdout and stderr captured as text."""
    return subprocess.run([*command_line(), *args], capture_output=True, text=True, cwd=cwd, timeout=timeout)


def stderr_lines(stderr: str) -> list[str]:
    """The non-blank lines of a captured stderr."""
    return [line for line in stderr.splitlines() if line.strip()]


def assert_clean_error(result: subprocess.CompletedProcess[str], code: int, *words: str) -> None:
    """``result`` exited ``code`` with exactly one line on stderr, no traceback, containing every one of ``words``."""
    assert result.returncode == code, result
    assert "Traceback" not in result.stderr
    lines = stderr_lines(result.stderr)
    assert len(lines) == 1, result.stderr
    for word in words:
        assert word in lines[0], lines[0]


def readline(stream: IO[str], timeout: float = 60.0) -> str:
    """The next line of a subprocess's pipe (stripped), waiting at most ``timeout`` s for it."""
    box: list[str] = []
    reader = threading.Thread(target=lambda: box.append(stream.readline()), daemon=True)
    reader.start()
    reader.join(timeout)
    assert box, "no line within the timeout"
    return box[0].strip()


def start_sim_bus(*args: str, timeout: float = 60.0) -> tuple[subprocess.Popen[str], str]:
    """``armctl sim-bus ARGS`` in the background: the process and the port it printed once ready."""
    process = subprocess.Popen(
        [*command_line(), "sim-bus", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT
    )
    assert process.stdout is not None and process.stderr is not None
    port = readline(process.stdout, timeout)
    assert port.startswith("/dev/"), (port, process.stderr.read() if process.poll() is not None else "")
    return process, port


def stop_process(process: subprocess.Popen[str], timeout: float = 20.0) -> None:
    """Terminate ``process`` and wait for it; kill it if it does not end within ``timeout`` s."""
    if process.poll() is None:
        process.terminate()
        try:
            process.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(timeout=timeout)


def wait_until(predicate: Callable[[], object], what: str, timeout: float = 60.0, poll: float = 0.05) -> None:
    """Poll ``predicate`` until it is true; fail naming ``what`` after ``timeout`` s (never a fixed sleep)."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")
        time.sleep(poll)


def data_rows(path: Path) -> int:
    """How many sample rows a trajectory file being written holds so far (0 if it does not exist yet)."""
    if not path.exists():
        return 0
    return sum(1 for line in path.read_text().splitlines() if line[:1].isdigit())


# ------------------------------------------------------------------------------------------- comparisons


def align(recorded: Trajectory, replayed: Trajectory, resolution: float = 0.001) -> np.ndarray:
    """Per-sample joint error (rad) of ``replayed`` against ``recorded`` at the time shift that fits best.

    The shift is the approach plus the loop's latency, which need not be a whole number of ticks (samples are
    stamped when they are read), so it is searched at ``resolution`` s: on a 10 ms grid a joint moving at
    80 deg/s could show up to 0.4 deg of pure misalignment."""
    best = None
    for shift in np.arange(0.0, replayed.t[-1] - recorded.duration + 1e-9, resolution):
        at = recorded.t + shift
        q = np.column_stack([np.interp(at, replayed.t, replayed.q[:, j]) for j in range(replayed.q.shape[1])])
        err = np.abs(q - recorded.q).max(axis=1)
        if best is None or err.max() < best.max():
            best = err
    assert best is not None
    return best


# ------------------------------------------------------------------------------------- timing references

CONTROL_DT = 0.01  # s: the default control period (100 Hz)
ENCODER_TICK = 2.0 * np.pi / 4096  # rad: one tick of a 4096-tick X-series encoder


def assert_feasible(arm: armctl.Arm, trajectory: Trajectory, dt: float = CONTROL_DT) -> None:
    """Within ``arm``'s limits at every sample as the gate sees a stream of period ``dt`` s, as armctl's file
    check sees it, and passed unchanged by a dry run of the safety gate."""
    from armctl.edit.path_edit import gate_dry_run
    from armctl.motion.timing import arm_limits, tick_usage
    from armctl.motion.trajectory import limit_usage

    v, a = arm_limits(arm)
    assert tick_usage(trajectory.q, dt, v, a) <= 1.0 + 1e-6
    assert limit_usage(arm, trajectory) <= 1.0 + 1e-6
    assert np.all(trajectory.q >= arm.lower - 1e-12) and np.all(trajectory.q <= arm.upper + 1e-12)
    gate_dry_run(arm, trajectory, dt=dt)


# ----------------------------------------------------------------------------------------- a real terminal


class Tmux:
    """One detached tmux session on a private server, running ``command`` in a shell (110 × 30 characters)."""

    def __init__(self, name: str, command: str) -> None:
        self.socket = f"armctl-test-{name}-{time.monotonic_ns()}"
        self("new-session", "-d", "-s", "t", "-x", "110", "-y", "30", "-c", str(ROOT), command)

    def __call__(self, *args: str) -> str:
        return subprocess.run(
            ["tmux", "-L", self.socket, *args], check=True, capture_output=True, text=True, timeout=10
        ).stdout

    def screen(self) -> str:
        return self("capture-pane", "-p", "-t", "t")

    def keys(self, *keys: str) -> None:
        self("send-keys", "-t", "t", *keys)

    def wait_for(self, predicate: Callable[[str], object], what: str, timeout: float = 15.0) -> str:
        """The screen, once ``predicate(screen)`` holds; fails after ``timeout`` s showing the screen."""
        deadline = time.monotonic() + timeout
        while True:
            screen = self.screen()
            if predicate(screen):
                return screen
            if time.monotonic() > deadline:
                raise AssertionError(f"timed out waiting for {what}; the screen shows:\n{screen}")
            time.sleep(0.05)

    def close(self) -> None:
        subprocess.run(["tmux", "-L", self.socket, "kill-server"], capture_output=True, timeout=10)


def readout_tool_mm(screen: str) -> np.ndarray | None:
    """The tool position (mm) that ``armctl teleop``'s readout shows on ``screen``, or None."""
    m = re.search(r"tool \[mm\]\s+x\s+([-+]\d+\.\d)\s+y\s+([-+]\d+\.\d)\s+z\s+([-+]\d+\.\d)", screen)
    return None if m is None else np.array([float(v) for v in m.groups()])


def readout_idle_at(screen: str) -> np.ndarray | None:
    """The tool position (mm) when the teleop readout on ``screen`` shows the arm idle, else None."""
    lines = screen.splitlines()
    return readout_tool_mm(screen) if "idle" in lines and "moving" not in screen else None


def read_png(path: Path) -> np.ndarray:
    """Minimal decoder for what :func:`armctl.twin.render.write_png` writes (8-bit RGB, filter 0): (H, W, 3)."""
    import zlib

    blob = path.read_bytes()
    assert blob[:8] == b"\x89PNG\r\n\x1a\n"
    pos, idat, size = 8, b"", None
    while pos < len(blob):
        length = int.from_bytes(blob[pos : pos + 4], "big")
        kind, body = blob[pos + 4 : pos + 8], blob[pos + 8 : pos + 8 + length]
        assert zlib.crc32(kind + body) == int.from_bytes(blob[pos + 8 + length : pos + 12 + length], "big")
        if kind == b"IHDR":
            size = (int.from_bytes(body[:4], "big"), int.from_bytes(body[4:8], "big"))
            assert body[8:10] == b"\x08\x02"
        elif kind == b"IDAT":
            idat += body
        pos += 12 + length
    assert size is not None, "no IHDR chunk"
    w, h = size
    rows = np.frombuffer(zlib.decompress(idat), dtype=np.uint8).reshape(h, 1 + 3 * w)
    assert np.all(rows[:, 0] == 0)
    return rows[:, 1:].reshape(h, w, 3)


# ------------------------------------------------------------------------------- a hand moving the limp arm
# (``armctl sim-bus --hand FILE`` and ``VirtualBus(..., hand=...)``: the file is the reference, read at the time
# the servos were, known within the interval the read took)

PRESENT_VELOCITY = 128  # X-series control table: Present Velocity (4 bytes), then Present Position (4 bytes)
PRESENT_POSITION = 132
TORQUE_ENABLE, GOAL_POSITION = 64, 116
VELOCITY_UNIT = 0.229 * 4096 / 60.0  # ticks/s per Present Velocity unit (0.229 rev/min)


def sweep(arm: armctl.Arm, duration: float = 2.0, rate: float = 100.0, amplitude_deg: float = 20.0) -> Trajectory:
    """Every joint swinging ±``amplitude_deg`` about the middle of its range once over ``duration`` s (peak
    63 deg/s for the defaults), joint k with phase k, and the gripper from closed to open."""
    t = np.arange(0.0, duration + 1e-9, 1.0 / rate)
    mid = np.array([0.5 * (j.lower + j.upper) for j in arm.joints])
    phase = np.arange(arm.n)
    q = mid + np.radians(amplitude_deg) * np.sin(2 * np.pi * t[:, None] / duration + phase)
    g = arm.gripper
    gripper = None if g is None else g.closed + (g.open - g.closed) * 0.5 * (1 - np.cos(np.pi * t / duration))
    return armctl.Trajectory(t, q, gripper)


def reference_servos(arm: armctl.Arm) -> dict[int, tuple[int, float, float]]:
    """{servo id: (column of the file, zero tick, ticks per rad)} from the config: a joint's primary turns with its
    direction, its secondary with secondary_direction, the gripper's with its own (XM/XL430: 4096 ticks a turn)."""
    out: dict[int, tuple[int, float, float]] = {}
    scale = 4096 / (2 * np.pi)
    for k, joint in enumerate(arm.joints):
        s = joint.servo
        assert s is not None
        out[s.id] = (k, s.zero_tick, s.direction * scale)
        if s.secondary_id is not None:
            out[s.secondary_id] = (k, s.secondary_zero_tick, s.secondary_direction * scale)
    if arm.gripper is not None and arm.gripper.servo is not None:
        out[arm.gripper.servo.id] = (arm.n, arm.gripper.servo.zero_tick, arm.gripper.servo.direction * scale)
    return out


def file_columns(trajectory: Trajectory) -> np.ndarray:
    return trajectory.q if trajectory.gripper is None else np.column_stack([trajectory.q, trajectory.gripper])


def expected_range(
    trajectory: Trajectory, column: int, zero: float, scale: float, t_from: float, t_to: float
) -> tuple[float, float, float, float]:
    """(lowest, highest tick, lowest, highest ticks/s) the file gives over file times [t_from, t_to] (clamped to
    the file: before the start the hand is at rest at the first sample, after the end at the last)."""
    t, v = trajectory.t, file_columns(trajectory)[:, column]
    lo_t, hi_t = max(t_from, t[0]), min(max(t_to, t[0]), t[-1])
    inside = t[(t > lo_t) & (t < hi_t)]
    at = np.concatenate([[lo_t, hi_t], inside])
    ticks = zero + scale * np.interp(at, t, v)
    slopes = np.diff(v) / np.diff(t) * scale
    first = int(np.clip(np.searchsorted(t, lo_t, side="right") - 1, 0, len(t) - 2))
    last = int(np.clip(np.searchsorted(t, hi_t, side="left") - 1, 0, len(t) - 2))
    rates = list(slopes[first : last + 1])
    if t_to >= t[-1] or t_from <= t[0]:
        rates.append(0.0)  # not started yet, or held at the end
    return float(ticks.min()), float(ticks.max()), float(min(rates)), float(max(rates))


class SdkReader:
    """Present Velocity and Position of every servo in one Sync Read through dynamixel-sdk, with the client's
    clock just before the packet goes out and just after the answer came."""

    def __init__(self, port: str, ids: list[int]) -> None:
        from dynamixel_sdk import GroupSyncRead, PacketHandler, PortHandler

        self.port = PortHandler(port)
        assert self.port.openPort() and self.port.setBaudRate(1_000_000)
        self.packets = PacketHandler(2.0)
        self.group = GroupSyncRead(self.port, self.packets, PRESENT_VELOCITY, 8)
        self.ids = ids
        for i in ids:
            assert self.group.addParam(i)

    def read(self, attempts: int = 5) -> tuple[float, float, dict[int, tuple[int, int]]]:
        """(t before, t after, {id: (position tick, velocity units)}). A busy machine can hold the bus up past the
        SDK's timeout: then the read is sent again, and ``before`` stays the first attempt's (whatever answer
        comes, even a late one to that attempt, was sampled after it)."""
        before = time.monotonic()
        for attempt in range(attempts):
            comm = self.group.txRxPacket()
            if comm == 0:
                break
            assert attempt < attempts - 1, self.packets.getTxRxResult(comm)
            time.sleep(0.05)
        after = time.monotonic()
        out = {}
        for i in self.ids:
            pos = self.group.getData(i, PRESENT_POSITION, 4)
            vel = self.group.getData(i, PRESENT_VELOCITY, 4)
            out[i] = (pos - (1 << 32) if pos >= 1 << 31 else pos, vel - (1 << 32) if vel >= 1 << 31 else vel)
        return before, after, out

    def ping(self, servo_id: int, attempts: int = 5) -> None:
        """Ping ``servo_id`` until it answers (at most ``attempts`` times)."""
        for attempt in range(attempts):
            _, comm, _ = self.packets.ping(self.port, servo_id)
            if comm == 0:
                return
            assert attempt < attempts - 1, self.packets.getTxRxResult(comm)
            time.sleep(0.05)

    def write(self, servo_id: int, address: int, value: int, size: int, attempts: int = 5) -> None:
        """Write ``value`` (``size`` bytes: 1 or 4) until the servo acknowledges it without error."""
        write = self.packets.write1ByteTxRx if size == 1 else self.packets.write4ByteTxRx
        for attempt in range(attempts):
            comm, error = write(self.port, servo_id, address, value)
            if comm == 0:
                assert error == 0, (servo_id, address, error)
                return
            assert attempt < attempts - 1, self.packets.getTxRxResult(comm)
            time.sleep(0.05)

    def close(self) -> None:
        self.port.closePort()


def check_reads(
    trajectory: Trajectory,
    arm: armctl.Arm,
    reads: list[tuple[float, float, dict[int, tuple[int, int]]]],
    t0: tuple[float, float],
) -> None:
    """Every read matches the file at the hand's time, known to lie in [before - latest start, after - earliest
    start] (``t0``: the interval the hand's start lies in), within one tick (one velocity unit)."""
    servos = reference_servos(arm)
    for before, after, values in reads:
        s_from = trajectory.t[0] + before - t0[1]
        s_to = trajectory.t[0] + after - t0[0]
        for sid, (tick, vel) in values.items():
            column, zero, scale = servos[sid]
            lo, hi, vlo, vhi = expected_range(trajectory, column, zero, scale, s_from, s_to)
            assert lo - 1.0 <= tick <= hi + 1.0, (sid, tick, lo, hi, s_from, s_to)
            assert vlo / VELOCITY_UNIT - 1.0 <= vel <= vhi / VELOCITY_UNIT + 1.0, (sid, vel, vlo, vhi, s_from, s_to)


def best_shift(recorded: Trajectory, replayed: Trajectory, resolution: float = 0.001) -> float:
    """The time shift (s) of ``replayed`` against ``recorded`` that :func:`align` finds best."""
    best, shift = None, 0.0
    for s in np.arange(0.0, replayed.t[-1] - recorded.duration + 1e-9, resolution):
        at = recorded.t + s
        q = np.column_stack([np.interp(at, replayed.t, replayed.q[:, j]) for j in range(replayed.q.shape[1])])
        err = float(np.abs(q - recorded.q).max())
        if best is None or err < best:
            best, shift = err, float(s)
    return shift


def path_distance(recorded: Trajectory, replayed: Trajectory, step: float = 1e-4) -> float:
    """How far (rad, the largest joint) the joint path of ``replayed`` and that of ``recorded`` lie from each
    other *in space*, whatever the timing: of the replayed samples those within ``recorded``'s duration after
    the best time shift (:func:`best_shift`; the approach before and the settling after are not the file's),
    the largest distance of a sample of either path from the other path (polylines resampled every ``step`` rad
    at most). A replay that a busy machine made late by a few ticks and then caught up (a timing that varies)
    follows the same path: ``align``'s one shift would count that as error, this does not."""
    shift = best_shift(recorded, replayed)
    inside = (replayed.t >= replayed.t[0] + shift - 1e-9) & (replayed.t <= shift + recorded.t[-1] + 1e-9)
    played = replayed.q[inside]

    def dense(q: np.ndarray) -> np.ndarray:
        pieces = [q[:1]]
        for a, b in zip(q[:-1], q[1:]):
            k = max(1, int(np.ceil(np.abs(b - a).max() / step)))
            pieces.append(a + np.outer(np.arange(1, k + 1) / k, b - a))
        return np.vstack(pieces)

    def one_way(points: np.ndarray, path: np.ndarray) -> float:
        return max(float(np.abs(path - p).max(axis=1).min()) for p in points)

    return max(one_way(recorded.q, dense(played)), one_way(played, dense(recorded.q)))


# ---------------------------------------------------------------------------------- follow: a scripted leader


class ScriptedLeader(armctl.Backend):
    """A leader arm moved by a script, not by a hand: ``motion(t)`` → (joints (n,) rad, gripper rad or None) at
    its own simulated clock ``t`` s (advanced by :meth:`wait`). It takes no commands. ``fail(ticks)`` makes the
    next that many reads raise BackendError (``ticks=None``: every read from now on: a lost leader)."""

    def __init__(self, arm: armctl.Arm, motion: Callable[[float], tuple[np.ndarray, float | None]]) -> None:
        self.arm, self.motion = arm, motion
        self.t = 0.0
        self.reads = 0
        self._failures: int | None = 0

    def fail(self, ticks: int | None) -> None:
        self._failures = ticks

    def connect(self) -> None:
        pass

    def close(self) -> None:
        pass

    def read_positions(self) -> np.ndarray:
        if self._failures is None or self._failures > 0:
            if self._failures is not None:
                self._failures -= 1
            raise armctl.BackendError(f"{self.arm.name}: no answer (scripted failure)")
        self.reads += 1
        self._measured_at = self.t
        return np.asarray(self.motion(self.t)[0], dtype=float)

    def read_gripper(self) -> float | None:
        return self.motion(self.t)[1]

    def command_positions(self, command: object) -> None:
        raise AssertionError("a leader takes no commands")

    def set_torque(self, on: bool) -> None:
        pass

    def now(self) -> float:
        return self.t

    def wait(self, dt: float) -> None:
        self.t += dt
