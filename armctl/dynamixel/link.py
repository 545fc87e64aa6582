"""One Dynamixel Protocol 2.0 bus through ROBOTIS's ``dynamixel_sdk``: exclusive port, bounded retries, status decoding.

:class:`Link` wraps the SDK's ``PortHandler`` and ``PacketHandler(2.0)`` (and ``GroupSyncRead``/``GroupSyncWrite``)
with what a controller needs on top:

* the port is opened with an exclusive lock (pyserial's ``exclusive=True``, an ``flock`` on the device), so a second
  armctl on the same bus gets a clear :class:`~armctl.errors.BackendError` instead of garbled packets;
* every transaction that expects an answer is retried up to ``retries`` times on a timeout or a corrupt reply (the
  SDK's packet timeout is 2 × 16 ms + 2 ms, shorter than the 30–55 ms thread stalls some machines show, so one
  isolated spurious timeout must not be a fault), then raises :class:`CommunicationError` naming the servo. The
  first attempt waits the SDK's timeout (a packet lost to line noise costs 34 ms); retry k waits k times that, and
  at least :data:`RETRY_TIMEOUTS_MS` (0.25 s, then 0.5 s): an emulated bus (``armctl sim-bus``,
  :class:`~armctl.dynamixel.virtual_bus.VirtualBus`) is a program that a loaded host may not run for over half a
  second while armctl waits (measured: 0.66 s at load 12 on 2 cores), as a real servo never is;
* a timeout counts only the time the link was watching the port: each gap between two looks counts at most
  :data:`STALL_CAP_S`. A gap longer than that is the host not running armctl (a loaded machine, a busy Raspberry
  Pi: pauses of 0.1–1 s), not the bus being silent: a real servo's answer waits in the port meanwhile, and an
  emulated one (``armctl sim-bus``, :class:`~armctl.dynamixel.virtual_bus.VirtualBus`) may not have been run
  either. A silent servo is declared lost after 34 + 250 + 500 ms ≈ 0.8 s of watching at 1 Mbps (2 retries; plus
  the bytes' wire time; under the Bus Watchdog's 1 s, so that a loop blocked on one bus does not starve another
  arm's servos into a stop): that much wall-clock time on a host that keeps armctl running, longer only by the pauses
  the host imposes. Nothing is sent meanwhile: the servos hold their last goal (their Bus Watchdog stops them);
* the port waits for bytes in ``select`` rather than spinning as the SDK does, so a busy machine's other threads
  and processes (a simulated bus, say) are not starved of CPU while armctl waits for an answer;
* replies are matched by id *and* length, so a late answer to an earlier request is skipped, not misread;
* status error bytes are returned to the caller (the SDK's ``GroupSyncRead`` drops them), decoded with
  :mod:`armctl.dynamixel.protocol2`;
* a vanished port (unplugged adapter, hung-up pty) is a :class:`PortLost` error, never a traceback.

The link is single-threaded: one caller at a time.
"""

from __future__ import annotations

import errno
import os
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import serial
from dynamixel_sdk import (
    COMM_RX_CORRUPT,
    COMM_RX_TIMEOUT,
    COMM_SUCCESS,
    GroupSyncRead,
    GroupSyncWrite,
    PacketHandler,
    PortHandler,
)
from dynamixel_sdk.robotis_def import DXL_MAKEWORD, INST_PING

from armctl.dynamixel import protocol2 as p2
from armctl.dynamixel.control_table_data import BAUD_RATES
from armctl.dynamixel.hints import Hint
from armctl.errors import BackendError, CommunicationError, PortLost

__all__ = [
    "Link",
    "PingReply",
    "CommunicationError",
    "PortLost",
    "describe_status",
    "usb_latency_timer",
    "STANDARD_BAUD_RATES",
    "DEFAULT_RETRIES",
]

DEFAULT_RETRIES = 2  # extra attempts after a timeout or corrupt reply; attempt k waits k × the SDK's timeout
POLL_S = 0.001  # s: longest wait for bytes in one read of the port (select: returns as soon as they arrive)
STALL_CAP_S = 0.01  # s: most that one gap between two looks at the port counts towards a packet timeout
RETRY_TIMEOUTS_MS = (250.0, 500.0)  # least packet timeout of retry 1, 2 (and after), ms of watching
STANDARD_BAUD_RATES = tuple(BAUD_RATES.values())  # the rates an X-series Baud Rate register can select
_RETRYABLE = (COMM_RX_TIMEOUT, COMM_RX_CORRUPT)
_PORT_ERRORS = (serial.SerialException, OSError)
try:  # termios.error is not an OSError subclass
    import termios

    _PORT_ERRORS = (*_PORT_ERRORS, termios.error)  # type: ignore[assignment]
except ImportError:  # pragma: no cover - not POSIX
    pass


@dataclass(frozen=True)
class PingReply:
    """A servo's answer to Ping: model number, firmware version and the status error byte."""

    servo_id: int
    model_number: int
    firmware: int
    error: int


def describe_status(error: int, hardware_error: int | None = None) -> str:
    """Human text of a status error byte (and of a Hardware Error Status value, when the alert bit was set)."""
    code, alert = p2.decode_error(error)
    parts = []
    if code:
        name = code.name.lower().replace("_", " ") if isinstance(code, p2.ErrorCode) else f"error number {code}"
        parts.append(f"{name} error" if not name.endswith("error") else name)
    if alert:
        faults = p2.decode_hardware_error(hardware_error or 0)
        parts.append("hardware error: " + (", ".join(faults) if faults else "alert bit set"))
    return "; ".join(parts) or "no error"


def usb_latency_timer(port: str, sysfs: Path = Path("/sys/bus/usb-serial/devices")) -> int | None:
    """The USB-serial latency timer (ms) of ``port`` (symlinks resolved), or None when the port has none."""
    tty = Path(os.path.realpath(port)).name
    try:
        return int((sysfs / tty / "latency_timer").read_text().strip())
    except (OSError, ValueError):
        return None


class _ExclusivePortHandler(PortHandler):
    """The SDK's PortHandler, opening the port with an exclusive lock, changing baud rate in place, waiting for
    bytes in ``select`` (up to :data:`POLL_S` per read, returning as soon as they come) instead of spinning, and
    stretching the packet timeout by ``timeout_scale`` (the attempt number, on retries) to at least
    ``timeout_floor_ms``."""

    timeout_scale = 1.0
    timeout_floor_ms = 0.0
    watched_s = 0.0
    _looked = 0.0
    # set by the SDK's PortHandler (untyped): the port's state, and its pyserial port once open
    is_open: bool
    ser: serial.Serial | None
    packet_timeout: float  # ms

    def setupPort(self, cflag_baud: int) -> bool:
        if self.is_open and self.ser is not None:
            ser = self.ser
            ser.baudrate = self.baudrate
        else:
            ser = serial.Serial(
                port=self.port_name, baudrate=self.baudrate, bytesize=serial.EIGHTBITS, timeout=POLL_S, exclusive=True
            )
            self.ser = ser
            self.is_open = True
        ser.reset_input_buffer()
        self.tx_time_per_byte = (1000.0 / self.baudrate) * 10.0
        return True

    def getCFlagBaud(self, baudrate: int) -> int:
        return baudrate if baudrate > 0 else -1

    def setPacketTimeout(self, packet_length: int) -> None:
        super().setPacketTimeout(packet_length)
        self.packet_timeout = max(self.packet_timeout * self.timeout_scale, self.timeout_floor_ms)
        self._start_watching()

    def setPacketTimeoutMillis(self, msec: float) -> None:
        super().setPacketTimeoutMillis(msec)
        self.packet_timeout = max(self.packet_timeout * self.timeout_scale, self.timeout_floor_ms)
        self._start_watching()

    def _start_watching(self) -> None:
        self.watched_s = 0.0  # s the port has been watched since the packet timeout was set
        self._looked = time.monotonic()

    def getTimeSinceStart(self) -> float:
        """ms of watching since the packet timeout was set (what the SDK compares with ``packet_timeout``): each
        gap between two looks at the port counts at most :data:`STALL_CAP_S` (longer: the host did not run us)."""
        now = time.monotonic()
        self.watched_s += min(max(now - self._looked, 0.0), STALL_CAP_S)
        self._looked = now
        return self.watched_s * 1000.0


class _StatusSyncRead(GroupSyncRead):
    """GroupSyncRead that keeps each servo's status error byte and checks each reply's length."""

    def rxPacket(self) -> int:
        self.last_result = False
        self.errors: dict[int, int] = {}
        self.failed_id: int | None = None
        for dxl_id in self.data_dict:
            data, result, error = _receive(self.ph, self.port, dxl_id, self.data_length)
            if result != COMM_SUCCESS:
                self.failed_id = dxl_id
                return result
            self.data_dict[dxl_id] = data
            self.errors[dxl_id] = error
        self.last_result = True
        return COMM_SUCCESS


def _receive(ph: PacketHandler, port: PortHandler, dxl_id: int, length: int) -> tuple[bytes, int, int]:
    """Wait for ``dxl_id``'s status packet with ``length`` data bytes (an error status may carry none); other
    packets (late answers, other servos) are skipped while the SDK's packet timeout runs."""
    while True:
        rx, result = ph.rxPacket(port, False)
        if result != COMM_SUCCESS:
            return b"", result, 0
        size = DXL_MAKEWORD(rx[5], rx[6])
        if rx[4] == dxl_id and (size == length + 4 or (size == 4 and rx[8] & 0x7F)):
            return bytes(rx[9 : 9 + length]), COMM_SUCCESS, rx[8]


class Link:
    """An open bus on ``port`` at ``baudrate``; see the module docstring. Use :meth:`open`, then the transactions."""

    def __init__(self, port: str, baudrate: int = 1_000_000, *, retries: int = DEFAULT_RETRIES) -> None:
        if retries < 0:
            raise ValueError(f"retries must be >= 0, got {retries}")
        self.port_name, self.baudrate, self.retries = port, int(baudrate), int(retries)
        self.ph = PacketHandler(2.0)
        self.port = _ExclusivePortHandler(port)
        self.retried = 0  # transactions that needed more than one attempt
        self.sync_read_sent = 0.0  # time.monotonic() when the last Sync Read's (last attempt's) request went out
        self.sync_write_sent = 0.0  # ... and the last Sync Write

    # ------------------------------------------------------------------------------------------------ port

    def open(self) -> Link:
        """Open and lock the port at :attr:`baudrate`. Raises :class:`~armctl.errors.BackendError` saying why not."""
        try:
            self.port.baudrate = self.baudrate
            self.port.setBaudRate(self.baudrate)
        except serial.SerialException as exc:
            message, hint = _open_failure(self.port_name, exc)
            raise BackendError(message, hint=hint) from None
        except (OSError, ValueError) as exc:
            raise BackendError(f"cannot open {self.port_name} at {self.baudrate} bps: {exc}") from None
        return self

    @property
    def is_open(self) -> bool:
        return bool(self.port.is_open)

    def set_baudrate(self, baudrate: int) -> None:
        """Switch the open port to ``baudrate`` bps."""
        try:
            self.port.setBaudRate(int(baudrate))
        except (*_PORT_ERRORS, ValueError) as exc:
            raise BackendError(f"cannot set {self.port_name} to {baudrate} bps: {exc}") from None
        self.baudrate = int(baudrate)

    def __enter__(self) -> Link:
        return self if self.is_open else self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Release the port (and its lock). Idempotent; never raises."""
        self.port.is_using = False
        if self.port.ser is not None and self.port.is_open:
            try:
                self.port.closePort()
            except _PORT_ERRORS:
                self.port.is_open = False

    # ------------------------------------------------------------------------------------------ transactions

    def _prepare(self) -> None:
        if not self.port.is_open:
            raise PortLost(f"{self.port_name} is not open")
        self.port.is_using = False  # a transaction cut short (e.g. by Ctrl-C) must not block the next one
        self.port.timeout_scale, self.port.timeout_floor_ms = 1.0, 0.0

    def _attempts(self) -> Iterator[int]:
        for attempt in range(self.retries + 1):
            self.port.timeout_scale = float(attempt + 1)  # a starved machine gets longer and longer to answer
            self.port.timeout_floor_ms = RETRY_TIMEOUTS_MS[min(attempt, len(RETRY_TIMEOUTS_MS)) - 1] if attempt else 0.0
            if attempt:
                self.retried += 1
                try:
                    self.port.clearPort()  # a late answer to the failed attempt must not pass for the next one's
                except _PORT_ERRORS as exc:
                    raise self._lost(exc) from None
            yield attempt

    def _lost(self, exc: BaseException) -> PortLost:
        self.port.is_using = False
        return PortLost(f"lost the connection to {self.port_name}: {exc}")

    def ping(self, servo_id: int) -> PingReply | None:
        """Ping one servo; None when it does not answer after every retry."""
        self._prepare()
        tx = [0] * 10
        tx[4], tx[5], tx[6], tx[7] = servo_id, 3, 0, INST_PING
        for _ in self._attempts():
            try:
                rx, result, error = self.ph.txRxPacket(self.port, list(tx))
            except _PORT_ERRORS as exc:
                raise self._lost(exc) from None
            if result == COMM_SUCCESS and DXL_MAKEWORD(rx[5], rx[6]) == 7:
                return PingReply(servo_id, DXL_MAKEWORD(rx[9], rx[10]), rx[11], rx[8])
            if result == COMM_SUCCESS and rx[8] & 0x7F:
                return PingReply(servo_id, 0, 0, rx[8])
            if result not in _RETRYABLE and result != COMM_SUCCESS:
                break
        return None

    def broadcast_ping(self) -> dict[int, tuple[int, int]]:
        """``{id: (model number, firmware)}`` of every servo answering a broadcast Ping (about 0.8 s at 1 Mbps)."""
        self._prepare()
        try:
            found, _ = self.ph.broadcastPing(self.port)
        except _PORT_ERRORS as exc:
            raise self._lost(exc) from None
        return {int(k): (int(v[0]), int(v[1])) for k, v in found.items()}

    def _transact(self, servo_id: int, what: str, transaction: Callable[[], tuple[int, Any]]) -> Any:
        """Run ``transaction`` (→ ``(SDK result, payload)``) with the bounded retries; its payload on success,
        :class:`CommunicationError` after every retry, :class:`PortLost` if the port goes away."""
        self._prepare()
        result = COMM_SUCCESS
        for _ in self._attempts():
            try:
                result, payload = transaction()
            except _PORT_ERRORS as exc:
                raise self._lost(exc) from None
            if result == COMM_SUCCESS:
                return payload
            if result not in _RETRYABLE:
                break
        raise self._failure(servo_id, result, what)

    def read(self, servo_id: int, address: int, length: int, *, what: str = "") -> tuple[bytes, int]:
        """``(data, status error byte)`` of a Read; raises :class:`CommunicationError` after every retry."""

        def transaction() -> tuple[int, tuple[bytes, int] | None]:
            result = self.ph.readTx(self.port, servo_id, address, length)
            payload = None
            if result == COMM_SUCCESS:
                data, result, error = _receive(self.ph, self.port, servo_id, length)
                payload = (data, error)
            self.port.is_using = False
            return result, payload

        return self._transact(servo_id, f"Read of {what or f'address {address}'}", transaction)

    def write(self, servo_id: int, address: int, data: bytes, *, what: str = "") -> int:
        """Write ``data`` at ``address`` and wait for the status; returns its error byte (0 = done)."""

        def transaction() -> tuple[int, int]:
            result, error = self.ph.writeTxRx(self.port, servo_id, address, len(data), list(data))
            return result, int(error)

        return self._transact(servo_id, f"Write of {what or f'address {address}'}", transaction)

    def write_no_reply(self, servo_id: int, address: int, data: bytes) -> None:
        """Write without waiting for a status (for servos whose Status Return Level may be below 2)."""
        self._prepare()
        try:
            result = self.ph.writeTxOnly(self.port, servo_id, address, len(data), list(data))
        except _PORT_ERRORS as exc:
            raise self._lost(exc) from None
        if result != COMM_SUCCESS:
            raise PortLost(f"could not send on {self.port_name}: {self.ph.getTxRxResult(result)}")

    def reboot(self, servo_id: int) -> int:
        """Reboot one servo (clears a latched hardware error, turns torque off); returns the status error byte."""

        def transaction() -> tuple[int, int]:
            result, error = self.ph.reboot(self.port, servo_id)
            return result, int(error)

        return self._transact(servo_id, "Reboot", transaction)

    def sync_reader(self, address: int, length: int, ids: tuple[int, ...]) -> _StatusSyncRead:
        """A prepared GroupSyncRead of ``length`` bytes at ``address`` from ``ids`` (reuse it every cycle)."""
        reader = _StatusSyncRead(self.port, self.ph, address, length)
        for servo_id in ids:
            reader.addParam(servo_id)
        return reader

    def sync_read(self, reader: _StatusSyncRead, *, what: str = "") -> dict[int, tuple[bytes, int]]:
        """One Sync Read: ``{id: (data, status error byte)}``; raises :class:`CommunicationError` naming the first
        servo that did not answer after every retry."""
        self._prepare()
        result = COMM_SUCCESS
        for attempt in self._attempts():
            self.sync_read_sent = time.monotonic()
            try:
                result = reader.txRxPacket()
                if result == COMM_SUCCESS:
                    replies = {i: (bytes(reader.data_dict[i]), reader.errors[i]) for i in reader.data_dict}
                    if attempt:
                        self._drop_late_answers(reader, attempt)
            except _PORT_ERRORS as exc:
                raise self._lost(exc) from None
            self.port.is_using = False
            if result == COMM_SUCCESS:
                return replies
            if result not in _RETRYABLE:
                break
        failed = getattr(reader, "failed_id", None)
        raise self._failure(failed, result, f"Sync Read of {what or f'address {reader.start_address}'}")

    def _drop_late_answers(self, reader: _StatusSyncRead, attempts: int) -> None:
        """After a Sync Read answered on a retry: the answers to the ``attempts`` requests before it may still come
        (a starved emulated bus answers every request, late), and would pass for the next read's: read and drop
        them, waiting at most one SDK timeout for each set (none comes when a request was really lost)."""
        self.port.timeout_scale, self.port.timeout_floor_ms = 1.0, 0.0
        for _ in range(attempts):
            self.port.setPacketTimeout((11 + reader.data_length) * len(reader.data_dict))
            if reader.rxPacket() != COMM_SUCCESS:
                break

    def sync_writer(self, address: int, length: int) -> GroupSyncWrite:
        return GroupSyncWrite(self.port, self.ph, address, length)

    def sync_write(self, writer: GroupSyncWrite) -> None:
        """Send one Sync Write (no answer comes back)."""
        self._prepare()
        self.sync_write_sent = time.monotonic()
        try:
            result = writer.txPacket()
        except _PORT_ERRORS as exc:
            raise self._lost(exc) from None
        self.port.is_using = False
        if result != COMM_SUCCESS:
            raise PortLost(f"could not send on {self.port_name}: {self.ph.getTxRxResult(result)}")

    def _failure(self, servo_id: int | None, result: int, what: str) -> CommunicationError:
        kind = {COMM_RX_TIMEOUT: "no answer (timeout)", COMM_RX_CORRUPT: "corrupt answer (CRC or length)"}.get(
            result, self.ph.getTxRxResult(result) or f"result {result}"
        )
        who = f"servo {servo_id}" if servo_id is not None else "a servo"
        return CommunicationError(f"{who}: {what} failed after {self.retries + 1} attempts: {kind}", servo_id=servo_id)


def _open_failure(port: str, exc: serial.SerialException) -> tuple[str, Hint | None]:
    """Why ``port`` did not open, and the advice that goes with it."""
    code = exc.errno if isinstance(exc.errno, int) else getattr(exc.__cause__, "errno", None)
    text = str(exc)
    if code in (errno.EAGAIN, errno.EWOULDBLOCK) or "exclusively lock" in text:
        return f"{port} is in use by another program (armctl holds an exclusive lock on the bus while connected)", None
    if code == errno.ENOENT or "No such file" in text:
        return f"cannot open {port}: no such port", Hint.CHECK_ADAPTER
    if code == errno.EACCES or "Permission denied" in text:
        return f"cannot open {port}: permission denied (add your user to the 'dialout' group)", None
    return f"cannot open {port}: {text}", None
