"""Continuous teleop (issue 13, item 5): a held key — auto-repeat, as a terminal sends it — moves the tool at the
set speed, letting go stops it within the release timeout and the ramp down, another key turns it smoothly, and
it stops, saying why once, at a joint limit, the edge of the reach and the table. Driven on the twin with a fake
clock (the key times are the clock's, never the wall's); what the tool did is measured from the commands the gate
sent (FK) and from the twin's joints."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator

import numpy as np
import pytest

from armctl.motion.backend import make_backend
from armctl.motion.cartesian_jog import RAMP_TIME
from armctl.motion.collision import capsules, link_radius, outside
from armctl.motion.controller import Controller
from armctl.motion.teleop import FIRST_RELEASE, REPEAT_RELEASE, Mode, Teleop
from armctl.transforms import rotation_angle
from tests.helpers import load

TILTED = np.radians([30.0, 10.0, -30.0, 20.0, 40.0, -10.0])  # wx250s, away from the wrist's singularity
LOW = np.radians([0.0, 20.0, 0.0, 0.0, 60.0, 0.0])  # wx250s, the tool 87 mm above the table, its links 62 mm
REPEAT = 0.03  # s between auto-repeats (33 Hz)
MM, DEG = 1e-3, math.radians(1.0)


class Session:
    """A Teleop on a fresh twin with a fake clock; every command the gate sent is kept (``sent``, (k, n) rad)."""

    def __init__(self, name: str, q: np.ndarray | None) -> None:
        self.backend = make_backend(load(name), "sim")
        self.backend.connect()
        if q is not None:
            self.backend.place(q)
        self.now = 0.0
        self.last_key = 0.0  # clock time (s) of the last key pressed by run()
        self.teleop = Teleop(Controller(self.backend), clock=lambda: self.now)
        self.c = self.teleop.controller
        self.arm = self.c.arm
        self.sent: list[np.ndarray] = []
        self.ticks = 0
        self.messages: list[str] = []
        command, tick = self.backend.command_positions, self.c.tick

        def counted_tick(q, gripper=None):
            self.ticks += 1
            return tick(q, gripper=gripper)

        self.backend.command_positions = lambda cmd: self.sent.append(np.array(cmd.q)) or command(cmd)  # type: ignore[method-assign]
        self.c.tick = counted_tick  # type: ignore[method-assign]

    def run(self, seconds: float, key: str | None = None) -> None:
        """Tick for ``seconds`` on the fake clock, ``key`` arriving every :data:`REPEAT` s (from now)."""
        next_key = self.now
        for _ in range(int(round(seconds / self.c.dt))):
            if key is not None and self.now >= next_key - 1e-9:
                self.teleop.press(key)
                self.last_key = self.now
                next_key += REPEAT
            self.teleop.update()
            self.now += self.c.dt
            if not self.messages or self.messages[-1] != self.teleop.message:
                self.messages.append(self.teleop.message)

    def settle(self, max_seconds: float = 5.0) -> None:
        for _ in range(int(max_seconds / self.c.dt)):
            if not self.teleop.busy:
                return
            self.run(self.c.dt)
        raise AssertionError(f"still busy after {max_seconds} s: {self.teleop.message}")

    def tool(self) -> np.ndarray:
        """The commanded tool poses (k, 4, 4)."""
        return self.arm.fk(np.array(self.sent))


@pytest.fixture
def session() -> Iterator[Callable[..., Session]]:
    made: list[Session] = []

    def make(name: str = "wx250s", q: np.ndarray | None = TILTED) -> Session:
        made.append(Session(name, q))
        return made[-1]

    yield make
    for s in made:
        s.backend.close()


def speed_along(poses: np.ndarray, dt: float) -> np.ndarray:
    """The tool point's velocity (k − 1, 3) m/s between successive poses (k, 4, 4)."""
    return np.diff(poses[:, :3, 3], axis=0) / dt


@pytest.mark.parametrize(("key", "axis", "sign"), [("w", 0, 1), ("a", 1, 1), ("f", 2, -1)])
def test_a_held_key_moves_the_tool_at_the_set_speed_along_its_axis(session, key: str, axis: int, sign: int) -> None:
    s = session()
    s.run(1.5, key)
    T = s.tool()
    v = speed_along(T, s.c.dt)
    steady = v[int(0.5 / s.c.dt) : int(1.4 / s.c.dt)]
    expected = np.zeros(3)
    expected[axis] = sign * s.teleop.speed_m_s
    assert s.teleop.speed_m_s == pytest.approx(0.020)
    assert np.abs(steady - expected).max() < 0.02 * s.teleop.speed_m_s  # 2 % of 20 mm/s, every tick
    off_axis = np.delete(T[:, :3, 3] - T[0, :3, 3], axis, axis=1)
    assert np.abs(off_axis).max() < 0.1 * MM
    assert max(rotation_angle(R @ T[0, :3, :3].T) for R in T[:, :3, :3]) < 0.05 * DEG
    assert s.teleop.busy and "moving" not in s.teleop.message


def test_letting_go_stops_the_tool_within_the_release_timeout_and_the_ramp(session) -> None:
    s = session()
    s.run(1.0, "w")
    at_last = s.tool()[int(round(s.last_key / s.c.dt)), 0, 3]  # the command sent on the last key's tick
    s.settle()
    after = s.tool()[-1, 0, 3] - at_last
    v = s.teleop.speed_m_s
    # on at full speed until the release timeout, then the ramp down's v·T/2 (within a tick or two: the release is
    # seen on a tick, and the joints trail the target by one)
    expected = v * (REPEAT_RELEASE + RAMP_TIME / 2.0)
    assert abs(after - expected) <= 2 * v * s.c.dt + 0.1 * MM, (after, expected)
    assert "+x 20 mm/s (base): done, moved" in s.teleop.message
    assert np.all(s.c.gate.velocity == 0.0)
    measured = s.arm.fk(s.c.q)[:3, 3]
    assert np.linalg.norm(measured - s.tool()[-1, :3, 3]) < 0.2 * MM  # the twin got there too


def test_a_single_press_moves_for_the_first_release_timeout_then_stops(session) -> None:
    s = session()
    s.teleop.press("r")
    s.run(FIRST_RELEASE + 0.5)
    s.settle()
    moved = s.tool()[-1, :3, 3] - s.tool()[0, :3, 3]
    v = s.teleop.speed_m_s
    # the first release timeout outlasts the terminal's repeat delay: a tap moves v × 0.75 s (the ramp up loses
    # v·T/2, the ramp down gives it back)
    assert moved[2] == pytest.approx(v * FIRST_RELEASE, abs=v * 2 * s.c.dt + 0.2 * MM)
    assert np.abs(moved[:2]).max() < 0.1 * MM


def test_another_key_turns_the_motion_without_a_jump(session) -> None:
    s = session()
    s.run(1.0, "w")
    s.run(1.0, "a")
    v = speed_along(s.tool(), s.c.dt)
    a = np.linalg.norm(np.diff(v, axis=0), axis=1) / s.c.dt
    # the tool's velocity turns from +x to +y at the ramp's acceleration (speed / RAMP_TIME; the joints' tracking
    # adds up to ~20 %), a jump would be speed / dt, 20 times that
    assert a.max() <= 1.5 * s.teleop.speed_m_s / RAMP_TIME, a.max()
    assert np.abs(v[-10:] - [0.0, s.teleop.speed_m_s, 0.0]).max() < 0.02 * s.teleop.speed_m_s
    Q = np.array(s.sent)
    qv = np.diff(Q, axis=0) / s.c.dt
    assert np.all(np.abs(np.diff(qv, axis=0)) / s.c.dt <= s.arm.max_acceleration + 1e-6)


def test_a_turn_key_turns_the_tool_at_the_set_speed_about_its_point(session) -> None:
    s = session()
    s.run(1.5, "o")  # +yaw, base frame
    T = s.tool()
    k0, k1 = int(0.5 / s.c.dt), int(1.4 / s.c.dt)
    turned = rotation_angle(T[k1, :3, :3] @ T[k0, :3, :3].T)
    assert turned / ((k1 - k0) * s.c.dt) == pytest.approx(s.teleop.speed_rad_s, rel=0.02)
    assert np.linalg.norm(T[:, :3, 3] - T[0, :3, 3], axis=1).max() < 0.1 * MM


def test_the_om_x_pitch_key_turns_its_planar_wrist_continuously(session) -> None:
    s = session("open_manipulator_x", None)
    s.run(1.0, "i")
    s.settle()
    q0, q1 = s.sent[0], s.sent[-1]
    turned = math.degrees((q1[1] + q1[2] + q1[3]) - (q0[1] + q0[2] + q0[3]))
    # 10 deg/s from the first key to the last one's release timeout (the ramps' halves cancel)
    assert turned == pytest.approx(10.0 * (s.last_key + REPEAT_RELEASE), abs=0.3)
    assert np.linalg.norm(s.arm.fk(q1)[:3, 3] - s.arm.fk(q0)[:3, 3]) < 0.2 * MM


def test_at_a_joint_limit_the_tool_stops_and_says_so_once(session) -> None:
    arm = load("wx250s")
    start = TILTED.copy()
    start[5] = arm.upper[5] - math.radians(3.0)  # wrist_rotate 3 deg from its limit
    s = session(q=start)
    s.teleop.press("t")  # tool frame: +roll turns wrist_rotate alone
    s.run(1.5, "u")
    stops = [m for m in s.messages if "stopped at" in m]
    assert len(stops) == 1 and "a joint limit (wrist_rotate" in stops[0], s.messages
    s.settle()
    Q = np.array(s.sent)
    assert np.all(arm.within_limits(Q))
    assert Q[-1, 5] == pytest.approx(arm.upper[5], abs=math.radians(0.2))
    assert "stopped at a joint limit" in s.teleop.message and "turned" in s.teleop.message


def test_at_the_edge_of_the_reach_the_tool_stops_and_says_why(session) -> None:
    s = session(q=None)  # home: straight up is 156 mm to the top of the reach
    s.teleop.press("+")  # 50 mm/s
    s.run(4.0, "r")
    assert "+z 50 mm/s (base) stopped at" in s.teleop.message
    assert "reach" in s.teleop.message or "singularity" in s.teleop.message, s.teleop.message
    assert sum("stopped at" in m for m in s.messages) == 1, s.messages
    s.run(0.5)
    s.settle()
    T = s.tool()
    assert T[-1, 2, 3] - T[0, 2, 3] > 0.12  # it went most of the way
    assert np.all(np.abs(np.diff(np.array(s.sent), axis=0)) <= s.arm.max_velocity * s.c.dt + 1e-12)


def test_over_the_table_the_tool_stops_above_it(session) -> None:
    s = session(q=LOW)
    s.teleop.press("+")  # 50 mm/s
    s.run(3.0, "f")
    assert "-z 50 mm/s (base) stopped at the edge of the workspace (" in s.teleop.message
    assert "into the table" in s.teleop.message
    s.run(0.5)
    s.settle()
    Q = np.array(s.sent)
    assert not outside(s.arm, Q).any()
    lowest = min(p[:, 2].min() for p in capsules(s.arm, Q[-1])[1:]) - link_radius(s.arm)
    assert 0.0 <= lowest < 2 * MM  # stopped on the table's edge, not short of it
    assert np.linalg.norm(s.tool()[-1, :2, 3] - s.tool()[0, :2, 3]) < 0.1 * MM


def test_every_command_goes_through_the_gate_and_stays_in_the_limits(session) -> None:
    s = session()
    s.run(0.5, "w")
    s.teleop.press("c")  # the gripper closes while the tool moves
    s.run(0.5, "d")
    s.run(0.3)
    s.teleop.press("space")
    s.run(0.2, "r")
    s.teleop.press("q")
    assert s.teleop.done and not s.teleop.busy
    assert len(s.sent) == s.ticks > 100
    Q = np.array(s.sent)
    assert np.all(s.arm.within_limits(Q))
    assert np.all(np.abs(np.diff(Q, axis=0)) <= s.arm.max_velocity * s.c.dt + 1e-12)


def test_m_toggles_step_mode_but_not_while_moving(session) -> None:
    s = session()
    assert s.teleop.mode is Mode.CONTINUOUS
    s.run(0.2, "w")
    s.teleop.press("m")
    assert s.teleop.mode is Mode.CONTINUOUS and "ignored: busy" in s.teleop.message
    s.settle()
    s.teleop.press("m")
    assert s.teleop.mode is Mode.STEP and "step mode: 10 mm / 5 deg" in s.teleop.message
    x0 = s.c.pose()[0, 3]
    s.teleop.press("w")
    s.settle()
    assert s.c.pose()[0, 3] - x0 == pytest.approx(0.010, abs=1 * MM)
    assert "+x 10 mm (base): done" in s.teleop.message


def test_at_a_prismatic_joints_limit_the_stop_names_it_in_mm(session) -> None:
    """The rail's carriage 10 mm short of its 1000 mm end, +x held: it stops there, saying so in mm."""
    s = session("linear_rail", q=np.array([0.99]))
    s.run(1.5, "w")
    stops = [m for m in s.messages if "stopped at" in m]
    assert stops and stops[0] == "+x 20 mm/s (base) stopped at a joint limit (carriage at 1000.0 mm)", s.messages
    s.settle()
    assert np.all(s.arm.within_limits(np.array(s.sent)))
