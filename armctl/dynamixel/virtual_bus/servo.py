"""One emulated X-series servo: power-up, reboot and factory reset, hardware errors, Bus Watchdog, the side
effects of a write, Reg Write / Action, Clear, and the state shown in the read-only items.

The control-table bytes and the write checks are in :mod:`armctl.dynamixel.virtual_bus.memory`, the motion model in
:mod:`armctl.dynamixel.virtual_bus.profile`; :class:`VirtualServo` extends them (one line of inheritance: memory,
profile, servo).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

from armctl.dynamixel import control_table_data as ctd
from armctl.dynamixel import protocol2 as p2
from armctl.dynamixel.control_table import POSITION_CONTROL_MODES, ControlItem, ControlMode
from armctl.dynamixel.protocol2 import ErrorCode
from armctl.dynamixel.virtual_bus.memory import GOAL_ITEMS
from armctl.dynamixel.virtual_bus.profile import SERVO_SETTINGS, PhysicsHook, ProfileMotion
from armctl.errors import ServoError
from armctl.model.servos import servo_model

__all__ = ["VirtualServoSpec", "VirtualServo", "PortSilence", "FIRMWARE_VERSION", "AMBIENT_TEMPERATURE_C"]

FIRMWARE_VERSION = 48  # reported by Ping and Firmware Version; >= 45 so Fast Sync/Bulk Read are "supported"
AMBIENT_TEMPERATURE_C = 30


@dataclass(frozen=True)
class VirtualServoSpec:
    """One emulated servo: its ID, model name (a key of :data:`armctl.model.servos.SERVO_MODELS`) and start position.

    ``overrides`` sets initial register values by item name after the factory defaults, e.g.
    ``{"Return Delay Time": 0}``; EEPROM overrides survive Reboot, RAM ones do not (like a real servo).
    """

    id: int
    model_name: str
    initial_position_tick: int = 2048
    overrides: Mapping[str, int] = field(default_factory=dict)


@dataclass
class PortSilence:
    """What the bus saw of its port, shared with its servos: while an instruction is processed, the time up to
    which the answering thread saw the port silent (None between instructions). The instruction arrived after it,
    but exactly when is unknown if the thread was not scheduled for a while; a Bus Watchdog fires only on a
    silence that was seen (see :meth:`VirtualServo.update`)."""

    seen_until: float | None = None


class VirtualServo(ProfileMotion):
    """State and control-table memory of one emulated servo. Get it with :meth:`VirtualBus.servo`.

    :meth:`read` / :meth:`write` give direct access by item name for tests (values signed where the item is).
    ``write`` bypasses the servo's access rules unless ``check=True`` (then it raises :class:`ServoError`
    exactly where a bus write would be refused) and always has the servo's side effects (e.g. writing Goal
    Position with torque on starts a move). Writing Present Position moves the shaft (as by hand), Hardware
    Error Status latches those bits (as :meth:`VirtualBus.raise_hardware_error`), Present Temperature /
    Present Input Voltage set the emulated environment.

    Built by the bus, which hands every servo its ``lock`` (held around direct access), its ``physics`` hook (or
    None) and the :class:`PortSilence` it keeps.
    """

    def __init__(
        self,
        spec: VirtualServoSpec,
        now: float,
        *,
        lock: threading.RLock,
        physics: PhysicsHook | None = None,
        silence: PortSilence | None = None,
    ) -> None:
        super().__init__(servo_model(spec.model_name), spec.initial_position_tick, now, physics)
        self.spec = spec
        self._lock = lock
        self._silence = silence if silence is not None else PortSilence()
        self.attached = True  # False after VirtualBus.remove_servo
        self.temperature_c = AMBIENT_TEMPERATURE_C
        self.input_voltage_dv = round(self.model.voltage * 10)
        self._boot_time = now
        self._last_rx: float | None = None
        self._registered: tuple[int, bytes] | None = None
        self._factory_eeprom()
        self._power_on(now)
        # The start position is taken as is (not folded into one turn), as if the shaft had been moved there.
        self._pos = float(spec.initial_position_tick)
        self._store("Goal Position", spec.initial_position_tick)
        self._apply_overrides(spec.overrides, now)

    # ----- direct access by item name

    def read(self, name: str) -> int:
        """Current value of ``name`` (state brought up to date first; Indirect Data reads its target)."""
        with self._lock:
            it = self.item(name)
            self.update(time.monotonic())
            if it.indirect_address is not None:
                return self.read_bytes(it.address, 1)[1][0]
            return self._raw(name)

    def write(self, name: str, value: int, *, check: bool = False) -> None:
        """Set ``name``; see the class docstring for ``check`` and the special items."""
        with self._lock:
            now = time.monotonic()
            it = self.item(name)
            self.update(now)
            if name == "Present Position":
                self._set_position(float(value), now)
            elif name == "Hardware Error Status":
                self._store(name, 0)
                self.raise_hardware_error(int(value), now, respect_shutdown=False)
            elif name == "Present Temperature":
                self.temperature_c = int(value)
            elif name == "Present Input Voltage":
                self.input_voltage_dv = int(value)
            else:
                data = self._encode(it, value)
                code, why = self.write_bytes(it.address, data, now, check=check, apply=True)
                if code:
                    raise ServoError(ErrorCode(code), why)
            self._refresh(now)

    # ----- power-up, reboot, factory reset

    def _factory_eeprom(self, keep: Sequence[str] = ()) -> None:
        saved = {n: self._raw(n) for n in keep if self.has(n)}
        self._load_defaults(eeprom=True)
        self._store("Firmware Version", FIRMWARE_VERSION)
        self._store("Model Number", self.model.model_number)
        for n, v in saved.items():
            self._store(n, v)

    def _power_on(self, now: float) -> None:
        """Power-up / reboot: RAM to defaults, position folded into one turn, goal = present, errors cleared."""
        was_on = self._raw("Torque Enable") == 1
        self._load_defaults(eeprom=False)
        self._fold_position()
        self._vel = 0.0
        self._ongoing = False
        self._profile_bits = 0
        self._registered = None
        self._last_rx = None
        self._boot_time = now
        self._t = now
        self._store("Goal Position", round(self._position(now)))
        self._phys_prev = None
        physics = self._physics
        if physics is not None and was_on:
            physics.set_torque(self.id, False)
        self._refresh(now)

    def _apply_overrides(self, overrides: Mapping[str, int], now: float) -> None:
        for name, value in overrides.items():
            it = self.item(name)
            if name == "Present Position":
                self._set_position(float(value), now)
            elif name == "Hardware Error Status":
                self.raise_hardware_error(int(value), now, respect_shutdown=False)
            else:
                self.write_bytes(it.address, self._encode(it, value), now, check=False, apply=True)
        self._refresh(now)

    def reboot(self, now: float) -> None:
        self.update(now)
        self._power_on(now)

    def factory_reset(self, option: int, now: float) -> None:
        keep = {0xFF: (), 0x01: ("ID",), 0x02: ("ID", "Baud Rate")}.get(option, ("ID",))
        self.update(now)
        self._factory_eeprom(keep)
        self._power_on(now)

    # ----- hardware errors, torque off

    def raise_hardware_error(self, bits: int, now: float, *, respect_shutdown: bool = True) -> int:
        """Latch ``bits`` (only those enabled in Shutdown unless told otherwise); torque goes off. Returns the
        bits latched."""
        self.update(now)
        if respect_shutdown:
            bits &= self._raw("Shutdown")
        bits &= 0xFF
        if not bits:
            return 0
        self._store("Hardware Error Status", self.hardware_error | bits)
        if self._raw("Torque Enable"):
            self._torque_off(now)
        self._refresh(now)
        return bits

    def _torque_off(self, now: float) -> None:
        self._store("Torque Enable", 0)
        self._vel = 0.0
        self._ongoing = False
        physics = self._physics
        if physics is not None:
            physics.set_torque(self.id, False)

    # ----- time: Bus Watchdog, motion, the read-only items

    def update(self, now: float) -> None:
        """Advance the servo to ``now``: watchdog deadline first, then motion. While the bus processes an
        instruction, the watchdog fires only if its deadline passed before the silence the bus saw ended (the
        instruction may have been waiting in the port, unread, while the emulator was not scheduled: a real
        servo would have taken it at once)."""
        if now <= self._t:
            return
        deadline = self.watchdog_deadline()
        seen = self._silence.seen_until
        if deadline is not None and deadline <= (now if seen is None else min(now, seen)):
            self._advance(max(deadline, self._t))
            self._watchdog_fire(max(deadline, self._t))
        self._advance(now)
        self._refresh(now)

    def heard(self, now: float) -> None:
        """An instruction for this servo arrived at ``now``: bring the state up to date, and the Bus Watchdog's
        count starts again."""
        self.update(now)
        self._last_rx = now

    def watchdog_deadline(self) -> float | None:
        """When the Bus Watchdog fires if no instruction comes (s, ``time.monotonic()``), or None when it is off."""
        wd = self._raw("Bus Watchdog")
        if wd <= 0 or not self._raw("Torque Enable") or self._last_rx is None:
            return None
        return self._last_rx + wd * ctd.BUS_WATCHDOG_UNIT_MS / 1000.0

    def _watchdog_fire(self, when: float) -> None:
        self._store("Bus Watchdog", ctd.BUS_WATCHDOG_ERROR)
        mode = self._raw("Operating Mode")
        present = round(self._position(when))
        self._vel = 0.0
        self._ongoing = False
        if mode in POSITION_CONTROL_MODES:
            self._store("Goal Position", present)
            physics = self._physics
            if physics is not None:
                physics.write_goal(self.id, present)
            else:
                self._pos = float(present)
        elif mode == ControlMode.VELOCITY:
            self._store("Goal Velocity", 0)
        elif mode == ControlMode.PWM:
            self._store("Goal PWM", 0)
        elif mode == ControlMode.CURRENT:
            self._store("Goal Current", 0)

    def _refresh(self, now: float) -> None:
        """Write the state into the read-only items."""
        physics = self._physics
        if self._held():
            self._pos, self._vel = self._hand_state(now)
            self._ongoing = False
            self._phys_prev = None
        elif physics is not None:
            pos = float(physics.read_ticks(self.id))
            if self._phys_prev is not None and now > self._phys_prev[1]:
                self._vel = (pos - self._phys_prev[0]) / (now - self._phys_prev[1])
            self._phys_prev = (pos, now)
            if self._ongoing and abs(self._raw("Goal Position") - pos) <= 1.0:
                self._ongoing = False
            self._pos = pos
        pos, vel = self._pos, self._vel
        vel_units = round(vel / self._vel_unit_tps())
        self._store("Present Position", round(pos))
        self._store("Position Trajectory", round(pos))
        self._store("Present Velocity", vel_units)
        self._store("Velocity Trajectory", vel_units)
        pwm_limit = self._raw("PWM Limit")
        pwm = round(vel / self._no_load_tps() * 885.0)
        self._store("Present PWM", max(-pwm_limit, min(pwm_limit, pwm)))
        self._store("Present Current", 0)
        self._store("Present Load", 0)
        self._store("Present Input Voltage", self.input_voltage_dv)
        self._store("Present Temperature", self.temperature_c)
        self._store("Realtime Tick", int((now - self._boot_time) * 1000.0) % 32768)
        torque = self._raw("Torque Enable") == 1
        moving = self._ongoing or abs(vel_units) > self._raw("Moving Threshold")
        self._store("Moving", 1 if moving else 0)
        status = 0
        if torque and self._raw("Operating Mode") in POSITION_CONTROL_MODES:
            status = self._profile_bits
            if self._ongoing:
                status |= ctd.MOVING_STATUS_PROFILE_ONGOING
            elif abs(self._raw("Goal Position") - pos) <= 1.0:
                status |= ctd.MOVING_STATUS_IN_POSITION
        self._store("Moving Status", status)

    # ----- side effects of a write, Reg Write / Action, Clear, status

    def _commit(self, it: ControlItem, value: int, now: float) -> None:
        name = it.name
        old = self._raw(name)
        physics = self._physics
        if name == "Homing Offset" and physics is None:
            self._pos += value - old
        elif name == "Drive Mode" and physics is None and (old ^ value) & ctd.DRIVE_MODE_REVERSE:
            offset = self._raw("Homing Offset")
            self._pos = offset - (self._pos - offset)
        self._store(name, value)
        if name == "Torque Enable":
            if value == 1 and old == 0:
                if self.hardware_error:  # unchecked writes still cannot beat the shutdown
                    self._store(name, 0)
                    return
                if self._raw("Operating Mode") == ControlMode.POSITION:
                    self._fold_position()
                self._vel = 0.0
                self._last_rx = now
                if self._hand is not None and physics is not None:  # the servo takes over where the hand left it
                    setter = getattr(physics, "set_ticks", None)
                    if setter is not None:
                        setter(self.id, self._pos)
                    self._phys_prev = None
                if physics is not None:
                    physics.set_torque(self.id, True)
                if self._raw("Operating Mode") in POSITION_CONTROL_MODES:
                    self._plan(now)
            elif value == 0 and old == 1:
                self._torque_off(now)
        elif name in GOAL_ITEMS:
            if not self._raw("Torque Enable") and self._raw("Drive Mode") & ctd.DRIVE_MODE_TORQUE_ON_BY_GOAL:
                if not self.hardware_error:
                    self._commit(self._map.items["Torque Enable"], 1, now)
                    return
            if (
                name == "Goal Position"
                and self._raw("Torque Enable")
                and self._raw("Operating Mode") in POSITION_CONTROL_MODES
            ):
                self._plan(now)
        elif name == "Operating Mode" and value == ControlMode.POSITION and old != ControlMode.POSITION:
            self._fold_position()
        elif name == "Bus Watchdog":
            self._last_rx = now
        if name in SERVO_SETTINGS and physics is not None:
            self._send_settings()

    def register_write(self, address: int, data: bytes) -> None:
        self._registered = (address, bytes(data))
        self._store("Registered Instruction", 1)

    def action(self, now: float) -> bool:
        if self._registered is None:
            return False
        address, data = self._registered
        self._registered = None
        self._store("Registered Instruction", 0)
        self.write_bytes(address, data, now, check=True, apply=True)
        return True

    def clear_multi_turn(self, now: float) -> int:
        if self._ongoing or abs(self._vel) > 1e-9:
            return ErrorCode.RESULT_FAIL
        self._fold_position()
        if self._raw("Torque Enable") and self._raw("Operating Mode") in POSITION_CONTROL_MODES:
            # The goal is not rewritten by Clear; keep the servo where it is rather than unwinding turns.
            self._store("Goal Position", round(self._pos))
            self._plan(now)
        return ErrorCode.NONE

    def error_byte(self, code: int) -> int:
        return (code & 0x7F) | (p2.ALERT_BIT if self.hardware_error else 0)

    @property
    def secondary_id(self) -> int:
        """The Secondary(Shadow) ID register (253 ~ 255: none)."""
        return self._raw("Secondary(Shadow) ID")

    @property
    def return_delay(self) -> float:
        """The Return Delay Time, s."""
        return self._raw("Return Delay Time") * ctd.RETURN_DELAY_UNIT_US * 1e-6

    def may_answer(self, kind: str) -> bool:
        """Status Return Level: 0 ping only, 1 ping and reads, 2 everything."""
        level = self._raw("Status Return Level")
        return kind == "ping" or (kind == "read" and level >= 1) or level >= 2
