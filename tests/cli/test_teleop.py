"""Keyboard teleoperation: the :class:`Teleop` logic on the twin, and ``armctl teleop`` in a real terminal (tmux).

The logic tests drive :class:`armctl.motion.teleop.Teleop` key by key on the MuJoCo backend and measure where the tool
went. The terminal tests run the installed command inside a detached tmux session, type with ``send-keys`` and
read the screen with ``capture-pane``, polling with a timeout (never a fixed sleep).
"""

from __future__ import annotations

import math
import subprocess
import time
from collections.abc import Callable, Iterator

import numpy as np
import pytest

from armctl.cli.teleop_cmd import decode_keys, readout
from armctl.motion.backend import make_backend
from armctl.motion.controller import Controller
from armctl.motion.teleop import STEP_LADDER, Frame, Mode, Teleop
from armctl.transforms import rotation_angle, rpy_to_matrix
from tests.helpers import ROOT, Tmux, assert_clean_error, command_line, load, readout_idle_at
from tests.helpers import run_armctl as run

WX = str(ROOT / "hardware_configs" / "wx250s.toml")
TILTED = np.radians([30.0, 10.0, -30.0, 20.0, 40.0, -10.0])  # wx250s, tool frame well away from the base's
MM, DEG = 1e-3, math.radians(1.0)


@pytest.fixture
def session(request: pytest.FixtureRequest) -> Iterator[Callable[..., Teleop]]:
    """``make(name, q=None)``: a Teleop on a fresh twin of ``name``, placed at rest at ``q`` if given."""
    backends = []

    def make(name: str = "wx250s", q: np.ndarray | None = None) -> Teleop:
        backend = make_backend(load(name), "sim")
        backend.connect()
        backends.append(backend)
        if q is not None:
            backend.place(q)
        return Teleop(Controller(backend), mode=Mode.STEP)

    yield make
    for backend in backends:
        backend.close()


def settle(teleop: Teleop, max_seconds: float = 10.0) -> None:
    """Tick until the running motion has finished (and settled)."""
    for _ in range(int(max_seconds / teleop.controller.dt)):
        if not teleop.busy:
            return
        teleop.update()
    raise AssertionError(f"still busy after {max_seconds} s: {teleop.message}")


def press(teleop: Teleop, *keys: str) -> None:
    for key in keys:
        teleop.press(key)
        settle(teleop)


# ------------------------------------------------------------------------------------------ steps


@pytest.mark.parametrize(
    ("key", "axis", "sign"),
    [
        ("w", 0, 1),
        ("s", 0, -1),
        ("a", 1, 1),
        ("d", 1, -1),
        ("r", 2, 1),
        ("f", 2, -1),
        ("up", 0, 1),
        ("pagedown", 2, -1),
    ],
)
def test_a_key_steps_the_tool_along_its_base_axis(session, key: str, axis: int, sign: int) -> None:
    teleop = session(q=TILTED)
    T0 = teleop.controller.pose()
    press(teleop, key)
    T1 = teleop.controller.pose()
    expected = np.zeros(3)
    expected[axis] = sign * teleop.step_m
    assert teleop.step_m == pytest.approx(0.010)
    assert np.linalg.norm(T1[:3, 3] - T0[:3, 3] - expected) < 1 * MM, teleop.message
    assert rotation_angle(T1[:3, :3] @ T0[:3, :3].T) < 0.5 * DEG
    assert "done" in teleop.message and not teleop.busy


def test_in_the_tool_frame_a_key_steps_along_the_tool_axes(session) -> None:
    teleop = session(q=TILTED)
    press(teleop, "t")
    assert teleop.frame is Frame.TOOL
    for key, column in (("w", 0), ("a", 1), ("f", 2)):
        T0 = teleop.controller.pose()
        press(teleop, key)
        T1 = teleop.controller.pose()
        sign = -1.0 if key == "f" else 1.0
        expected = sign * teleop.step_m * T0[:3, column]
        assert np.linalg.norm(T1[:3, 3] - T0[:3, 3] - expected) < 1 * MM, (key, teleop.message)
    press(teleop, "t")
    assert teleop.frame is Frame.BASE


@pytest.mark.parametrize("frame", ["base", "tool"])
def test_a_turn_key_turns_the_tool_about_the_frames_axis_in_place(session, frame: str) -> None:
    teleop = session(q=TILTED)
    if frame == "tool":
        press(teleop, "t")
    for key, rpy in (("u", [1, 0, 0]), ("k", [0, -1, 0]), ("o", [0, 0, 1])):
        T0 = teleop.controller.pose()
        press(teleop, key)
        T1 = teleop.controller.pose()
        turn = rpy_to_matrix(np.array(rpy) * teleop.step_rad)
        expected = T0[:3, :3] @ turn if frame == "tool" else turn @ T0[:3, :3]
        assert np.linalg.norm(T1[:3, 3] - T0[:3, 3]) < 1 * MM, (key, teleop.message)
        assert rotation_angle(T1[:3, :3] @ expected.T) < 0.5 * DEG, (key, teleop.message)


def test_steps_from_the_last_goal_do_not_accumulate_settling_error(session) -> None:
    teleop = session(q=TILTED)
    press(teleop, "-")  # 5 mm
    T0 = teleop.controller.pose()
    press(teleop, *"wwwwwwwwww")
    assert "done" in teleop.message
    moved = teleop.controller.pose()[:3, 3] - T0[:3, 3]
    # each step settles ~0.1 mm short; starting each from the last goal keeps the total as close as one step
    assert np.linalg.norm(moved - [10 * teleop.step_m, 0, 0]) < 0.5 * MM


# -------------------------------------------------------------------------------------- step size


def test_step_size_moves_along_the_ladder_and_stops_at_its_ends(session) -> None:
    teleop = session(q=TILTED)
    mm, deg = teleop.status().step_mm, teleop.status().step_deg
    assert (mm, deg) == (10.0, 5.0)
    press(teleop, "+")
    assert teleop.status().step_mm == 20.0 and "20 mm" in teleop.message
    for _ in range(len(STEP_LADDER)):
        press(teleop, "=")
    assert (teleop.status().step_mm, teleop.status().step_deg) == STEP_LADDER[-1]
    assert "largest" in teleop.message
    for _ in range(len(STEP_LADDER) + 1):
        press(teleop, "-")
    assert (teleop.status().step_mm, teleop.status().step_deg) == STEP_LADDER[0]
    assert "smallest" in teleop.message
    press(teleop, "+", "+")  # 5 mm: a step now moves by the new size
    T0 = teleop.controller.pose()
    press(teleop, "r")
    assert np.linalg.norm(teleop.controller.pose()[:3, 3] - T0[:3, 3] - [0, 0, 0.005]) < 1 * MM


# ---------------------------------------------------------------------------------- home, gripper


def test_home_returns_the_joints_to_the_home_pose(session) -> None:
    teleop = session(q=TILTED)
    press(teleop, "w", "i", "h")
    arm = teleop.arm
    assert np.max(np.abs(teleop.controller.q - arm.home)) < math.radians(0.1), teleop.message
    assert teleop.message == "home: done"


def test_gripper_keys_close_and_open_it_through_the_gate(session) -> None:
    teleop = session()
    g = teleop.arm.gripper
    assert g is not None
    teleop.press("c")
    for _ in range(150):
        teleop.update()
    assert teleop.status().gripper_deg == pytest.approx(math.degrees(g.closed), abs=2.0)
    teleop.press("v")
    for _ in range(150):
        teleop.update()
    assert teleop.status().gripper_deg == pytest.approx(math.degrees(g.open), abs=2.0)
    without = session("planar_2link")
    assert without.arm.gripper is None
    without.press("c")
    assert "no gripper" in without.message


# ----------------------------------------------------------------------------- refusals and stops


@pytest.mark.parametrize(("name", "q_deg"), [("wx250s", [0, 70, -70, 0, 0, 0]), ("planar_2link", None)])
def test_an_unreachable_step_leaves_the_arm_and_says_why(session, name: str, q_deg: list[float] | None) -> None:
    teleop = session(name, None if q_deg is None else np.radians(q_deg))
    q0 = teleop.controller.q
    teleop.press("w")
    assert not teleop.busy
    assert "refused" in teleop.message and "not moving" in teleop.message
    assert "reachable" in teleop.message, teleop.message
    for _ in range(50):
        teleop.update()
    assert np.max(np.abs(teleop.controller.q - q0)) < math.radians(0.01)


def test_motion_keys_are_ignored_while_a_step_runs(session) -> None:
    teleop = session(q=TILTED)
    T0 = teleop.controller.pose()
    teleop.press("w")
    teleop.update()
    teleop.press("w")
    assert "ignored: busy" in teleop.message
    settle(teleop)
    assert np.linalg.norm(teleop.controller.pose()[:3, 3] - T0[:3, 3] - [teleop.step_m, 0, 0]) < 1 * MM


def test_space_stops_a_step_and_quit_stops_and_ends(session) -> None:
    teleop = session(q=TILTED)
    press(teleop, *"++")  # 50 mm
    T0 = teleop.controller.pose()
    teleop.press("w")
    for _ in range(10):
        teleop.update()
    teleop.press("space")
    assert not teleop.busy and "stopped" in teleop.message
    assert np.all(teleop.controller.gate.velocity == 0.0)
    # the command it holds (the measured arm may still lag it by its tracking error, 0.05 deg after braking a
    # time-optimal step): the arm settles there and stays
    held = teleop.controller.gate.stopping_point()
    for _ in range(50):
        teleop.update()
    assert np.array_equal(teleop.controller.gate.stopping_point(), held)
    assert np.max(np.abs(teleop.controller.q - held)) < math.radians(0.05)
    assert 0 < teleop.controller.pose()[0, 3] - T0[0, 3] < 0.05
    teleop.press("w")
    teleop.press("q")
    assert teleop.done and not teleop.busy


def test_every_command_goes_through_the_gate_and_stays_in_the_limits(session) -> None:
    teleop = session(q=TILTED)
    c, backend = teleop.controller, teleop.controller.backend
    ticks, sent = [], []
    tick, command = c.tick, backend.command_positions
    c.tick = lambda q, gripper=None: ticks.append(1) or tick(q, gripper=gripper)  # type: ignore[method-assign]
    backend.command_positions = lambda cmd: sent.append(cmd) or command(cmd)  # type: ignore[method-assign]
    press(teleop, "w", "i", "t", "o", "c", "+", "+", "f")
    teleop.press("a")
    for _ in range(5):
        teleop.update()
    press(teleop, "space", "h", "q")
    assert len(sent) == len(ticks) > 0
    arm = teleop.arm
    q = np.array([cmd.q for cmd in sent])
    assert np.all(arm.within_limits(q))
    assert np.all(np.abs(np.diff(q, axis=0)) <= arm.max_velocity * c.dt + 1e-12)


# ------------------------------------------------------------------------------------ readout, keys


def test_readout_shows_the_pose_in_mm_and_deg_and_the_joints_in_deg(session) -> None:
    teleop = session(q=TILTED)
    status = teleop.status()
    T = teleop.controller.pose()
    lines = readout(status, "title", width=60)
    text = "\n".join(lines)
    assert f"x {T[0, 3] * 1000:+8.1f}" in text
    assert "waist +30.0" in text and "elbow -30.0" in text
    assert "frame base" in text and "step 10 mm / 5 deg" in text and "idle" in text
    assert all(len(line) <= 60 for line in lines[:-2])  # all but the key help wrap to the width
    teleop.press("w")
    assert "moving: +x 10 mm (base)" in readout(teleop.status(), "title")


def test_terminal_bytes_decode_to_key_names() -> None:
    assert decode_keys(b"wA \x1b[A\x1b[D\x1bOB\x1b[5~\x1b[6~\x03+") == [
        "w",
        "a",
        "space",
        "up",
        "left",
        "down",
        "pageup",
        "pagedown",
        "ctrl-c",
        "+",
    ]
    assert decode_keys(b"\x1b[1;5Cq") == ["unknown", "q"]
    assert decode_keys(b"\x1b") == ["esc"]


def test_teleop_without_a_terminal_exits_2_in_one_line() -> None:
    result = subprocess.run(
        [*command_line(), "teleop", WX], stdin=subprocess.DEVNULL, capture_output=True, text=True, cwd=ROOT, timeout=60
    )
    assert_clean_error(result, 2, "not a terminal")
    assert_clean_error(run("teleop", WX, "--speed", "2"), 2, "--speed")


# ------------------------------------------------------------------------------------ real terminal


def test_teleop_in_a_real_terminal_steps_redraws_and_quits(terminal: Callable[..., Tmux]) -> None:
    tmux = terminal("quit")
    # a long first wait: on a cold cache armctl compiles its IK kernel before the first readout
    screen = tmux.wait_for(lambda s: readout_idle_at(s) is not None and "> ready" in s, "the first readout", 60.0)
    assert "w/s ±x" in screen and "q quit" in screen and "continuous 20 mm/s / 10 deg/s" in screen
    tmux.keys("m")
    screen = tmux.wait_for(lambda s: "step mode" in s and "step 10 mm / 5 deg" in s, "step mode")
    x0 = readout_idle_at(screen)
    tmux.keys("w")
    screen = tmux.wait_for(lambda s: "+x 10 mm (base): done" in s and readout_idle_at(s) is not None, "the +x step")
    x1 = readout_idle_at(screen)
    assert np.abs(x1 - x0 - [10.0, 0.0, 0.0]).max() <= 1.0, (x0, x1)
    tmux.keys("-")
    tmux.wait_for(lambda s: "step 5 mm / 2 deg" in s, "the smaller step")
    tmux.keys("r")
    screen = tmux.wait_for(lambda s: "+z 5 mm (base): done" in s and readout_idle_at(s) is not None, "the +z step")
    x2 = readout_idle_at(screen)
    assert np.abs(x2 - x1 - [0.0, 0.0, 5.0]).max() <= 1.0, (x1, x2)
    tmux.keys("q")
    screen = tmux.wait_for(lambda s: "tty-end" in s, "armctl to exit")
    assert "teleop-exit=0" in screen
    assert "icanon" in screen.split() and "echo" in screen.split(), screen  # the terminal was restored
    assert "tool xyz [mm]:" in screen  # the final pose, printed on the normal screen
    assert "w/s ±x" not in screen  # the readout went with the alternate screen


def test_holding_a_key_in_a_real_terminal_moves_the_tool_and_letting_go_stops_it(terminal: Callable[..., Tmux]) -> None:
    tmux = terminal("hold")
    screen = tmux.wait_for(lambda s: readout_idle_at(s) is not None and "> ready" in s, "the first readout", 60.0)
    start = readout_idle_at(screen)
    began = time.monotonic()
    for _ in range(40):  # a held key as a terminal sends it: auto-repeat, here ~30 Hz for ~1.2 s
        tmux.keys("r")
        time.sleep(0.03)
    screen = tmux.wait_for(
        lambda s: "+z 20 mm/s (base): done" in s and readout_idle_at(s) is not None, "the arm to stop", 30.0
    )
    elapsed = time.monotonic() - began
    end = readout_idle_at(screen)
    moved = end - start
    # up only; at least the 15 mm a single press moves (a busy machine may thin the repeats out), and no faster
    # than 20 mm/s while it was watched (a bound, not a timing: the readout rounds to 0.1 mm)
    assert 14.0 <= moved[2] <= 20.0 * elapsed + 0.2, (start, end, elapsed)
    assert np.abs(moved[:2]).max() <= 1.0, (start, end)
    tmux.keys("q")
    screen = tmux.wait_for(lambda s: "tty-end" in s, "armctl to exit")
    assert "teleop-exit=0" in screen


def test_readout_shows_a_prismatic_joint_in_mm(session) -> None:
    """The rail's one joint in mm in the heading; an arm of both kinds (planar x, y slides and a turning θ)
    each value with its own unit."""
    import armctl

    rail = session("linear_rail", q=np.array([0.25]))
    text = "\n".join(readout(rail.status(), "title"))
    assert "joints [mm] carriage +250.0" in text, text
    backend = make_backend(armctl.load_arm(ROOT / "tests" / "data" / "planar_xy_theta.toml"), "sim")
    backend.connect()
    try:
        backend.place(np.array([0.25, -0.1, math.radians(30.0)]))
        planar = Teleop(Controller(backend), mode=Mode.STEP)
        assert planar.status().joints[1] == ("y", pytest.approx(-100.0), "mm")
        text = "\n".join(readout(planar.status(), "title"))
        assert "joints x +250.0 mm  y -100.0 mm  theta +30.0 deg" in text, text
    finally:
        backend.close()
