"""The Dynamixel backend: an arm of X-series servos on one Protocol 2.0 bus, through ROBOTIS's ``dynamixel_sdk``.

Radians ↔ ticks follow the servo map (:mod:`armctl.dynamixel.servo_map`: zero tick, direction, mirrored secondary servo,
gripper), with zero ticks from a calibration file when there is one (:mod:`armctl.dynamixel.calibration`).

* :meth:`~DynamixelBackend.connect` opens the port exclusively, pings every servo and checks its model, then
  verifies and sets what safe position control needs (:mod:`armctl.dynamixel.preflight`) and turns torque on
  without a jump (Goal Position := Present Position first). Each servo's Bus Watchdog is armed with the first
  command (the servos hold still until then, so planning after connect cannot starve it), so that a servo stops
  by itself when armctl stops talking. It warns (:class:`LatencyTimerWarning`) when the USB latency timer
  is above 1 ms.
* Each control cycle is one Sync Write of Goal Position (:meth:`~DynamixelBackend.command_positions`) and one
  Sync Read of Present Position (:meth:`~DynamixelBackend.read_positions`; ``Feedback.FULL`` widens the same read
  to current/load and velocity). Timeouts and corrupt replies are retried ``retries`` times.
* A Bus Watchdog that fired is a protective stop. When the last command sent held the arm still (every joint's
  commanded speed below :data:`~armctl.motion.backend.REST_SPEED`: the gate knows), the servos had nothing left to do: they are re-armed, the stop is counted and
  announced (:attr:`~armctl.motion.backend.Backend.last_notice`), and the next command continues from where the
  arm is. When the last command moved the arm, it is a fault: "stopped by the Bus Watchdog while moving".
* Faults latch: a status error byte or Hardware Error Status (decoded into a :class:`~armctl.errors.BackendError`
  naming joint, servo and fault), a servo that stops answering, a lost port, or a Bus Watchdog stop while moving. After
  one, nothing more is sent to the arm: every call raises until :meth:`close` (which then sends nothing either);
  :meth:`connect` starts afresh and refuses while a servo still reports a hardware error (a Reboot clears it).
* :meth:`~DynamixelBackend.wait` sleeps to a deadline that advances by ``dt`` per call, so a control loop keeps
  its period whatever its own processing time; while it sleeps it keeps the watchdog fed (a Sync Read every
  third of the watchdog period).
* :meth:`~DynamixelBackend.close` leaves the arm holding where it is (``CloseAction.HOLD``: goal := present,
  watchdog off, torque on) or limp (``CloseAction.TORQUE_OFF``), then releases the port; idempotent, and used by
  ``with`` so that Ctrl-C anywhere ends in it.

One thread at a time: the backend is not thread-safe.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from enum import Enum
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from armctl.dynamixel import control_table_data as ctd
from armctl.dynamixel.calibration import Calibration, load_calibration
from armctl.dynamixel.control_table import Item, Registers
from armctl.dynamixel.hints import Hint
from armctl.dynamixel.link import DEFAULT_RETRIES, Link, describe_status, usb_latency_timer
from armctl.dynamixel.preflight import (
    SetupOptions,
    apply_eeprom,
    apply_protections,
    apply_ram,
    check_hardware_errors,
    feedforward_gains,
    identify,
    profile_limits,
    read_settings,
)
from armctl.dynamixel.protocol2 import ALERT_BIT
from armctl.dynamixel.servo_map import Role, ServoMap
from armctl.dynamixel.torque import switch_torque
from armctl.dynamixel.watchdog import check_watchdog_stop, fired_watchdogs, watchdog_units
from armctl.errors import BackendError, WatchdogStop
from armctl.motion.backend import Backend
from armctl.motion.gate import GatedCommand

if TYPE_CHECKING:
    from dynamixel_sdk import GroupSyncWrite

    from armctl.model.arm import Arm

__all__ = ["DynamixelBackend", "CloseAction", "Feedback", "LatencyTimerWarning", "DEFAULT_WATCHDOG"]

# s: the Bus Watchdog period, sized from measured loop jitter (`armctl bench --loop`, virtual bus, 100 Hz): the
# longest silence between two commands was 265 ms alone and 415 ms beside a busy neighbour on a 2-core host at
# load 11. A gated stream's last goal is one tick ahead of the arm, so a servo left alone finishes that step and
# holds; the watchdog's job is to call a silence long enough to matter a protective stop, not to fire on a
# busy host's hiccup.
DEFAULT_WATCHDOG = 1.0
# After a Bus Watchdog stop mid-motion (recover_from_stop): the arm is at rest when no servo has moved more than
# REST_TICKS encoder ticks (its reading's own rounding, and one tick of sag) for REST_SPAN s; it is given
# REST_WAIT s to get there (an X-series servo stopped at the wx250s's 3.1 rad/s brakes at its profile
# acceleration, 12.6 rad/s², in 0.25 s) before the stop stays a fault.
REST_TICKS, REST_SPAN, REST_WAIT = 2, 0.1, 2.0


class CloseAction(Enum):
    """The state :meth:`DynamixelBackend.close` leaves the arm in."""

    HOLD = "hold"  # torque on, holding the present position
    TORQUE_OFF = "torque_off"  # limp: the arm falls where gravity takes it


class Feedback(Enum):
    """What the per-cycle Sync Read covers (one contiguous block either way)."""

    POSITION = "position"  # Present Position only (4 bytes per servo)
    FULL = "full"  # Present Current (or Load), Velocity and Position (10 bytes per servo)


class LatencyTimerWarning(UserWarning):
    """The USB-serial adapter buffers replies for more than 1 ms: every transaction gets that much slower."""


class DynamixelBackend(Backend):
    """The arm on a Dynamixel bus. ``port``/``baudrate`` override the config's ``[bus]``; ``torque`` is the torque
    state after :meth:`connect`; ``watchdog`` (s, 20 ms steps, None = off) is the Bus Watchdog period;
    ``calibration`` overrides the zero ticks (default: the calibration file next to the config, when
    ``calibration_file``); ``write_eeprom=False`` refuses to fix disagreeing EEPROM settings. See the module
    docstring for the rest."""

    def __init__(
        self,
        arm: Arm,
        *,
        port: str | None = None,
        baudrate: int | None = None,
        torque: bool = True,
        on_close: CloseAction = CloseAction.HOLD,
        calibration: Calibration | None = None,
        calibration_file: bool = True,
        retries: int = DEFAULT_RETRIES,
        watchdog: float | None = DEFAULT_WATCHDOG,
        return_delay_us: int = 0,
        write_eeprom: bool = True,
        feedback: Feedback = Feedback.POSITION,
        feedforward: float = 1.0,
    ) -> None:
        self.arm = arm
        self.calibration_path = None
        if calibration is None and calibration_file:
            found = load_calibration(arm)
            if found is not None:
                calibration, self.calibration_path = found
        self.calibration = calibration
        try:
            self.servo_map = ServoMap.from_arm(arm, calibration.zero_ticks if calibration else None)
        except ValueError as exc:
            raise BackendError(f"arm {arm.name}: {exc}") from None
        problems = self.servo_map.range_problems()
        if problems and calibration is not None and not ServoMap.from_arm(arm).range_problems():
            # the config's own zero ticks fit: the calibration's offsets push the limits out
            where = self.calibration_path or "the calibration"
            raise BackendError(
                f"the zero ticks of {where} put joint limits beyond Position mode's range (was the arm at its "
                "zero pose when calibrated?): " + "; ".join(problems),
                hint=Hint.RECALIBRATE,
            )
        if problems:
            raise BackendError(
                "joint limits beyond Position mode's range (use operating_mode = "
                '"extended_position" or narrower limits): ' + "; ".join(problems)
            )
        self._watchdog_units = watchdog_units(watchdog)
        self.regs = Registers.of(self.servo_map)
        self.port = port or arm.bus.port
        self.baudrate = int(baudrate or arm.bus.baudrate)
        self.retries, self.on_close, self.feedback = retries, on_close, feedback
        if not feedforward >= 0:
            raise ValueError(f"feedforward must be >= 0, got {feedforward}")
        self.feedforward = float(feedforward)
        self._torque_on_connect = torque
        self._options = SetupOptions(return_delay_us, write_eeprom)
        self._link: Link | None = None
        self._fault: BackendError | None = None
        self._torque = False
        self._t0 = self._last_io = 0.0
        self._deadline: float | None = None
        self.overruns = 0  # wait() calls that found the previous tick already over
        self.eeprom_changes: list[str] = []  # what the last connect() wrote to EEPROM
        self.watchdog_rearms = 0  # silences after which servos stopped at rest by their watchdog were re-armed
        self.stops_recovered = 0  # watchdog stops mid-motion recovered from at rest (recover_from_stop)
        self._last_goal: dict[int, int] = {}  # last Goal Position sent to each servo, ticks
        self._armed = False  # Bus Watchdog armed (with the first command after connect)
        self._fresh: float | None = None  # the gripper angle of the last read, until something is sent or waited
        self._velocity: NDArray[np.float64] | None = None  # joint velocities of the last read (Feedback.FULL)
        self._current: NDArray[np.int64] | None = None  # Present Current (or Load) of the last read, register units

    # ------------------------------------------------------------------------------------------ properties

    @property
    def watchdog(self) -> float | None:
        """The Bus Watchdog period in s (None = off)."""
        return self._watchdog_s if self._watchdog_units else None

    @property
    def _watchdog_s(self) -> float:
        """The Bus Watchdog period in s, 0 when off."""
        return self._watchdog_units * ctd.BUS_WATCHDOG_UNIT_MS / 1000.0

    @property
    def connected(self) -> bool:
        return self._link is not None

    @property
    def fault(self) -> BackendError | None:
        """The latched fault, if any (kept after :meth:`close` for inspection; cleared by :meth:`connect`)."""
        return self._fault

    @property
    def torque(self) -> bool:
        return self._torque

    @property
    def link(self) -> Link:
        """The open bus (raises :class:`BackendError` when not connected)."""
        return self._require_link()

    def _require_link(self) -> Link:
        """The open bus; :class:`BackendError` when not connected."""
        if self._link is None:
            raise BackendError(f"Dynamixel backend for {self.arm.name} is not connected")
        return self._link

    # ---------------------------------------------------------------------------------------- connection

    def connect(self) -> None:
        """Open, identify, verify and set up the servos (see the module docstring). Idempotent."""
        if self._link is not None:
            return
        if not self.port:
            raise BackendError(f"no serial port for {self.arm.name}", hint=Hint.NAME_PORT)
        link = Link(self.port, self.baudrate, retries=self.retries).open()
        self._drop_gate()
        self._fault = None
        self._last_goal = {}
        self._fresh = None
        try:
            latency = usb_latency_timer(self.port)
            if latency is not None and latency > 1:
                warnings.warn(
                    f"{self.port}: USB latency timer is {latency} ms (> 1 ms slows every transaction); "
                    f"set it with `echo 1 | sudo tee /sys/bus/usb-serial/devices/<tty>/latency_timer`",
                    LatencyTimerWarning,
                    stacklevel=2,
                )
            smap, regs = self.servo_map, self.regs
            pings = identify(link, smap)
            if self.calibration is not None:
                where = self.calibration_path or "the calibration"
                found = {i: (r.model_number, r.firmware) for i, r in pings.items()}
                problems = self.calibration.check(self.arm, smap, found, where)
                if problems:
                    raise BackendError(
                        "calibration does not match the arm: " + "; ".join(problems), hint=Hint.RECALIBRATE
                    )
            settings = read_settings(link, regs, smap)
            check_hardware_errors(smap, settings)
            self.eeprom_changes = apply_eeprom(link, regs, smap, settings, self._options)
            self.eeprom_changes += apply_protections(link, smap, settings, self._options)
            apply_ram(link, regs, smap, settings, profile_limits(self.arm, smap), self.feedforward_gains())
            self._link = link
            self._prepare_cycle(link)
            self._torque = any(s[Item.TORQUE_ENABLE] for s in settings.values())
            self._set_torque(self._torque_on_connect)
            self._armed = False  # the Bus Watchdog is armed with the first command
            self._t0 = self._last_io = time.monotonic()
            self._deadline = None
            self._read()
        except BaseException:
            self._link = None
            self._torque = False
            link.close()
            raise

    def close(self) -> None:
        """Leave the arm as ``on_close`` says (nothing is sent after a fault), release the port. Idempotent."""
        link = self._link
        if link is None:
            return
        try:
            if self._fault is None and link.is_open:
                try:
                    self._leave_defined_state()
                except BackendError as exc:
                    warnings.warn(
                        f"closing {self.arm.name}: could not leave the arm in the {self.on_close.value} state: {exc}",
                        RuntimeWarning,
                        stacklevel=2,
                    )
        finally:
            self._link = None
            self._torque = False
            self._drop_gate()
            link.close()

    def _leave_defined_state(self) -> None:
        for c in self.servo_map.channels:  # from now on the servos are on their own: no watchdog
            self._write(c.servo_id, Item.BUS_WATCHDOG, 0)
        if self._torque and self.on_close is CloseAction.HOLD:
            ticks = self._present_ticks()
            self._sync_write_goal(self.servo_map.ids, self.servo_map.clip_ticks(ticks))
        elif self.on_close is CloseAction.TORQUE_OFF:
            self._set_torque(False)

    # ------------------------------------------------------------------------------------------ protocol

    def read_positions(self) -> NDArray[np.float64]:
        """Joint positions (n,) rad: one Sync Read of every servo (:attr:`measured_at`: when it went out)."""
        q = self._read()[0]
        self._measured_at = self.link.sync_read_sent - self._t0
        return q

    def read_gripper(self) -> float | None:
        """Gripper servo angle in rad, or None when the arm has no gripper servo. It comes from the same Sync Read
        as the joints: the last one, when nothing was commanded and no time waited since (one tick, one read)."""
        self._guard()
        if self.servo_map.gripper is None:
            return None
        if self._fresh is not None:
            return self._fresh
        return self._read()[1]

    def read_velocities(self) -> NDArray[np.float64]:
        """Joint velocities (n,) rad/s from the last read (``Feedback.FULL`` only)."""
        if self.feedback is not Feedback.FULL:
            raise BackendError("joint velocities need DynamixelBackend(..., feedback=Feedback.FULL)")
        self._guard()
        if self._velocity is None:
            self._read()
        assert self._velocity is not None  # Feedback.FULL reads fill it
        return self._velocity.copy()

    def command_positions(self, command: GatedCommand) -> None:
        """One Sync Write of Goal Position for every joint servo (and the gripper when the command has an angle).
        With torque off the goals are stored by the servos, not acted on (torque on rewrites them first)."""
        self._guard()
        q, gripper = self._accept(command)
        ids, ticks = self.servo_map.goal_ticks(q, gripper)
        self._fresh = None
        with self._io():
            self._check_watchdog_gap()
            checked, moving = self._last_io, self.last_sent_moving
            self._sync_write_goal(ids, ticks)
            self._sent()
            if not self._armed and self._watchdog_units and self._torque:
                self._arm_watchdog()
            # held up between that check and the send (a busy machine)? then the servos may have stopped
            # themselves and refused this goal: look, and send it again once they are armed again
            silence = self.link.sync_write_sent - checked
            if self._armed and self._torque and silence > 0.5 * self._watchdog_s:
                if self._rearm_after(silence, moving):
                    self._sync_write_goal(ids, ticks)

    def set_torque(self, on: bool) -> None:
        """Torque on (goal := present first, so nothing jumps) or off (limp), every servo at once, confirmed."""
        self._guard()
        self._fresh = None
        with self._io():
            if on and self._torque:
                return
            self._check_watchdog_gap()
            self._set_torque(on)
        if on:
            self.resync_gate(force=True)  # the servos hold where they are (goal := present): so does the gate

    def now(self) -> float:
        """Wall-clock time in s since :meth:`connect` (monotonic)."""
        self._require_link()
        return time.monotonic() - self._t0

    def wait(self, dt: float) -> None:
        """Sleep until the next tick: the previous deadline plus ``dt`` s, so the caller's processing time is
        compensated. A caller more than one period late returns at once (no catch-up burst) and a caller back
        after a longer pause waits a full ``dt``. Feeds the Bus Watchdog while sleeping."""
        if dt < 0:
            raise ValueError(f"cannot wait a negative time ({dt} s)")
        self._guard()
        self._fresh = None
        now = time.monotonic()
        target = now + dt if self._deadline is None else self._deadline + dt
        if target < now:
            if now - target < dt:
                target = now
                self.overruns += 1
            else:
                target = now + dt
        keepalive = self.watchdog / 3.0 if self.watchdog and self._armed else None
        while (remaining := target - time.monotonic()) > 0:
            if keepalive is not None and self._torque:
                due = keepalive - (time.monotonic() - self._last_io)
                if due <= 0:
                    self._read()
                    self._fresh = None
                    continue
                time.sleep(min(remaining, due))
            else:
                time.sleep(remaining)
        self._deadline = target

    # ------------------------------------------------------------------------------------------ internals

    def feedforward_gains(self) -> dict[int, tuple[int, int]]:
        """``{id: (Feedforward 1st Gain, Feedforward 2nd Gain)}`` that :meth:`connect` writes to each joint servo:
        :func:`armctl.dynamixel.preflight.feedforward_gains` scaled by ``feedforward`` (0: the factory zeros)."""
        return feedforward_gains(self.arm, self.servo_map, self.feedforward)

    def _prepare_cycle(self, link: Link) -> None:
        regs = self.regs
        items = (
            (Item.PRESENT_POSITION,)
            if self.feedback is Feedback.POSITION
            else (Item.PRESENT_CURRENT, Item.PRESENT_VELOCITY, Item.PRESENT_POSITION)
        )
        self._read_start, length = regs.span(items)
        self._reader = link.sync_reader(self._read_start, length, self.servo_map.ids)
        self._writer = link.sync_writer(regs.address(Item.GOAL_POSITION), regs.size(Item.GOAL_POSITION))
        channels = self.servo_map.channels
        self._velocity_scale = np.array([2.0 * np.pi * ctd.VELOCITY_UNIT_RPM / 60.0 / c.sign for c in channels])
        primary = [k for k, c in enumerate(channels) if c.role is Role.PRIMARY]
        self._primary_rows = np.array(sorted(primary, key=lambda k: channels[k].index), dtype=np.intp)

    def _guard(self) -> None:
        """Raise when not connected, or when a fault is latched (nothing may be sent)."""
        link = self.link
        if self._fault is not None:
            f = self._fault
            raise BackendError(
                f"the arm is halted after a fault, nothing more is sent: {f}", servo_id=f.servo_id, joint=f.joint
            )
        if not link.is_open:  # pragma: no cover - closed under us
            raise BackendError(f"{self.port} is closed")

    @contextmanager
    def _io(self) -> Iterator[None]:
        """Latch every BackendError raised by a transaction (Ctrl-C is not a fault: close() still runs). The
        servos last heard from armctl when its last instruction went out, not when a reply was read (the process
        may stall between the two): :attr:`_last_io` is the latest Sync request's send time, or the start of the
        transaction for one with none."""
        started = time.monotonic()
        try:
            yield
        except BackendError as exc:
            named = self._named(exc)
            if self._fault is None:
                self._fault = named
            if named is exc:
                raise
            raise named from None
        self._last_io = max(started, self._last_sent())

    def _last_sent(self) -> float:
        """When the link's last Sync Read or Sync Write request went out (monotonic s)."""
        link = self.link
        return max(link.sync_read_sent, link.sync_write_sent)

    def _named(self, exc: BackendError) -> BackendError:
        """``exc`` with its servo called by joint (``servo 3 (shoulder, secondary)``) when the link only knew the id."""
        if exc.joint is not None or exc.servo_id is None or exc.servo_id not in self.servo_map:
            return exc
        c = self.servo_map.channel(exc.servo_id)
        text = str(exc).replace(f"servo {c.servo_id}", c.label, 1)
        return type(exc)(text, servo_id=c.servo_id, joint=c.name, hint=exc.hint)

    def _read(self) -> tuple[NDArray[np.float64], float | None]:
        self._guard()
        with self._io():
            self._check_watchdog_gap()
            ticks = self._present_ticks()
        q, self._fresh = self.servo_map.positions(ticks)
        return q, self._fresh

    def _present_ticks(self) -> NDArray[np.int64]:
        """Present Position of every servo (map order), one Sync Read; status errors become faults."""
        ticks = self._decode_present(self.link.sync_read(self._reader, what="Present Position"))
        self._last_io = self.link.sync_read_sent  # when the request went out (see _io)
        return ticks

    def _decode_present(self, replies: dict[int, tuple[bytes, int]]) -> NDArray[np.int64]:
        """Ticks (map order) from Sync Read replies; a status error byte raises (latched by the caller)."""
        regs, start, ids = self.regs, self._read_start, self.servo_map.ids
        ticks = np.empty(len(ids), dtype=np.int64)
        for k, servo_id in enumerate(ids):
            data, error = replies[servo_id]
            if error:
                self._status_fault(servo_id, error)
            ticks[k] = regs.decode(data, start, Item.PRESENT_POSITION)
        if self.feedback is Feedback.FULL:
            raw_v = np.array([regs.decode(replies[i][0], start, Item.PRESENT_VELOCITY) for i in ids])
            self._current = np.array([regs.decode(replies[i][0], start, Item.PRESENT_CURRENT) for i in ids])
            self._velocity = (raw_v * self._velocity_scale)[self._primary_rows]
        return ticks

    def _status_fault(self, servo_id: int, error: int) -> None:
        c = self.servo_map.channel(servo_id)
        hardware = None
        if error & ALERT_BIT:
            try:
                data, _ = self.link.read(
                    servo_id, self.regs.address(Item.HARDWARE_ERROR_STATUS), 1, what=Item.HARDWARE_ERROR_STATUS.value
                )
                hardware = data[0] if data else None
            except BackendError:
                pass
        text = f"{c.label}: {describe_status(error, hardware)}"
        if error & ALERT_BIT:
            text += "; the servo has turned its torque off. Nothing more is sent to the arm"
        raise BackendError(text, servo_id=servo_id, joint=c.name, hint=Hint.REBOOT if error & ALERT_BIT else None)

    def _arm_watchdog(self) -> None:
        """Arm every servo's Bus Watchdog (with the first command: until then the servos hold still)."""
        for c in self.servo_map.channels:
            self._write(c.servo_id, Item.BUS_WATCHDOG, self._watchdog_units)
        self._armed = True

    def _check_watchdog_gap(self) -> None:
        """After a silence longer than half the watchdog period, look at the servos' Bus Watchdog (see the module
        docstring: re-armed after a stop at rest, a fault after one while moving)."""
        if not self._armed or not self._torque:
            return
        silence = time.monotonic() - self._last_io
        if silence > 0.5 * self._watchdog_s:
            self._rearm_after(silence, self.last_sent_moving)

    def _rearm_after(self, silence: float, moving: bool) -> bool:
        """After ``silence`` s without an instruction, the last command sent having ``moving`` the arm: a fault if
        any servo's Bus Watchdog fired while moving, else re-arm those that fired, count and announce the stop.
        True if any had fired."""
        fired = fired_watchdogs(self.link, self.regs, self.servo_map)
        if not fired:
            return False
        check_watchdog_stop(self.servo_map, fired, moving, silence, self._watchdog_s)
        present = dict(zip(self.servo_map.ids, self._present_ticks().tolist()))
        for servo_id in fired:  # at rest: clear the watchdog error and arm it again
            self._write(servo_id, Item.BUS_WATCHDOG, 0)
            self._write(servo_id, Item.BUS_WATCHDOG, self._watchdog_units)
            self._last_goal[servo_id] = present[servo_id]
        self.watchdog_rearms += 1
        self._notice(
            f"the Bus Watchdog stopped the arm at rest after {silence * 1000:.0f} ms without a command (limit "
            f"{self._watchdog_s * 1000:.0f} ms); re-armed, continuing from where the arm is"
        )
        return True

    def recover_from_stop(self) -> str | None:
        """After a latched :class:`~armctl.errors.WatchdogStop`: watch the arm come to rest (within
        :data:`REST_TICKS` for :data:`REST_SPAN` s, at most :data:`REST_WAIT` s), every servo answering without a
        status error all along (a hardware error is read as one), then clear and re-arm the watchdogs that fired,
        take the servos' goals (the present position they stopped at) as the last sent, and restart the gate from
        the measured joints. None when the arm can be commanded again, else why not (the fault stays latched):
        another fault, torque off, an arm still moving after :data:`REST_WAIT` s, a servo that errs."""
        if not isinstance(self._fault, WatchdogStop):
            return "the fault is not a watchdog stop" if self._fault is not None else "nothing to recover from"
        if self._link is None or not self._torque:
            return "the arm is not connected with torque on"
        poll = min(0.02, self._watchdog_s / 3.0)  # the reads keep the servos that did not fire fed
        try:
            started = still_since = time.monotonic()
            reference = ticks = self._present_ticks()  # where the arm has been, within REST_TICKS, since still_since
            while True:
                time.sleep(poll)
                now, ticks = time.monotonic(), self._present_ticks()
                if int(np.abs(ticks - reference).max()) > REST_TICKS:
                    reference, still_since = ticks, now
                elif now - still_since >= REST_SPAN:
                    break
                if now - started > REST_WAIT:
                    return f"the arm was still moving {REST_WAIT:g} s after the stop"
            present = dict(zip(self.servo_map.ids, ticks.tolist()))
            for servo_id in fired_watchdogs(self.link, self.regs, self.servo_map):
                self._write(servo_id, Item.BUS_WATCHDOG, 0)
                self._write(servo_id, Item.BUS_WATCHDOG, self._watchdog_units)
                self._last_goal[servo_id] = present[servo_id]
        except BackendError as exc:
            self._fault = self._named(exc)  # that is the fault now
            return f"a servo is not healthy ({self._fault})"
        self._fault = None
        self._last_io = time.monotonic()
        self.resync_gate(force=True)
        self.stops_recovered += 1
        return None

    def _sync_write_goal(self, ids: tuple[int, ...], ticks: NDArray[np.int64]) -> None:
        self.link.sync_write(self._encode_goal(ids, ticks))
        self._last_goal.update(zip(ids, ticks.tolist()))
        self._last_io = self.link.sync_write_sent  # when it went out (see _io)

    def _encode_goal(self, ids: tuple[int, ...], ticks: NDArray[np.int64]) -> GroupSyncWrite:
        """The Goal Position GroupSyncWrite, filled with ``ticks`` for ``ids``."""
        writer = self._writer
        writer.clearParam()
        for servo_id, tick in zip(ids, ticks.tolist()):
            writer.addParam(servo_id, list(tick.to_bytes(4, "little", signed=True)))
        return writer

    def _write(self, servo_id: int, item: Item, value: int) -> None:
        error = self.link.write(servo_id, self.regs.address(item), self.regs.encode(item, value), what=item.value)
        if error:
            if error & ALERT_BIT:
                self._status_fault(servo_id, error)
            c = self.servo_map.channel(servo_id)
            raise BackendError(
                f"{c.label} refused {item.value} := {value}: {describe_status(error)}", servo_id=servo_id, joint=c.name
            )

    def _set_torque(self, on: bool) -> None:
        """Every servo at once, confirmed; torque on writes goal := present first (see :func:`switch_torque`)."""
        present = self._present_ticks if on else None
        goals = switch_torque(self.link, self.regs, self.servo_map, on, present, self._status_fault)
        if goals:
            self._last_goal.update(goals)
        self._torque = bool(on)
        self._last_io = time.monotonic()
