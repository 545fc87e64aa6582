"""armctl's exceptions: one root, one subclass per kind of bad input or failure, each carrying its exit code.

The CLI has one handler: it prints ``armctl COMMAND: error: <message>`` (one line) and exits with the error's
:attr:`~ArmctlError.exit_code`. Library code words its messages and :attr:`~ArmctlError.hint` without CLI flags;
the CLI renders the hint in its own terms.

=====================  ====  =====================================================================
class                  exit  what
=====================  ====  =====================================================================
ArmctlError            1     root: a runtime failure
UsageError             2     bad command-line input argparse could not catch
ParameterError         2     a parameter value a library call cannot take (also a ValueError)
ConfigError            2     a malformed arm description (file and key path)
TrajectoryError        2     a malformed or unsafe trajectory file (file, line, column)
DeformError            2     bad input to a deformation
PlanningError          1     a motion that cannot be planned (before anything moves)
UnreachableError       1     edited-path samples the arm cannot follow (a PlanningError)
BackendError           1     a backend failure (servo id and joint where known)
CommunicationError     1     a servo did not answer after every retry (a BackendError)
PortLost               1     the serial port failed under us (a BackendError)
RemoteError            1     a served arm refused or failed a request; ``kind`` says why (a BackendError)
ServerLost             1     a served arm stopped answering: its server or the network went away (a RemoteError)
LeaderLost             1     a follow leader gave no reading for longer than the budget; followers braked (a BackendError)
FollowerFault          1     a follow follower failed and was stopped; the others went on (a BackendError)
ProtocolError          1     bytes that are not a well-formed Protocol 2.0 packet (also a ValueError)
CRCError               1     a packet whose CRC does not match (a ProtocolError)
ServoError             1     an emulated servo refusing a write, as a real one would (status error code)
PeerMismatchError      1     the benchmark's peer disagrees with armctl's kinematics
MissingDependencyError 1     an optional dependency (an extra) is not installed
Interrupted            130   Ctrl-C stopped a motion; the arm was brought to rest and holds
=====================  ====  =====================================================================
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, ClassVar

__all__ = [
    "EXIT_FAILURE",
    "EXIT_INTERRUPTED",
    "EXIT_OK",
    "EXIT_USAGE",
    "ArmctlError",
    "BackendError",
    "CRCError",
    "CommunicationError",
    "ConfigError",
    "DeformError",
    "Interrupted",
    "WatchdogStop",
    "MissingDependencyError",
    "ParameterError",
    "PeerMismatchError",
    "PlanningError",
    "PortLost",
    "RemoteError",
    "ServerLost",
    "LeaderLost",
    "FollowerFault",
    "ProtocolError",
    "ServoError",
    "TrajectoryError",
    "UnreachableError",
    "UsageError",
]

EXIT_OK, EXIT_FAILURE, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130


class ArmctlError(Exception):
    """Root of every error armctl raises on purpose; the CLI prints it as one line and exits :attr:`exit_code`.

    ``hint`` is optional neutral advice ("plan in joint space"); the CLI may render it as a flag.
    """

    exit_code: ClassVar[int] = EXIT_FAILURE

    def __init__(self, *args: object, hint: str | None = None) -> None:
        super().__init__(*args)
        self.hint = hint


class UsageError(ArmctlError):
    """Bad command-line input that argparse could not catch (e.g. the wrong number of joint angles)."""

    exit_code = EXIT_USAGE


class ParameterError(ArmctlError, ValueError):
    """A parameter value a library call cannot take (a safety margin that leaves a joint no range, a control period
    that is not positive...); the message names the parameter. Also a ValueError, which such checks used to raise."""

    exit_code = EXIT_USAGE


class ConfigError(ArmctlError):
    """A malformed arm description. The message names the file and the key path, e.g. ``joints[2].upper``."""

    exit_code = EXIT_USAGE

    def __init__(self, path: object, key: str | None, message: str) -> None:
        self.path = str(path)
        self.key = key
        where = f"{self.path}: {key}" if key else self.path
        super().__init__(f"{where}: {message}")


class TrajectoryError(ArmctlError):
    """A malformed or unsafe trajectory file or plan; names the file, line and column where it can."""

    exit_code = EXIT_USAGE


class DeformError(ArmctlError):
    """Bad input to a deformation: wrong shape, non-finite value, degenerate lattice or grid, bad divisions..."""

    exit_code = EXIT_USAGE


class PlanningError(ArmctlError):
    """A motion that cannot be planned within the limits (unreachable goal, singularity on the path...).

    Raised before anything moves; the message says why (the closest reachable point, or which limit).
    """


class UnreachableError(PlanningError):
    """Samples of an edited path the arm cannot follow; ``failures`` lists every one
    (:class:`armctl.motion.tracking.TrackFailure`)."""

    def __init__(self, message: str, failures: Sequence[Any], *, hint: str | None = None) -> None:
        super().__init__(message, hint=hint)
        self.failures = tuple(failures)


class BackendError(ArmctlError):
    """A backend failure (missing port, servo not answering, servo hardware error...).

    ``servo_id`` and ``joint`` name the servo concerned when there is one.
    """

    def __init__(
        self, message: str, *, servo_id: int | None = None, joint: str | None = None, hint: str | None = None
    ) -> None:
        self.servo_id = servo_id
        self.joint = joint
        super().__init__(message, hint=hint)


class CommunicationError(BackendError):
    """A servo did not answer (or answered garbage) after every retry."""


class WatchdogStop(BackendError):
    """Servos stopped themselves by their Bus Watchdog while armctl was commanding a motion (the host went
    silent past the watchdog's period). Latched like any fault; a backend may recover from it once the arm has
    come to rest healthy (:meth:`armctl.motion.backend.Backend.recover_from_stop`). ``silence``: the time (s)
    armctl sent nothing; ``period``: the watchdog's (s)."""

    def __init__(
        self,
        message: str,
        *,
        servo_id: int | None = None,
        joint: str | None = None,
        hint: str | None = None,
        silence: float = 0.0,
        period: float = 0.0,
    ) -> None:
        super().__init__(message, servo_id=servo_id, joint=joint, hint=hint)
        self.silence, self.period = silence, period


class PortLost(BackendError):
    """The serial port failed under us (adapter unplugged, pty hung up, port closed)."""


class RemoteError(BackendError):
    """A served arm (``armctl serve``) refused a request or could not carry it out. ``kind`` names the reason:
    ``bad_request`` (malformed, out of bounds), ``lease`` (another client commands the arm, or the lease expired),
    ``busy``, ``planning``, ``trajectory``, ``stopped`` (a stop or the dead-man ended the motion), ``backend``."""

    def __init__(self, message: str, *, kind: str = "remote", hint: str | None = None) -> None:
        super().__init__(message, hint=hint)
        self.kind = kind


class ServerLost(RemoteError):
    """The served arm stopped answering (its server exited or the network went away) while a client used it."""

    def __init__(self, message: str, *, hint: str | None = None) -> None:
        super().__init__(message, kind="server_lost", hint=hint)


class LeaderLost(BackendError):
    """A leader arm of ``armctl follow`` gave no reading for longer than its budget (port gone, timeouts); every
    follower was braked to rest and holds. ``report`` is what the run did until then (or None)."""

    report: object = None


class FollowerFault(BackendError):
    """A follower of ``armctl follow`` failed (its backend latched a fault) and was stopped; ``report`` as above."""

    report: object = None


class ProtocolError(ArmctlError, ValueError):
    """Bytes that are not a well-formed Protocol 2.0 packet."""


class CRCError(ProtocolError):
    """A packet whose CRC field does not match its content."""


class ServoError(ArmctlError):
    """A register write refused the way the servo would refuse it; ``code`` is the Protocol 2.0 status error
    (an :class:`armctl.dynamixel.protocol2.ErrorCode`)."""

    def __init__(self, code: Any, message: str) -> None:
        super().__init__(f"{code.name}: {message}")
        self.code = code


class PeerMismatchError(ArmctlError):
    """The peer toolbox's forward kinematics disagrees with armctl's for the same DH table."""


class MissingDependencyError(ArmctlError):
    """An optional dependency (a package extra such as ``plot``) is not installed."""


class Interrupted(ArmctlError):
    """Ctrl-C stopped a motion; the arm was brought to rest. ``report`` holds what was done
    (an :class:`armctl.motion.controller.RunReport`, or None)."""

    exit_code = EXIT_INTERRUPTED

    def __init__(self, report: Any = None, message: str = "interrupted") -> None:
        super().__init__(message)
        self.report = report
