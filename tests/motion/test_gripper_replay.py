"""A replayed gripper retraces its file (issue 11): the servo's inverse model, checked against the forward one,
and a recorded close replayed on the twin within 1 deg, at the best time shift, ending within 1 deg."""

from __future__ import annotations

import contextlib
import io
import math
from pathlib import Path

import numpy as np
import pytest

from armctl import cli
from armctl.cli.motion_cmds import gripper_lead
from armctl.motion.controller import Controller
from armctl.motion.servo_inverse import ServoResponse, local_derivatives, servo_inverse
from armctl.motion.trajectory import Trajectory
from armctl.motion.trajectory_file import TrajectoryWriter, read_trajectory
from armctl.twin.backend import MujocoBackend
from tests.helpers import align, config, load


def _quintic(t: np.ndarray, duration: float) -> np.ndarray:
    s = np.clip(t / duration, 0.0, 1.0)
    return s**3 * (10.0 - 15.0 * s + 6.0 * s * s)


def _servo_response(
    servo: ServoResponse, t: np.ndarray, goal: np.ndarray, start: float, step: float = 1e-5
) -> np.ndarray:
    """The forward model, integrated apart (semi-implicit Euler at ``step`` s, the goal linear between samples):
    y'' = (goal - y) / inertia - lag / inertia · y' + integral / inertia · I, I' = goal - y, |I| <= windup,
    from rest at ``start`` rad."""
    y, v, held = start, 0.0, 0.0
    out = [y]
    for k in range(len(t) - 1):
        n = round((t[k + 1] - t[k]) / step)
        for i in range(n):
            g = goal[k] + (goal[k + 1] - goal[k]) * i / n
            v += step * ((g - y) - servo.lag * v + servo.integral * held) / servo.inertia
            y += step * v
            held = min(max(held + step * (g - y), -servo.windup), servo.windup)
        out.append(y)
    return np.array(out)


def test_local_derivatives_of_a_parabola_are_exact_on_uneven_stamps() -> None:
    t = np.cumsum(np.r_[0.0, 0.01 + 0.003 * np.sin(np.arange(19))])  # jittered 10 ms stamps
    y = 0.5 + 2.0 * t - 3.0 * t * t
    velocity, acceleration = local_derivatives(t, y, 3)
    assert np.allclose(velocity, 2.0 - 6.0 * t) and np.allclose(acceleration, -6.0)


@pytest.mark.parametrize("name", ["open_manipulator_x", "wx250s"])
def test_the_inverse_goal_makes_the_servo_model_retrace_the_motion(name: str) -> None:
    servo = gripper_lead(load(name))
    assert servo is not None and servo.integral > 0  # the twin's gripper servo has an I term
    t = np.arange(0.0, 0.6, 0.002)
    y = 1.2 * _quintic(t, 0.4)  # 69 deg in 0.4 s, then still
    followed = _servo_response(servo, t, servo_inverse(t, y, servo), y[0])
    assert np.abs(followed - y).max() < math.radians(0.1)
    plain = _servo_response(servo, t, y, y[0])  # the motion itself as the goal: the servo trails it
    assert np.abs(plain - y).max() > math.radians(5.0)


def _recorded_close(name: str, out: Path) -> None:
    """On the twin, recorded: the gripper still (open) for 0.3 s, then closed to its stop."""
    arm = load(name)
    assert arm.gripper is not None
    with MujocoBackend(arm) as backend, TrajectoryWriter(out, arm, with_gripper=True) as recorder:
        controller = Controller(backend, recorder=recorder)
        for _ in range(30):
            controller.tick(controller.q, gripper=arm.gripper.open)
        controller.move_gripper(arm.gripper.closed)


@pytest.mark.parametrize("name", ["open_manipulator_x", "wx250s"])
def test_a_recorded_close_replays_on_the_twin_within_1_deg(name: str, tmp_path: Path) -> None:
    arm = load(name)
    recording, replayed = tmp_path / "close.csv", tmp_path / "replayed.csv"
    _recorded_close(name, recording)
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = cli.main(["replay", config(name), str(recording), "--backend", "sim", "--record", str(replayed)])
    assert code == 0, (out.getvalue(), err.getvalue())
    file, played = read_trajectory(recording, arm), read_trajectory(replayed, arm)
    assert file.gripper is not None and played.gripper is not None
    assert np.ptp(file.gripper) > math.radians(90)  # a whole close was recorded
    error = align(Trajectory(file.t, file.gripper[:, None]), Trajectory(played.t, played.gripper[:, None]))
    assert math.degrees(error.max()) < 1.0, math.degrees(error.max())
    assert math.degrees(abs(played.gripper[-1] - file.gripper[-1])) < 1.0
