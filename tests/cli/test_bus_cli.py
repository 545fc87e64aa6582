"""``armctl scan``, ``reboot``, ``calibrate``, ``sim-bus``: the installed command in a subprocess, against virtual
buses (served by ``armctl sim-bus`` in another process, or by a VirtualBus in this one)."""

from __future__ import annotations

import json
import math
import shutil
import signal
import time

import numpy as np
import pytest

pytest.importorskip("dynamixel_sdk")

import armctl
from armctl.dynamixel.backend import DynamixelBackend
from armctl.dynamixel.protocol2 import HardwareError
from armctl.dynamixel.virtual_bus import VirtualBus
from tests.helpers import ROOT, assert_clean_error, load, start_sim_bus
from tests.helpers import run_armctl as run

OMX = str(ROOT / "hardware_configs" / "open_manipulator_x.toml")


@pytest.fixture
def sim_bus():
    """Factory: ``port, process = sim_bus(*args)`` runs ``armctl sim-bus``; it is stopped afterwards."""
    started = []

    def factory(*args: str):
        process, port = start_sim_bus(*args)
        started.append(process)
        return port, process

    yield factory
    for process in started:
        if process.poll() is None:
            process.kill()
            process.wait(timeout=10)


@pytest.fixture
def omx_bus():
    arm = load("open_manipulator_x")
    with VirtualBus.from_arm(arm) as bus:
        yield bus
        assert bus.thread_error is None


def test_sim_bus_serves_until_ctrl_c_and_scan_lists_it(sim_bus):
    port, process = sim_bus(OMX, "--physics", "profile")
    result = run("scan", "--port", port, "--baud", "1000000")
    assert result.returncode == 0, result.stderr
    lines = result.stdout.splitlines()
    assert lines[0].split() == ["baud", "id", "model", "model", "number", "firmware"]
    rows = [line.split() for line in lines[2:]]
    assert [int(r[1]) for r in rows] == [11, 12, 13, 14, 15]
    assert all(r[0] == "1000000" and r[2] == "XM430-W350" and r[3] == "1020" and r[4] == "48" for r in rows)
    result = run("scan", "--port", port, "--baud", "1000000", "--json")
    report = json.loads(result.stdout)
    assert [s["id"] for s in report["servos"]] == [11, 12, 13, 14, 15] and report["port"] == port
    process.send_signal(signal.SIGINT)
    assert process.wait(timeout=20) == 0
    stderr = process.stderr.read()
    assert "Traceback" not in stderr and "stopped" in stderr and f"--port {port}" in stderr


def test_sim_bus_with_the_twin_drives_physics_through_the_backend(sim_bus):
    port, process = sim_bus(OMX)  # --physics twin is the default
    arm = load("open_manipulator_x")
    with DynamixelBackend(arm, port=port, calibration_file=False) as backend:
        q = backend.read_positions()  # powered up at home with torque off: it has sagged since
        assert q.shape == (arm.n,) and arm.within_limits(q, tol=0.05)
        gate = backend.safety_gate(0.01)
        for _ in range(120):
            backend.command_positions(gate(q, arm.gripper.closed))
            backend.wait(0.01)
        assert backend.read_gripper() == pytest.approx(arm.gripper.closed, abs=math.radians(2.0))
    process.send_signal(signal.SIGTERM)
    assert process.wait(timeout=20) == 0


def test_scan_reports_an_empty_bus_and_a_busy_port(omx_bus):
    with VirtualBus([]) as empty:
        result = run("scan", "--port", empty.port, "--baud", "57600")
    assert_clean_error(result, 1, "no servo answered", "57600")
    arm = load("open_manipulator_x")
    with DynamixelBackend(arm, port=omx_bus.port, calibration_file=False):
        result = run("scan", "--port", omx_bus.port, "--baud", "1000000")
    assert_clean_error(result, 1, "in use by another program")
    assert_clean_error(run("scan", "--port", "/dev/does-not-exist", "--baud", "1000000"), 1, "no such port")


def test_reboot_clears_a_latched_hardware_error(omx_bus):
    omx_bus.raise_hardware_error(12, HardwareError.OVERLOAD)
    result = run("reboot", "--port", omx_bus.port, "--id", "12")
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == "servo 12: rebooted (cleared hardware error: overload error; torque off)"
    assert omx_bus.servo(12).hardware_error == 0
    result = run("reboot", OMX, "--port", omx_bus.port, "--id", "13")
    assert result.returncode == 0 and "servo 13 (joint3): rebooted (no hardware error was latched" in result.stdout


def test_reboot_refuses_a_servo_holding_the_arm_without_force(omx_bus):
    omx_bus.servo(14).write("Torque Enable", 1)
    assert_clean_error(
        run("reboot", OMX, "--port", omx_bus.port, "--id", "14"), 1, "servo 14 (joint4)", "torque on", "--force"
    )
    assert omx_bus.servo(14).read("Torque Enable") == 1
    result = run("reboot", OMX, "--port", omx_bus.port, "--id", "14", "--force")
    assert result.returncode == 0 and omx_bus.servo(14).read("Torque Enable") == 0
    assert_clean_error(run("reboot", "--port", omx_bus.port), 2, "--port and --id")
    assert_clean_error(run("reboot", OMX, "--port", omx_bus.port, "--id", "99"), 2, "has no servo 99")
    assert_clean_error(run("reboot", "--port", omx_bus.port, "--id", "7"), 1, "servo 7 does not answer")


def test_reboot_refusing_every_servo_prints_one_line(omx_bus):
    ids = (11, 12, 13, 14, 15)
    for servo_id in ids:
        omx_bus.servo(servo_id).write("Torque Enable", 1)
    result = run("reboot", OMX, "--port", omx_bus.port)
    assert_clean_error(result, 1, "not rebooted", "torque on", "--force", *(f"servo {i} " for i in ids))
    assert result.stdout == ""
    assert all(omx_bus.servo(i).read("Torque Enable") == 1 for i in ids)  # nothing was rebooted


def test_calibrate_records_zero_ticks_next_to_the_config(tmp_path, omx_bus):
    config = tmp_path / "omx.toml"
    shutil.copy(OMX, config)
    omx_bus.set_present_position_tick(11, 2010)  # joint1 spans ±180°: only zero tick 2048 keeps all of it
    result = run("calibrate", str(config), "--port", omx_bus.port, "--yes", "--force")  # refused without
    assert result.returncode == 0 and "warning: servo 11 (joint1)" in result.stderr and "0 ~ 4095" in result.stderr
    posed = {11: 2048, 12: 2100, 13: 1990, 14: 2060}
    for servo_id, tick in posed.items():
        omx_bus.set_present_position_tick(servo_id, tick)
    assert_clean_error(run("calibrate", str(config), "--port", omx_bus.port), 2, "--yes")
    result = run("calibrate", str(config), "--port", omx_bus.port, "--yes")
    assert result.returncode == 0, result.stderr
    path = tmp_path / "omx.calibration.json"
    assert f"wrote {path}" in result.stdout
    data = json.loads(path.read_text())
    assert {s["id"]: s["zero_tick"] for s in data["servos"]} == posed  # the gripper only with --gripper
    assert all(s["firmware"] == 48 and s["model_number"] == 1020 for s in data["servos"])
    assert all(omx_bus.servo(i).read("Torque Enable") == 0 for i in posed)
    arm = armctl.load_arm(config)
    with DynamixelBackend(arm, port=omx_bus.port) as backend:  # finds the file next to the config
        np.testing.assert_allclose(backend.read_positions(), np.zeros(arm.n), atol=1e-9)
    result = run("calibrate", str(config), "--port", omx_bus.port, "--yes", "--gripper", "--name", "left")
    assert result.returncode == 0 and (tmp_path / "omx.left.calibration.json").exists()


def test_a_bus_process_held_up_does_not_fire_the_watchdog_of_servos_that_were_fed(sim_bus):
    """``armctl sim-bus`` stopped for 0.6 s (SIGSTOP: a machine too busy to schedule it), longer than its 0.5 s Bus
    Watchdog, while armctl keeps sending goals every 10 ms: those goals were sent in time, so a real servo would
    have taken them; the emulator must not fire the Bus Watchdog on a silence it did not see. (The watchdog is
    0.5 s, not 0.1 s, so that a stall of this test's own process cannot fire it legitimately.)"""
    arm = load("open_manipulator_x")
    port, process = sim_bus(OMX, "--physics", "profile")
    with DynamixelBackend(arm, port=port, calibration_file=False, watchdog=0.5) as backend:
        gate = backend.safety_gate(0.01)
        for _ in range(20):
            backend.command_positions(gate(arm.home))
            backend.wait(0.01)
            backend.read_positions()
        process.send_signal(signal.SIGSTOP)
        try:
            for _ in range(60):  # Sync Writes only (no answer expected), into the pty's buffer
                backend.command_positions(gate(arm.home))
                time.sleep(0.01)
        finally:
            process.send_signal(signal.SIGCONT)
        goal = arm.home + np.radians([10, 5, -5, 5])
        for _ in range(150):
            backend.command_positions(gate(goal))
            backend.wait(0.01)
        # the joints' servos were sent a goal every 10 ms throughout (the gripper's only its reads)
        joints = [c.servo_id for c in backend.servo_map.channels if c.index < arm.n]
        assert [backend.link.read(i, 98, 1)[0][0] for i in joints] == [25] * len(joints)  # none fired (25 × 20 ms)
        assert np.abs(backend.read_positions() - goal).max() < math.radians(1.0)
        assert backend.watchdog_rearms == 0
