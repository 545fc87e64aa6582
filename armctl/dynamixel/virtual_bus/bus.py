"""``VirtualBus``: the pty, the answering thread and its timing, fault injection and the packet log.

See :mod:`armctl.dynamixel.virtual_bus` for what the emulated servos do; the instructions are answered in
:mod:`armctl.dynamixel.virtual_bus.instructions`.
"""

from __future__ import annotations

import os
import select
import selectors
import threading
import time
import tty
from collections import deque
from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from armctl.dynamixel import control_table_data as ctd
from armctl.dynamixel.control_table import ControlMode
from armctl.dynamixel.packet_stream import CorruptPacket, PacketStreamParser, RawPacket
from armctl.dynamixel.protocol2 import Instruction
from armctl.dynamixel.servo_map import ServoMap
from armctl.dynamixel.virtual_bus.hand import Hand
from armctl.dynamixel.virtual_bus.instructions import Reply, answer, answer_corrupt
from armctl.dynamixel.virtual_bus.line_speed import line_speed, set_line_speed
from armctl.dynamixel.virtual_bus.log import LoggedPacket, WriteRecord, write_spans
from armctl.dynamixel.virtual_bus.profile import PhysicsHook
from armctl.dynamixel.virtual_bus.registry import ServoRegistry
from armctl.dynamixel.virtual_bus.servo import PortSilence, VirtualServo, VirtualServoSpec

if TYPE_CHECKING:
    from armctl.model.arm import Arm

__all__ = ["VirtualBus"]


class VirtualBus:
    """An emulated bus of X-series servos on a pty; see :mod:`armctl.dynamixel.virtual_bus` for what is emulated.

    ``servos`` is a list of :class:`VirtualServoSpec`. The pty is created at construction (:attr:`port` is known
    at once); :meth:`start` launches the answering thread (done by ``with VirtualBus(...) as bus``).
    ``emulate_byte_timing`` delays each reply by its wire time, 10 bits per byte at ``baudrate``, and the
    processing of each instruction by the instruction's wire time. ``emulate_baud_rate``: bytes sent while the
    client's port is set to another rate than ``baudrate`` are ignored, as servos at another rate cannot read
    them (:mod:`~armctl.dynamixel.virtual_bus.line_speed`; the pty starts at ``baudrate``). ``physics`` replaces
    the kinematic profile model (see :class:`PhysicsHook`). ``hand`` (a :class:`Hand`) moves the servos it holds
    as a hand moving the limp arm, from the first instruction received (:mod:`~armctl.dynamixel.virtual_bus.hand`).
    The packet log keeps the last ``max_log`` instructions.
    """

    def __init__(
        self,
        servos: Iterable[VirtualServoSpec],
        *,
        baudrate: int = 1_000_000,
        emulate_byte_timing: bool = False,
        emulate_baud_rate: bool = True,
        physics: PhysicsHook | None = None,
        hand: Hand | None = None,
        max_log: int = 200_000,
    ):
        self.baudrate = baudrate
        self.emulate_byte_timing = emulate_byte_timing
        self.emulate_baud_rate = emulate_baud_rate
        self.ignored_bytes = 0  # bytes sent at another rate than the bus's (emulate_baud_rate), never read
        self._lock = threading.RLock()
        # While an instruction is processed: the time up to which the answering thread saw the port silent
        # (see PortSilence); the servos read it.
        self._silence = PortSilence()
        self._registry = ServoRegistry()
        now = time.monotonic()
        baud_index = next((k for k, v in ctd.BAUD_RATES.items() if v == baudrate), None)
        for spec in servos:
            if any(s.spec.id == spec.id for s in self._registry):
                raise ValueError(f"duplicate servo ID {spec.id}")
            overrides = dict(spec.overrides)
            overrides.setdefault("ID", spec.id)
            if baud_index is not None:
                overrides.setdefault("Baud Rate", baud_index)
            if "Torque Enable" in overrides:  # last: after the EEPROM items, which torque on locks
                overrides["Torque Enable"] = overrides.pop("Torque Enable")
            full = VirtualServoSpec(spec.id, spec.model_name, spec.initial_position_tick, overrides)
            servo = VirtualServo(full, now, lock=self._lock, physics=physics, silence=self._silence)
            if hand is not None and hand.holds(spec.id):
                servo.attach_hand(hand, spec.id)
            self._registry.add(servo)
        self.hand = hand
        self._log: deque[LoggedPacket] = deque(maxlen=max_log)
        self._drop: dict[int | None, int] = {}
        self._corrupt: dict[int | None, int] = {}
        self._parser = PacketStreamParser()
        self.corrupt_instructions = 0  # instruction frames with a bad CRC seen on the bus
        self._master_fd, self._slave_fd = os.openpty()
        tty.setraw(self._master_fd)
        tty.setraw(self._slave_fd)
        set_line_speed(self._slave_fd, baudrate)  # a client that sets no rate talks at the bus's
        self.port: str = os.ttyname(self._slave_fd)
        self._wake_r, self._wake_w = os.pipe()
        self._thread: threading.Thread | None = None
        self._stopping = threading.Event()
        self._closed = False
        self.port_closed = False
        self.thread_error: BaseException | None = None  # first exception raised while serving, if any

    # ----- construction from an arm description

    @classmethod
    def from_servo_map(cls, servo_map: ServoMap, *, powered_at: ArrayLike | None = None, **kwargs: Any) -> VirtualBus:
        """A bus holding every servo of ``servo_map``, each at its zero tick (the arm powers up at q = 0); a
        servo in Extended Position mode starts in Operating Mode 4. The direction of each servo is the
        controller's business, not the servo's. Keyword arguments go to the constructor.

        ``powered_at`` (joints (n,) rad, the gripper at 0): the servos stand there, set up as a controller's first
        connect leaves them (Position Limits = the joint limits' ticks, Return Delay Time 0), with torque on and
        Goal Position = Present Position, holding: an arm after its first torque-on."""
        specs = []
        for c in servo_map.channels:
            overrides: dict[str, int] = {"Operating Mode": ControlMode.EXTENDED_POSITION} if c.extended else {}
            tick = c.zero_tick
            if powered_at is not None:
                q = np.asarray(powered_at, dtype=float)
                tick = c.to_tick(float(q[c.index]) if c.index < q.size else 0.0)
                if not c.extended:
                    overrides["Min Position Limit"], overrides["Max Position Limit"] = c.tick_range
                    tick = min(max(tick, c.tick_range[0]), c.tick_range[1])
                overrides["Return Delay Time"] = 0
                overrides["Torque Enable"] = 1
            specs.append(VirtualServoSpec(c.servo_id, c.model.name, tick, overrides))
        return cls(specs, **kwargs)

    @classmethod
    def from_arm(cls, arm: Arm, *, powered: bool = False, **kwargs: Any) -> VirtualBus:
        """A bus holding every servo of ``arm``, from its servo map as configured (:meth:`from_servo_map`; a
        calibration file does not apply: the emulated servos *are* the configured ones), at the config's baud rate
        unless ``baudrate`` is given. An arm whose joints have no servos (a textbook chain) gives an empty bus.
        ``powered``: the servos hold the home pose with torque on (``from_servo_map``'s ``powered_at``)."""
        kwargs.setdefault("baudrate", arm.bus.baudrate)
        if all(joint.servo is None for joint in arm.joints):
            return cls([], **kwargs)
        return cls.from_servo_map(ServoMap.from_arm(arm), powered_at=arm.home if powered else None, **kwargs)

    # ----- lifecycle

    def start(self) -> VirtualBus:
        """Start answering (idempotent)."""
        if self._closed:
            raise RuntimeError("this VirtualBus has been stopped")
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name=f"VirtualBus({self.port})", daemon=True)
            self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the thread and close every file descriptor (idempotent)."""
        self._shutdown()

    def close_port(self) -> None:
        """Fault: the master end goes away (like unplugging the adapter). Reads on the port then fail."""
        self.port_closed = True
        self._shutdown()

    def _shutdown(self) -> None:
        with self._lock:
            if self._closed:
                return
            self._closed = True
        self._stopping.set()
        try:
            os.write(self._wake_w, b"x")
        except OSError:
            pass
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=5.0)
        for fd in (self._master_fd, self._slave_fd, self._wake_r, self._wake_w):
            try:
                os.close(fd)
            except OSError:
                pass

    def __enter__(self) -> VirtualBus:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    # ----- direct state access

    def servo(self, servo_id: int) -> VirtualServo:
        """The servo whose ID register is ``servo_id`` (removed servos included)."""
        with self._lock:
            found = self._registry.find(servo_id)
        if found is None:
            raise KeyError(f"no virtual servo with ID {servo_id}")
        return found

    @property
    def servos(self) -> list[VirtualServo]:
        with self._lock:
            return list(self._registry)

    @property
    def ids(self) -> list[int]:
        with self._lock:
            return sorted(s.id for s in self._registry)

    def set_present_position_tick(self, servo_id: int, tick: int) -> None:
        """Move the shaft to ``tick`` (Present Position units), e.g. by hand with torque off."""
        self.servo(servo_id).write("Present Position", tick)

    # ----- fault injection

    def drop_replies(self, n: int = 1, servo_id: int | None = None) -> None:
        """The next ``n`` status packets (of ``servo_id``, or of any servo) are not sent."""
        with self._lock:
            self._drop[servo_id] = self._drop.get(servo_id, 0) + n

    def corrupt_replies(self, n: int = 1, servo_id: int | None = None) -> None:
        """The next ``n`` status packets (of ``servo_id``, or of any servo) are sent with a wrong CRC."""
        with self._lock:
            self._corrupt[servo_id] = self._corrupt.get(servo_id, 0) + n

    def raise_hardware_error(self, servo_id: int, bits: int, *, respect_shutdown: bool = True) -> int:
        """Latch Hardware Error Status ``bits`` (e.g. ``HardwareError.OVERLOAD``) on a servo: torque off, alert
        bit on every status until Reboot. Bits not enabled in Shutdown are ignored unless
        ``respect_shutdown=False``. Returns the bits latched."""
        with self._lock:
            return self.servo(servo_id).raise_hardware_error(
                int(bits), time.monotonic(), respect_shutdown=respect_shutdown
            )

    def remove_servo(self, servo_id: int) -> None:
        """The servo drops off the bus: it neither answers nor executes instructions (it keeps its state)."""
        with self._lock:
            self.servo(servo_id).attached = False

    def restore_servo(self, servo_id: int) -> None:
        with self._lock:
            self.servo(servo_id).attached = True

    # ----- log

    @property
    def log(self) -> list[LoggedPacket]:
        """Copy of every valid instruction packet received, in order."""
        with self._lock:
            return list(self._log)

    def clear_log(self) -> None:
        with self._lock:
            self._log.clear()

    def writes_to(
        self, address: int | str, servo_id: int | None = None, *, since: float | None = None
    ) -> list[WriteRecord]:
        """Writes (Write, Reg Write, Sync Write, Bulk Write) whose data covers ``address`` (an int, or an item
        name resolved with the first servo's control table), optionally only for ``servo_id`` and after ``since``."""
        if isinstance(address, str):
            with self._lock:
                address = next(iter(self._registry)).item(address).address
        out: list[WriteRecord] = []
        for pkt in self.log:
            if since is not None and pkt.time < since:
                continue
            for span in write_spans(pkt):
                covered = span.address <= address < span.address + len(span.data)
                if covered and (servo_id is None or span.servo_id == servo_id):
                    out.append(WriteRecord(pkt.time, span.servo_id, pkt.instruction, span.address, span.data))
        return out

    # ----- the answering thread

    def _run(self) -> None:
        sel = selectors.DefaultSelector()
        sel.register(self._master_fd, selectors.EVENT_READ)
        sel.register(self._wake_r, selectors.EVENT_READ)
        try:
            looked = time.monotonic()
            while not self._stopping.is_set():
                # with nothing waiting in the port, the bus has seen silence up to here, and no further,
                # whatever comes in while this thread waits (or is not scheduled, on a busy machine)
                if not self._input_pending():
                    looked = time.monotonic()
                events = sel.select(self._next_timeout())
                for key, _ in events:
                    if key.fd == self._wake_r:
                        continue
                    try:
                        chunk = os.read(self._master_fd, 65536)
                    except OSError:
                        time.sleep(0.005)
                        continue
                    t_rx = time.monotonic()
                    if self._wrong_rate():
                        self.ignored_bytes += len(chunk)
                        self._parser = PacketStreamParser()  # what came before is cut short: garbage too
                        continue
                    for packet in self._parser.feed(chunk):
                        self._silence.seen_until = looked
                        try:
                            replies = self._process(packet, t_rx)
                        except Exception as exc:  # an emulator bug: keep serving, report it
                            self.thread_error = self.thread_error or exc
                            replies = []
                        finally:
                            self._silence.seen_until = None
                        if replies:
                            self._send(replies, t_rx, len(packet.raw))
                        if self._stopping.is_set():
                            break
                self._tick()
        except BaseException as exc:  # pragma: no cover - surfaced through thread_error
            self.thread_error = self.thread_error or exc
        finally:
            sel.close()

    def _next_timeout(self) -> float:
        with self._lock:
            deadlines = [d for s in self._registry if (d := s.watchdog_deadline()) is not None]
        if not deadlines:
            return 0.25
        return max(0.0, min(0.25, min(deadlines) - time.monotonic() + 0.0005))

    def _tick(self) -> None:
        """Fire due Bus Watchdogs even when nobody looks at those servos — unless an instruction is waiting
        unread: after the process was not scheduled for a while, a wait can end "timed out" with data pending,
        which came in before now and is to be taken first."""
        now = time.monotonic()
        with self._lock:
            due = [s for s in self._registry if (d := s.watchdog_deadline()) is not None and d <= now]
        if not due or self._input_pending():
            return
        with self._lock:
            for s in due:
                s.update(now)

    def _wrong_rate(self) -> bool:
        """Whether the client's port is set to another rate than the bus's (only with ``emulate_baud_rate``)."""
        if not self.emulate_baud_rate:
            return False
        speed = line_speed(self._slave_fd)
        return speed is not None and speed != self.baudrate

    def _input_pending(self) -> bool:
        try:
            return bool(select.select([self._master_fd], [], [], 0.0)[0])
        except (OSError, ValueError):
            return False

    def _byte_time(self) -> float:
        return 10.0 / self.baudrate

    def _send(self, replies: list[Reply], t_rx: float, instruction_len: int) -> None:
        due = t_rx + (instruction_len * self._byte_time() if self.emulate_byte_timing else 0.0)
        for reply in replies:
            due += reply.delay
            if self.emulate_byte_timing:
                due += len(reply.data) * self._byte_time()
            wait = due - time.monotonic()
            if wait > 0:
                if self._stopping.wait(wait):
                    return
            if not reply.data:
                continue
            try:
                os.write(self._master_fd, reply.data)
            except OSError:
                return

    # ----- instruction processing (returns the replies to send)

    def _process(self, packet: RawPacket | CorruptPacket, now: float) -> list[Reply]:
        with self._lock:
            if isinstance(packet, CorruptPacket):
                self.corrupt_instructions += 1
                return self._finish(answer_corrupt(self._registry, packet, now))
            if packet.instruction == Instruction.STATUS:
                return []  # another device's answer
            if self.hand is not None:
                self.hand.start(now)  # the hand starts moving at the first instruction
            self._log.append(LoggedPacket(now, packet.id, packet.instruction, packet.params))
            return self._finish(answer(self._registry, packet, now))

    # ----- reply faults

    def _take(self, table: dict[int | None, int], servo_ids: Sequence[int]) -> bool:
        for sid in servo_ids:
            if table.get(sid, 0) > 0:
                table[sid] -= 1
                return True
        if table.get(None, 0) > 0:
            table[None] -= 1
            return True
        return False

    def _finish(self, replies: list[Reply]) -> list[Reply]:
        """Apply the drop/corrupt faults to the replies about to be sent."""
        out = []
        for reply in replies:
            ids = reply.servo_ids or ((reply.servo_id,) if reply.servo_id is not None else ())
            if self._take(self._drop, ids):
                out.append(Reply(reply.servo_id, b"", reply.delay))  # the time still passes
                continue
            if self._take(self._corrupt, ids) and len(reply.data) >= 2:
                data = bytearray(reply.data)
                data[-1] ^= 0xA5
                data[-2] ^= 0x5A
                reply = Reply(reply.servo_id, bytes(data), reply.delay)
            out.append(reply)
        return out
