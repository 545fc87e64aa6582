"""The arm description as immutable data: :class:`Arm` and its parts, in SI units (rad, m, s).

An ``Arm`` comes from a TOML file through :func:`armctl.model.arm_file.load_arm`, which validates it; the ``Arm`` then
answers kinematic questions by delegating to :mod:`armctl.kinematics.chain` and :mod:`armctl.kinematics.ik`, imported
when first asked (the data does not depend on the kinematics: the layers point the other way).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from enum import Enum
from functools import cache, cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from armctl.model.servos import ServoModel
from armctl.model.workspace import Workspace

if TYPE_CHECKING:
    from types import ModuleType

    from armctl.kinematics.ik import IKBatchResult, IKResult

__all__ = [
    "Arm",
    "Joint",
    "Servo",
    "Gripper",
    "Bus",
    "DHConvention",
    "OperatingMode",
    "JointType",
    "MM_PER_DEG",
]

#: How a length relates to an angle where one figure must serve both kinds of joint (a margin, a tolerance, a
#: step): 1 mm of a prismatic joint counts as 1 deg of a revolute one, so ``x`` rad ≙ ``x · MM_PER_DEG`` m.
MM_PER_DEG = 180.0 / math.pi * 1e-3  # m per rad


class DHConvention(Enum):
    """Which Denavit–Hartenberg convention a table is written in."""

    STANDARD = "standard"  # A_i = Rz(θ_i)·Tz(d_i)·Tx(a_i)·Rx(α_i)
    MODIFIED = "modified"  # A_i = Rx(α_{i-1})·Tx(a_{i-1})·Rz(θ_i)·Tz(d_i)  (Craig)


class JointType(Enum):
    """What a joint's variable is: an angle θ about its z axis (revolute, rad) or an offset d along it
    (prismatic, m)."""

    REVOLUTE = "revolute"
    PRISMATIC = "prismatic"


class OperatingMode(Enum):
    """Dynamixel operating mode armctl will put a servo in."""

    POSITION = "position"
    EXTENDED_POSITION = "extended_position"


@dataclass(frozen=True)
class Servo:
    """The Dynamixel behind a joint. ``zero_tick`` is the reading at q = 0; ``direction`` the sign of ticks vs q.

    A ``secondary_id`` names a second servo on the same joint, mounted mirrored; ``secondary_direction`` is the sign
    of its ticks vs q (default ``-direction``: mirrored, with the primary's Drive Mode, it counts the other way).
    ``lead`` (m per servo revolution; a lead screw or a belt pulley) is set exactly for a prismatic joint's servo:
    its ticks count shaft turns, and q (m) = turns · lead.
    """

    id: int
    model: ServoModel
    zero_tick: int
    direction: int
    secondary_id: int | None = None
    secondary_zero_tick: int | None = None
    operating_mode: OperatingMode = OperatingMode.POSITION
    lead: float | None = None
    secondary_direction: int | None = None  # None without a secondary

    @property
    def ids(self) -> tuple[int, ...]:
        """Every bus id this joint drives: primary first."""
        return (self.id,) if self.secondary_id is None else (self.id, self.secondary_id)


@dataclass(frozen=True)
class Joint:
    """One joint: its DH row and limits. Lengths in m, angles in rad, rates in rad/s and rad/s².

    A revolute joint's q is θ − ``theta_offset`` (rad); a prismatic joint's q is d − ``d`` (m), its θ fixed at
    ``theta_offset``, and its limits, home and rates are in m, m/s, m/s².
    """

    name: str
    a: float
    alpha: float
    d: float
    theta_offset: float
    lower: float
    upper: float
    max_velocity: float
    max_acceleration: float
    home: float
    servo: Servo | None = None
    type: JointType = JointType.REVOLUTE

    @property
    def prismatic(self) -> bool:
        """Whether q is a length (m) along the joint's z axis rather than an angle about it."""
        return self.type is JointType.PRISMATIC

    @property
    def unit(self) -> str:
        """The unit people see q in: ``"deg"`` or ``"mm"``."""
        return "mm" if self.prismatic else "deg"

    @property
    def to_display(self) -> float:
        """Factor from q in SI (rad or m) to the unit people see (deg or mm)."""
        return 1000.0 if self.prismatic else 180.0 / math.pi


@dataclass(frozen=True)
class Gripper:
    """A gripper driven by one servo; ``open``/``closed`` are servo angles in rad, ``max_velocity`` in rad/s."""

    name: str
    open: float
    closed: float
    max_velocity: float
    servo: Servo | None = None

    @property
    def lower(self) -> float:
        return min(self.open, self.closed)

    @property
    def upper(self) -> float:
        return max(self.open, self.closed)


@dataclass(frozen=True)
class Bus:
    """Where the servos are: serial port (None = not configured), baud rate, protocol version."""

    port: str | None = None
    baudrate: int = 1_000_000
    protocol: float = 2.0


def _frozen(values: ArrayLike) -> NDArray[np.float64]:
    array = np.array(values, dtype=float)
    array.setflags(write=False)
    return array


@dataclass(frozen=True, eq=False)
class Arm:
    """An arm description in SI units: DH chain, limits, servo map, tool, base, gripper and bus.

    Joint order is the order of ``q`` everywhere. ``tool`` is the fixed transform from the last DH frame to the
    tool point, ``base`` from the world to DH frame 0, both (4, 4). ``workspace``: where the arm must not go
    (:mod:`armctl.model.workspace`; the default forbids nothing but self-collision).
    """

    name: str
    convention: DHConvention
    joints: tuple[Joint, ...]
    tool: NDArray[np.float64]
    base: NDArray[np.float64]
    gripper: Gripper | None = None
    bus: Bus = Bus()
    description: str = ""
    source: str = ""
    path: Path | None = None
    workspace: Workspace = Workspace()
    # named joint poses of [poses], name -> (n,) rad (armctl.model.poses; "home" is ``home``, not in here)
    poses: Mapping[str, NDArray[np.float64]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "tool", _frozen(self.tool))
        object.__setattr__(self, "base", _frozen(self.base))
        for name, values in (
            ("dh_a", [j.a for j in self.joints]),
            ("dh_alpha", [j.alpha for j in self.joints]),
            ("dh_d", [j.d for j in self.joints]),
            ("dh_theta_offset", [j.theta_offset for j in self.joints]),
            ("lower", [j.lower for j in self.joints]),
            ("upper", [j.upper for j in self.joints]),
            ("max_velocity", [j.max_velocity for j in self.joints]),
            ("max_acceleration", [j.max_acceleration for j in self.joints]),
            ("home", [j.home for j in self.joints]),
            ("display_scale", [j.to_display for j in self.joints]),
            ("per_radian", [MM_PER_DEG if j.prismatic else 1.0 for j in self.joints]),
        ):
            object.__setattr__(self, name, _frozen(values))
        prismatic = np.array([j.prismatic for j in self.joints], dtype=bool)
        prismatic.setflags(write=False)
        object.__setattr__(self, "prismatic", prismatic)

    # Per-joint arrays, (n,), read-only, derived from ``joints`` in __post_init__.
    dh_a: NDArray[np.float64] = field(init=False, repr=False)
    dh_alpha: NDArray[np.float64] = field(init=False, repr=False)
    dh_d: NDArray[np.float64] = field(init=False, repr=False)
    dh_theta_offset: NDArray[np.float64] = field(init=False, repr=False)
    lower: NDArray[np.float64] = field(init=False, repr=False)
    upper: NDArray[np.float64] = field(init=False, repr=False)
    max_velocity: NDArray[np.float64] = field(init=False, repr=False)
    max_acceleration: NDArray[np.float64] = field(init=False, repr=False)
    home: NDArray[np.float64] = field(init=False, repr=False)
    # (n,) bool: which joints are prismatic (q in m); (n,) q in SI → what people see (180/π: deg; 1000: mm);
    # (n,) what one radian of a shared angular figure (margin, tolerance) is worth per joint (1, or MM_PER_DEG m)
    prismatic: NDArray[np.bool_] = field(init=False, repr=False)
    display_scale: NDArray[np.float64] = field(init=False, repr=False)
    per_radian: NDArray[np.float64] = field(init=False, repr=False)

    @cached_property
    def has_prismatic(self) -> bool:
        """Whether any joint is prismatic."""
        return bool(self.prismatic.any())

    @property
    def units(self) -> tuple[str, ...]:
        """Each joint's display unit, ``"deg"`` or ``"mm"``."""
        return tuple(j.unit for j in self.joints)

    @cached_property
    def chain_constants(self) -> NDArray[np.float64]:
        """(n + 1, 4, 4), read-only: the constant factors of the chain (see
        :func:`armctl.kinematics.chain.chain_constants`), computed on first use and kept."""
        return _frozen(_kinematics().chain_constants(self))

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.joints)

    @property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    def within_limits(self, q: ArrayLike, tol: float = 1e-12) -> bool | NDArray[np.bool_]:
        """True where every joint of ``q`` ((n,) or (N, n), rad or m) lies within [lower, upper] (± ``tol``)."""
        q = np.asarray(q, dtype=float)
        return np.all((q >= self.lower - tol) & (q <= self.upper + tol), axis=-1)

    @property
    def reach(self) -> float:
        """An upper bound (m) on the distance from the base frame's origin to the tool point: Σ|a| + Σ|d| + |tool|
        (a prismatic joint's |d| at the farther of its limits)."""
        return float(np.sum(np.abs(self.dh_a)) + np.sum(self.reach_d) + np.linalg.norm(self.tool[:3, 3]))

    @cached_property
    def reach_d(self) -> NDArray[np.float64]:
        """(n,) m: the largest |d| of each row over the joint's range (|d| of a revolute joint)."""
        far = np.maximum(np.abs(self.dh_d + self.lower), np.abs(self.dh_d + self.upper))
        return _frozen(np.where(self.prismatic, far, np.abs(self.dh_d)))

    def random_q(self, rng: np.random.Generator, size: int | None = None) -> NDArray[np.float64]:
        """Uniform random in-limit configurations: (n,) or (size, n), rad (m for prismatic joints)."""
        shape = (self.n,) if size is None else (size, self.n)
        return rng.uniform(self.lower, self.upper, size=shape)

    # Kinematics: thin delegations so ``arm.fk(q)`` reads like the maths (the modules imported on first call).
    def fk(self, q: ArrayLike) -> NDArray[np.float64]:
        """Tool pose in the world: q (n,) → (4, 4); Q (N, n) → (N, 4, 4). Radians in, metres out."""
        return _kinematics().fk(self, q)

    def fk_all(self, q: ArrayLike) -> NDArray[np.float64]:
        """Every frame in the world: (n + 2, 4, 4) = base frame, the n link frames, the tool frame (batched:
        (N, n + 2, 4, 4))."""
        return _kinematics().fk_all(self, q)

    def jacobian(self, q: ArrayLike) -> NDArray[np.float64]:
        """Geometric Jacobian at the tool point in the world frame, rows [v; ω]: (6, n), or (N, 6, n)."""
        return _kinematics().jacobian(self, q)

    def ik(
        self,
        T_goal: ArrayLike,
        q0: ArrayLike | None = None,
        mask: ArrayLike | None = None,
        seed: int | None = None,
        **options: Any,
    ) -> IKResult:
        """Damped least-squares IK to a (4, 4) goal; see :func:`armctl.kinematics.ik.solve`."""
        from armctl.kinematics.ik import solve

        return solve(self, T_goal, q0=q0, mask=mask, seed=seed, **options)

    def ik_batch(
        self,
        T_goals: ArrayLike,
        q0: ArrayLike | None = None,
        mask: ArrayLike | None = None,
        seed: int | None = None,
        **options: Any,
    ) -> IKBatchResult:
        """Batched IK to (N, 4, 4) goals; see :func:`armctl.kinematics.ik.solve_batch`."""
        from armctl.kinematics.ik import solve_batch

        return solve_batch(self, T_goals, q0=q0, mask=mask, seed=seed, **options)


@cache
def _kinematics() -> ModuleType:
    """:mod:`armctl.kinematics.chain`, imported on first use and kept (an import statement in every ``fk`` call
    would cost 4 % of it): the arm as data does not depend on the kinematics, the kinematics depend on it."""
    from armctl.kinematics import chain

    return chain
