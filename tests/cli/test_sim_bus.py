"""``armctl sim-bus`` like a powered arm: it starts holding the home pose (``--start home``, the default), so the
README's jog picks the same IK branch as on the twin; ``--start limp`` is torque off; it answers only at its baud
rate, so ``scan`` over every standard rate lists each servo once."""

from __future__ import annotations

import json
import math
import subprocess
from collections.abc import Callable, Iterator

import numpy as np
import pytest

from tests.helpers import config, load, readline, start_sim_bus, stop_process
from tests.helpers import run_armctl as run

README_JOG = ("--to", "0.30", "0.10", "0.25", "--rpy", "0", "30", "0", "--path", "joint", "--json")


@pytest.fixture
def sim_bus() -> Iterator[Callable[..., tuple[str, str]]]:
    """``port, banner = sim_bus(*args)``: ``armctl sim-bus ARGS`` in the background, stopped afterwards."""
    started: list[subprocess.Popen[str]] = []

    def start(*args: str) -> tuple[str, str]:
        process, port = start_sim_bus(*args)
        started.append(process)
        assert process.stderr is not None
        return port, readline(process.stderr)

    yield start
    for process in started:
        stop_process(process)


def test_the_readme_jog_takes_the_same_branch_on_sim_bus_as_on_the_twin(sim_bus) -> None:
    port, banner = sim_bus(config("wx250s"))
    assert "holding the home pose, torque on" in banner and "1000000 bps only" in banner
    twin = run("jog", config("wx250s"), *README_JOG)
    bus = run("jog", config("wx250s"), *README_JOG, "--backend", "dynamixel", "--port", port)
    assert twin.returncode == 0 and bus.returncode == 0, (twin.stderr, bus.stderr)
    q_twin, q_bus = (np.radians(json.loads(r.stdout)["q_deg"]) for r in (twin, bus))
    assert np.abs(q_bus - q_twin).max() < math.radians(1.0), (np.degrees(q_twin), np.degrees(q_bus))


def test_scan_over_every_rate_lists_each_servo_once(sim_bus) -> None:
    arm = load("open_manipulator_x")
    port, _ = sim_bus(config("open_manipulator_x"), "--physics", "profile")
    result = run("scan", "--port", port, "--json")
    assert result.returncode == 0, result.stderr
    servos = json.loads(result.stdout)["servos"]
    ids = [s["id"] for s in servos]
    assert sorted(ids) == sorted(c.servo.id for c in (*arm.joints, arm.gripper) if c.servo is not None)
    assert {s["baud"] for s in servos} == {arm.bus.baudrate}


def test_a_bus_at_another_rate_is_found_there_only(sim_bus) -> None:
    port, banner = sim_bus(config("open_manipulator_x"), "--physics", "profile", "--baud", "57600")
    assert "57600 bps only" in banner
    assert run("scan", "--port", port, "--baud", "1000000").returncode == 1  # nobody answers at 1 Mbps
    found = json.loads(run("scan", "--port", port, "--baud", "57600", "--json").stdout)["servos"]
    assert len(found) == 5


def test_start_limp_is_torque_off(sim_bus) -> None:
    port, banner = sim_bus(config("open_manipulator_x"), "--physics", "profile", "--start", "limp")
    assert "limp, torque off" in banner
    # torque off: reboot needs no --force (it refuses servos holding the arm)
    result = run("reboot", config("open_manipulator_x"), "--port", port)
    assert result.returncode == 0, result.stderr
    port, _ = sim_bus(config("open_manipulator_x"), "--physics", "profile")
    assert run("reboot", config("open_manipulator_x"), "--port", port).returncode == 1  # home: torque on, refused
