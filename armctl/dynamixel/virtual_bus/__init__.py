"""An emulated DYNAMIXEL Protocol 2.0 bus of X-series servos on a pseudo-terminal.

``VirtualBus`` opens a pty pair; :attr:`VirtualBus.port` is the slave path (``/dev/pts/N``) to hand to
``dynamixel_sdk.PortHandler``. A background thread reads instruction packets from the master end and answers
as X-series servos do (ROBOTIS e-Manual, "DYNAMIXEL Protocol 2.0" and the model control-table pages):

* instructions: Ping (unicast and broadcast, every servo answering in ID order after its Return Delay Time),
  Read, Write, Reg Write, Action, Factory Reset, Reboot, Clear (multi-turn), Sync Read/Write, Bulk Read/Write,
  Fast Sync Read and Fast Bulk Read (one 0xFE status packet built from every servo's segment, as SDK 4.1.0's
  ``fastSyncRead``/``fastBulkRead`` expect). Control Table Backup (0x20) is answered with an instruction error.
* a full control-table memory per servo (:func:`armctl.dynamixel.control_table.control_table`: addresses and sizes
  from the SDK's model files, defaults, access and ranges from the e-Manual), Indirect Address/Data mapping included;
* errors: access error for read-only/undefined addresses or EEPROM writes with torque on, data length error for
  partial writes of an item, data range / data limit errors (Goal Position outside the position limits in
  Position Control Mode is a data limit error and is not applied), result fail when torque cannot be enabled;
* Status Return Level, Return Delay Time (2 us units), Secondary(Shadow) ID (acts, never answers, no EEPROM);
* Hardware Error Status: latched, alert bit 0x80 in every status packet, torque forced off; only Reboot clears it;
* Bus Watchdog (address 98, 20 ms units): with torque on, no instruction for the servo within the set time stops
  it (goal := present position / goal velocity := 0, immediately) and the item becomes -1; goal items then reject
  writes with a data range error until Bus Watchdog is written 0;
* motion: with torque on the servo drives to Goal Position along the velocity-based profile (Profile Velocity and
  Profile Acceleration, 0 meaning unlimited, i.e. the model's no-load speed / infinite acceleration) or the
  time-based profile (Drive Mode bit 2), with velocity override; Velocity Control Mode follows Goal Velocity with
  Profile Acceleration; Present Position/Velocity, Position/Velocity Trajectory, Moving and Moving Status follow.
  Turning torque on makes the servo head for the Goal Position it holds (which starts equal to Present Position at
  power-up/reboot). Present Input Voltage reads the model's nominal voltage, Present Temperature 30 degC.

* a hand (:class:`Hand`, ``VirtualBus(..., hand=...)``): the limp arm moved along a trajectory file from the first
  instruction received, its servos reporting the positions (and velocities) it imposes
  (:mod:`~armctl.dynamixel.virtual_bus.hand`; ``armctl sim-bus --hand FILE``).

State advances lazily from ``time.monotonic()`` whenever a servo is touched (and the bus thread wakes for pending
watchdog deadlines). An optional *physics* object (see :class:`PhysicsHook`) can replace the kinematic model.

Choices where the e-Manual is silent: a write that changes ID is answered with the ID it was sent to; a write
of Status Return Level is answered (or not) under the new level; Action is answered like any write (SDK 4.1.0's
``action()`` does not wait for that packet); servos after a missing one in a Fast Sync/Bulk Read chain stay
silent (the answer stops short of its length field); a write is checked completely before any byte is applied;
Reboot answers before rebooting (alert bit still set).

Baud rate: the bus answers only a client whose port is set to the bus's rate (a pty carries no bit rate, but the
rate a client sets on it can be read back: :mod:`~armctl.dynamixel.virtual_bus.line_speed`); writing the Baud
Rate register does not change it (it is only stored).

Not emulated: current/PWM dynamics
(Present Current/Load read 0, Present PWM is proportional to speed), the e-Manual's 1.5 ms inter-byte timeout.

Fault injection (thread-safe): :meth:`VirtualBus.drop_replies`, :meth:`~VirtualBus.corrupt_replies`,
:meth:`~VirtualBus.raise_hardware_error`, :meth:`~VirtualBus.remove_servo` / :meth:`~VirtualBus.restore_servo`,
:meth:`~VirtualBus.close_port`. Every valid instruction packet is logged in :attr:`VirtualBus.log`;
:meth:`VirtualBus.writes_to` lists the writes that touched an address.

Layout, bottom up (each module imports only those before it): :mod:`~armctl.dynamixel.virtual_bus.hand` (the
hand's positions from a trajectory and the servo map), :mod:`~armctl.dynamixel.virtual_bus.memory`
(control-table memory map and write checks), :mod:`~armctl.dynamixel.virtual_bus.profile` (``PhysicsHook`` and the
profile model), :mod:`~armctl.dynamixel.virtual_bus.servo` (``VirtualServo``: power-up, errors, watchdog, write side
effects), :mod:`~armctl.dynamixel.virtual_bus.registry` (which servos an instruction addresses),
:mod:`~armctl.dynamixel.virtual_bus.instructions` (decoding and answering each instruction),
:mod:`~armctl.dynamixel.virtual_bus.log` (``LoggedPacket``, ``WriteRecord``) and
:mod:`~armctl.dynamixel.virtual_bus.bus` (``VirtualBus``: pty, thread, timing, fault injection, log).
"""

from armctl.dynamixel.virtual_bus.bus import VirtualBus
from armctl.dynamixel.virtual_bus.hand import Hand
from armctl.dynamixel.virtual_bus.log import LoggedPacket, WriteRecord
from armctl.dynamixel.virtual_bus.profile import PhysicsHook
from armctl.dynamixel.virtual_bus.servo import AMBIENT_TEMPERATURE_C, FIRMWARE_VERSION, VirtualServo, VirtualServoSpec
from armctl.errors import ServoError

__all__ = [
    "VirtualServoSpec",
    "PhysicsHook",
    "ServoError",
    "LoggedPacket",
    "WriteRecord",
    "VirtualServo",
    "VirtualBus",
    "Hand",
    "FIRMWARE_VERSION",
    "AMBIENT_TEMPERATURE_C",
]
