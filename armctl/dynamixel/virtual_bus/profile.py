"""Motion of an emulated servo: the :class:`PhysicsHook` a simulator implements, and the default profile model.

:class:`ProfileMotion` is the part of :class:`~armctl.dynamixel.virtual_bus.servo.VirtualServo` that moves the shaft:
the velocity-based and time-based profiles toward Goal Position (Profile Velocity / Profile Acceleration, 0 meaning
the model's no-load speed / infinite acceleration), Velocity and PWM Control Mode, and the hand-off to a
:class:`PhysicsHook` when one is installed on the bus.
"""

from __future__ import annotations

import math
from typing import Protocol, runtime_checkable

from armctl.dynamixel import control_table_data as ctd
from armctl.dynamixel.control_table import POSITION_CONTROL_MODES, ControlMode
from armctl.dynamixel.virtual_bus.hand import Hand
from armctl.dynamixel.virtual_bus.memory import ControlTableMemory
from armctl.model.servos import ServoModel

__all__ = ["PhysicsHook", "ProfileMotion", "SERVO_SETTINGS"]

_INF = math.inf

# The registers a physics hook with ``servo_settings`` is handed (X-series position controller: the feed-forward
# gains of "Position PID Gain, Feedforward 1st/2nd Gains"), before every goal and whenever one of them is written.
SERVO_SETTINGS = ("Feedforward 1st Gain", "Feedforward 2nd Gain")


@runtime_checkable
class PhysicsHook(Protocol):
    """What a simulator (e.g. the MuJoCo twin) implements to drive the emulated servos instead of the profile model.

    Ticks are in Present Position units (what the servo reports: homing offset and drive-mode direction applied).
    ``write_goal`` is called whenever a servo's goal becomes effective (Goal Position write with torque on, torque
    turned on, Action, watchdog stop); ``set_torque`` on every Torque Enable change (including the forced torque
    off of a hardware error, and Reboot). ``read_ticks`` is polled whenever Present Position is needed; Present
    Velocity is its finite difference. Optionally ``set_ticks(servo_id, tick)`` supports
    :meth:`VirtualBus.set_present_position_tick`, and ``servo_settings(servo_id, {name: value})`` receives the
    registers in :data:`SERVO_SETTINGS` before every ``write_goal`` and whenever one of them is written, so that
    a simulator can run the servo's own controller. The methods are called from the bus thread (or the caller of
    a direct-access method) with the bus lock held: they must return promptly and must not wait on a thread that
    is itself calling into the bus. Power-up folding of the position into one turn is left to the simulator.
    """

    def read_ticks(self, servo_id: int) -> float: ...

    def write_goal(self, servo_id: int, tick: int) -> None: ...

    def set_torque(self, servo_id: int, on: bool) -> None: ...


class ProfileMotion(ControlTableMemory):
    """The control-table memory of a ``model`` servo with its motion: the shaft at ``position`` ticks, at rest, at
    time ``now`` (s), moved by the profile model or, when ``physics`` is given, by that simulator."""

    def __init__(self, model: ServoModel, position: float, now: float, physics: PhysicsHook | None) -> None:
        super().__init__(model)
        self._physics = physics
        self._pos = float(position)  # Present Position, ticks (unrounded)
        self._vel = 0.0  # ticks/s
        self._t = now  # the time the state above holds for
        self._vmax = self._no_load_tps()  # the profile's velocity (ticks/s) and acceleration (ticks/s²) limits
        self._amax = _INF
        self._ongoing = False  # a profile is under way
        self._profile_bits = 0  # Moving Status profile type
        self._phys_prev: tuple[float, float] | None = None  # (ticks, time) of the last physics read
        self._hand: Hand | None = None  # a hand moving this servo (see attach_hand)
        self._hand_id = 0  # the servo's id in the hand's servo map

    def attach_hand(self, hand: Hand, servo_id: int) -> None:
        """``hand`` moves this servo (its channel ``servo_id``): Present Position/Velocity are what it imposes,
        always for a joint's servo, while torque is off for the gripper's (:mod:`~armctl.dynamixel.virtual_bus.hand`)."""
        self._hand, self._hand_id = hand, servo_id

    def _held(self) -> bool:
        """Whether a hand imposes this servo's position now."""
        hand = self._hand
        if hand is None:
            return False
        return not (hand.yields_to_torque(self._hand_id) and self._raw("Torque Enable"))

    def _hand_state(self, now: float) -> tuple[float, float]:
        """(ticks, ticks/s) the hand imposes at ``now``."""
        assert self._hand is not None
        return self._hand.ticks(self._hand_id, now)

    def _no_load_tps(self) -> float:
        return self.model.no_load_speed * self.model.ticks_per_rad

    def _vel_unit_tps(self) -> float:
        """ticks/s per unit of Profile Velocity / Goal Velocity / Present Velocity."""
        return ctd.VELOCITY_UNIT_RPM / 60.0 * self.model.ticks_per_rev

    def _acc_unit_tps2(self) -> float:
        return ctd.ACCELERATION_UNIT_RPM2 / 3600.0 * self.model.ticks_per_rev

    def _position(self, now: float) -> float:
        if self._held():
            return self._hand_state(now)[0]
        physics = self._physics
        if physics is None:
            return self._pos
        return float(physics.read_ticks(self.id))

    def _fold_position(self) -> None:
        """Reset Present Position to an absolute value within one turn (homing offset still applied)."""
        if self._physics is not None:
            return
        offset = self._raw("Homing Offset")
        self._pos = math.fmod(self._pos - offset, self.model.ticks_per_rev)
        if self._pos < 0:
            self._pos += self.model.ticks_per_rev
        self._pos += offset

    def _set_position(self, tick: float, now: float) -> None:
        if self._held():  # the hand holding the shaft wins
            return
        physics = self._physics
        if physics is not None:
            setter = getattr(physics, "set_ticks", None)
            if setter is None:
                raise NotImplementedError("the physics hook has no set_ticks(servo_id, tick)")
            setter(self.id, tick)
            self._phys_prev = None
            return
        self._pos = float(tick)
        self._vel = 0.0
        if self._raw("Torque Enable") and self._raw("Operating Mode") in POSITION_CONTROL_MODES:
            self._plan(now)

    def _plan(self, now: float) -> None:
        """Start a profile toward Goal Position from the present state (velocity override keeps ``_vel``)."""
        goal = self._raw("Goal Position")
        physics = self._physics
        if physics is not None:
            self._send_settings()
            physics.write_goal(self.id, goal)
            self._ongoing = True
            return
        pv, pa = self._raw("Profile Velocity"), self._raw("Profile Acceleration")
        vmax_phys = self._no_load_tps()
        dist = abs(goal - self._pos)
        if self._raw("Drive Mode") & ctd.DRIVE_MODE_TIME_BASED:
            if pv == 0:
                vmax, amax, kind = vmax_phys, _INF, "none"
            else:
                t3 = pv / 1000.0
                t1 = min(pa, pv / 2.0) / 1000.0
                vmax = dist / (t3 - t1) if t3 > t1 else vmax_phys
                amax = vmax / t1 if t1 > 0 else _INF
                kind = "rectangular" if t1 == 0 else ("triangular" if 2 * t1 >= t3 else "trapezoidal")
        else:
            if pv == 0:
                vmax, amax, kind = vmax_phys, _INF, "none"
            else:
                limit = self._raw("Velocity Limit")
                vmax = min(pv, limit if limit > 0 else pv) * self._vel_unit_tps()
                amax = pa * self._acc_unit_tps2() if pa > 0 else _INF
                if amax == _INF:
                    kind = "rectangular"
                else:
                    kind = "triangular" if dist < vmax * vmax / amax else "trapezoidal"
        self._vmax = max(min(vmax, vmax_phys), 1e-9)
        self._amax = amax
        self._profile_bits = ctd.MOVING_STATUS_PROFILE_TYPE[kind]
        self._ongoing = dist > 0 or self._vel != 0.0

    def _send_settings(self) -> None:
        """Hand the controller's registers (:data:`SERVO_SETTINGS`) to a physics hook that wants them."""
        setter = getattr(self._physics, "servo_settings", None)
        if setter is not None:
            setter(self.id, {name: self._raw(name) for name in SERVO_SETTINGS if self.has(name)})

    def _advance(self, t: float) -> None:
        dt = t - self._t
        if dt <= 0:
            return
        self._t = t
        if self._held():
            self._pos, self._vel = self._hand_state(t)
            self._ongoing = False
            return
        if self._physics is not None:
            return
        if not self._raw("Torque Enable"):
            self._vel = 0.0
            self._ongoing = False
            return
        mode = self._raw("Operating Mode")
        if mode in POSITION_CONTROL_MODES:
            self._integrate_position(dt)
        elif mode == ControlMode.VELOCITY:
            self._integrate_velocity(dt, self._raw("Goal Velocity") * self._vel_unit_tps())
        elif mode == ControlMode.PWM:
            self._integrate_velocity(dt, self._raw("Goal PWM") / 885.0 * self._no_load_tps(), instant=True)
        else:  # current control: no load model, the shaft does not move
            self._vel = 0.0

    def _integrate_position(self, dt: float) -> None:
        goal = float(self._raw("Goal Position"))
        vmax, amax = self._vmax, self._amax
        pos, vel = self._pos, self._vel
        remaining = dt
        steps = 0
        while remaining > 0:
            err = goal - pos
            if abs(err) < 1e-6 and abs(vel) < 1e-6:
                pos, vel = goal, 0.0
                break
            direction = 1.0 if err > 0 else -1.0
            if amax == _INF:
                travel = vmax * remaining
                if travel >= abs(err):
                    pos, vel = goal, 0.0
                else:
                    pos += direction * travel
                    vel = direction * vmax
                break
            h = min(remaining, 0.001) if steps < 200_000 else remaining
            v_des = direction * min(vmax, math.sqrt(2.0 * amax * abs(err)))
            dv = max(-amax * h, min(amax * h, v_des - vel))
            v_new = vel + dv
            step = 0.5 * (vel + v_new) * h
            if step * direction >= abs(err) and vel * direction >= 0:
                pos, vel = goal, 0.0
                break
            pos += step
            vel = v_new
            remaining -= h
            steps += 1
        self._pos, self._vel = pos, vel
        if pos == goal and vel == 0.0:
            self._ongoing = False

    def _integrate_velocity(self, dt: float, target: float, instant: bool = False) -> None:
        cap = self._no_load_tps()
        target = max(-cap, min(cap, target))
        pa = self._raw("Profile Acceleration")
        if instant or pa == 0:
            amax = _INF
        elif self._raw("Drive Mode") & ctd.DRIVE_MODE_TIME_BASED:
            amax = abs(target) / (pa / 1000.0) if target else _INF
        else:
            amax = pa * self._acc_unit_tps2()
        v0 = self._vel
        if amax == _INF or amax == 0:
            self._vel = target
            self._pos += target * dt
        else:
            t_reach = abs(target - v0) / amax
            if t_reach >= dt:
                v1 = v0 + math.copysign(amax * dt, target - v0)
                self._pos += 0.5 * (v0 + v1) * dt
                self._vel = v1
            else:
                self._pos += 0.5 * (v0 + target) * t_reach + target * (dt - t_reach)
                self._vel = target
        self._ongoing = False
        self._profile_bits = 0
