"""Radians ↔ encoder ticks for every servo of an arm: the servo map as pure, vectorised arithmetic (no I/O).

A servo at joint angle ``q`` (rad) reads ::

    tick = zero_tick + sign · q · ticks_per_rev / 2π        (rounded to the nearest tick)
    q    = (tick − zero_tick) · 2π / (sign · ticks_per_rev)

with ``sign = direction`` for a joint's primary servo and for the gripper servo, and ``sign = secondary_direction``
for a joint's mirrored secondary servo (``secondary_id``: mounted facing the primary, it turns the other way in its
own frame, e.g. the WidowX shoulder). Ticks are Present/Goal Position units, i.e. what the servo reports with its
own Homing Offset and Drive Mode applied, so ``secondary_direction`` defaults to ``−direction`` (the two servos with
the same Drive Mode reverse bit) and is ``+direction`` when the secondary's reverse bit is the opposite of the
primary's (Interbotix's factory setting: :mod:`armctl.dynamixel.preflight` checks the bits against the signs). The
gripper's "q" is its servo angle in rad (``Gripper.open``/``closed``).

Example (XM430-W350, 4096 ticks/rev, zero tick 2048): q = +90° → primary 3072, mirrored secondary 1024 (with the
default ``secondary_direction``; 3072 with the opposite reverse bit).

A prismatic joint's servo turns a lead screw or a belt pulley: ``lead`` m of travel per revolution
(``lead_mm`` in the file), so its shaft angle is ``q · 2π / lead`` for q in m, and the formulas above apply to that
angle: with lead 8 mm and 4096 ticks/rev, q = +10 mm is 1.25 turns = 5120 ticks from the zero tick.

Range: in Position Control Mode a servo accepts 0 ~ ticks_per_rev − 1 only, so :attr:`Channel.tick_range` is the
joint's limits in ticks, clipped to that range; a limit that falls at most one tick beyond it (±180° with zero
tick 2048 gives 0 ~ 4096) is accepted and costs that one tick, anything more is reported by
:meth:`ServoMap.range_problems`. In Extended Position mode (``operating_mode = "extended_position"``) there is no
clip. :meth:`ServoMap.goal_ticks` keeps each goal inside its ``tick_range``; a position that would need more than
one tick of that is refused (it did not come from the joint's own limits).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from enum import Enum
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from armctl.model.servos import ServoModel
from armctl.text import fmt_joint

if TYPE_CHECKING:
    from armctl.model.arm import Arm

__all__ = ["Role", "Channel", "ServoMap", "rad_to_tick", "rad_to_tick_unrounded", "tick_to_rad"]

#: How far (ticks) a joint limit may fall outside the Position-mode range before it is a configuration problem.
RANGE_SLACK_TICKS = 1


def rad_to_tick_unrounded(
    q: ArrayLike, zero_tick: ArrayLike, sign: ArrayLike, ticks_per_rev: ArrayLike
) -> NDArray[np.float64]:
    """Ticks of angles ``q`` rad, not rounded (what a simulated shaft reads); broadcasts over all arguments."""
    scale = np.asarray(ticks_per_rev, dtype=float) / (2.0 * math.pi)
    return np.asarray(zero_tick, dtype=float) + np.asarray(sign, dtype=float) * np.asarray(q, dtype=float) * scale


def rad_to_tick(q: ArrayLike, zero_tick: ArrayLike, sign: ArrayLike, ticks_per_rev: ArrayLike) -> NDArray[np.int64]:
    """Ticks (int64, rounded to nearest) of angles ``q`` rad; broadcasts over all arguments."""
    return np.rint(rad_to_tick_unrounded(q, zero_tick, sign, ticks_per_rev)).astype(np.int64)


def tick_to_rad(
    tick: ArrayLike, zero_tick: ArrayLike, sign: ArrayLike, ticks_per_rev: ArrayLike
) -> NDArray[np.float64]:
    """Angles in rad of ``tick`` values; the exact inverse of :func:`rad_to_tick` on whole ticks."""
    scale = (2.0 * math.pi) / np.asarray(ticks_per_rev, dtype=float)
    delta = np.asarray(tick, dtype=float) - np.asarray(zero_tick, dtype=float)
    return delta * scale / np.asarray(sign, dtype=float)


class Role(Enum):
    """What a servo does for the arm."""

    PRIMARY = "primary"  # the servo of a joint
    SECONDARY = "secondary"  # a joint's second, mirrored servo
    GRIPPER = "gripper"  # the gripper's servo


@dataclass(frozen=True)
class Channel:
    """One servo in the map. ``index`` is its joint's position in ``q`` (``n`` for the gripper); ``lower``/``upper``
    are that joint's (or the gripper's) limits in rad (m for a prismatic joint); ``extended`` is Extended Position
    Control Mode; ``lead`` (m per revolution) is set for a prismatic joint's servo."""

    servo_id: int
    name: str
    role: Role
    index: int
    model: ServoModel
    zero_tick: int
    sign: int
    lower: float
    upper: float
    extended: bool = False
    lead: float | None = None

    @property
    def shaft_per_unit(self) -> float:
        """Servo shaft rad per unit of q: 1 (a revolute joint, the gripper), 2π / lead (a prismatic joint, per m)."""
        return 1.0 if self.lead is None else 2.0 * math.pi / self.lead

    def to_tick(self, q: float) -> int:
        """Tick of joint position ``q`` rad (m for a prismatic joint), unclipped."""
        return int(rad_to_tick(q * self.shaft_per_unit, self.zero_tick, self.sign, self.model.ticks_per_rev))

    def to_tick_unrounded(self, q: float) -> float:
        """Tick of joint position ``q`` rad (m), unclipped and not rounded."""
        return float(
            rad_to_tick_unrounded(q * self.shaft_per_unit, self.zero_tick, self.sign, self.model.ticks_per_rev)
        )

    def to_rad(self, tick: float) -> float:
        """Joint position in rad (m for a prismatic joint) of ``tick``."""
        return float(tick_to_rad(tick, self.zero_tick, self.sign, self.model.ticks_per_rev)) / self.shaft_per_unit

    def show(self, q: float) -> str:
        """A joint position (rad or m) as people read it: ``"12.50 deg"`` or ``"12.50 mm"``."""
        return fmt_joint(q, self.lead is not None)

    @property
    def unclipped_range(self) -> tuple[int, int]:
        """The joint limits in ticks, low tick first (a negative ``sign`` swaps them)."""
        a, b = self.to_tick(self.lower), self.to_tick(self.upper)
        return (a, b) if a <= b else (b, a)

    @property
    def tick_range(self) -> tuple[int, int]:
        """The ticks a goal may take, and what the EEPROM Min/Max Position Limit should hold (see module doc)."""
        lo, hi = self.unclipped_range
        if self.extended:
            return lo, hi
        top = self.model.ticks_per_rev - 1
        return max(lo, 0), min(hi, top)

    @property
    def label(self) -> str:
        """``"servo 3 (shoulder, secondary)"`` — how messages name this servo."""
        role = "" if self.role is Role.PRIMARY else f", {self.role.value}"
        return f"servo {self.servo_id} ({self.name}{role})"


class ServoMap:
    """Every servo of an arm: its id, role, zero tick and sign, in bus order (joints in ``q`` order, each primary
    then its secondary, the gripper last). Build it with :meth:`from_arm`."""

    def __init__(self, channels: tuple[Channel, ...], n_joints: int) -> None:
        ids = [c.servo_id for c in channels]
        if len(set(ids)) != len(ids):
            raise ValueError(f"duplicate servo ids in {ids}")
        covered = {c.index for c in channels if c.role is Role.PRIMARY}
        if covered != set(range(n_joints)):
            raise ValueError(
                f"every joint needs a primary servo; joints {sorted(set(range(n_joints)) - covered)} have none"
            )
        self.channels = channels
        self.n = n_joints
        self.ids: tuple[int, ...] = tuple(ids)
        self._by_id = {c.servo_id: c for c in channels}
        self.gripper: Channel | None = next((c for c in channels if c.role is Role.GRIPPER), None)
        self._index = np.array([c.index for c in channels], dtype=np.intp)
        self._zero = np.array([c.zero_tick for c in channels], dtype=float)
        self._sign = np.array([c.sign for c in channels], dtype=float)
        self._tpr = np.array([c.model.ticks_per_rev for c in channels], dtype=float)
        self._ratio = np.array([c.shaft_per_unit for c in channels], dtype=float)  # shaft rad per unit of q
        ranges = np.array([c.tick_range for c in channels], dtype=np.int64).reshape(-1, 2)
        self._lo, self._hi = ranges[:, 0], ranges[:, 1]
        self._primary = np.array([k for k, c in enumerate(channels) if c.role is Role.PRIMARY], dtype=np.intp)
        self._primary = self._primary[np.argsort(self._index[self._primary])]
        self._gripper_pos = next((k for k, c in enumerate(channels) if c.role is Role.GRIPPER), None)
        self._joint_only = np.array([k for k, c in enumerate(channels) if c.role is not Role.GRIPPER], dtype=np.intp)

    @classmethod
    def from_arm(cls, arm: Arm, zero_ticks: Mapping[int, int] | None = None) -> ServoMap:
        """The map of ``arm``'s servos; ``zero_ticks`` ({servo id: tick}, e.g. a calibration) overrides the
        config's ``zero_tick``/``secondary_zero_tick``. Raises ``ValueError`` when a joint has no servo."""
        from armctl.model.arm import OperatingMode

        override = dict(zero_ticks or {})
        channels: list[Channel] = []
        for i, joint in enumerate(arm.joints):
            s = joint.servo
            if s is None:
                raise ValueError(f"joint {joint.name} has no [joints.servo]: the arm cannot be driven by servos")
            extended = s.operating_mode is OperatingMode.EXTENDED_POSITION
            channels.append(
                Channel(
                    s.id,
                    joint.name,
                    Role.PRIMARY,
                    i,
                    s.model,
                    override.get(s.id, s.zero_tick),
                    s.direction,
                    joint.lower,
                    joint.upper,
                    extended,
                    s.lead,
                )
            )
            if s.secondary_id is not None:
                zero = s.secondary_zero_tick if s.secondary_zero_tick is not None else s.model.center_tick
                sign = s.secondary_direction if s.secondary_direction is not None else -s.direction
                channels.append(
                    Channel(
                        s.secondary_id,
                        joint.name,
                        Role.SECONDARY,
                        i,
                        s.model,
                        override.get(s.secondary_id, zero),
                        sign,
                        joint.lower,
                        joint.upper,
                        extended,
                        s.lead,
                    )
                )
        g = arm.gripper
        if g is not None and g.servo is not None:
            s = g.servo
            channels.append(
                Channel(
                    s.id,
                    g.name,
                    Role.GRIPPER,
                    arm.n,
                    s.model,
                    override.get(s.id, s.zero_tick),
                    s.direction,
                    g.lower,
                    g.upper,
                    s.operating_mode is OperatingMode.EXTENDED_POSITION,
                )
            )
        return cls(tuple(channels), arm.n)

    def channel(self, servo_id: int) -> Channel:
        """The channel of bus id ``servo_id`` (``KeyError`` if the arm has no such servo)."""
        return self._by_id[servo_id]

    def __contains__(self, servo_id: object) -> bool:
        return servo_id in self._by_id

    def __len__(self) -> int:
        return len(self.channels)

    def range_problems(self) -> list[str]:
        """Why some joints' limits cannot be reached in Position Control Mode (empty when they all can)."""
        problems = []
        for c in self.channels:
            lo, hi = c.unclipped_range
            top = c.model.ticks_per_rev - 1
            if not c.extended and (lo < -RANGE_SLACK_TICKS or hi > top + RANGE_SLACK_TICKS):
                problems.append(
                    f"{c.label}: limits [{c.show(c.lower)}, {c.show(c.upper)}] "
                    f"with zero tick {c.zero_tick} need ticks {lo} ~ {hi}, outside Position mode's "
                    f"0 ~ {top}"
                )
        return problems

    def goal_ticks(self, q: ArrayLike, gripper: float | None = None) -> tuple[tuple[int, ...], NDArray[np.int64]]:
        """``(ids, ticks)`` to write for joints ``q`` (n,) rad (m for prismatic joints) and, when not None (and the arm has a gripper
        servo), the gripper angle in rad. Raises ``ValueError`` for a position more than one tick outside a
        servo's :attr:`Channel.tick_range`."""
        q = np.asarray(q, dtype=float)
        if q.shape != (self.n,):
            raise ValueError(f"expected {self.n} joint positions, got shape {q.shape}")
        if gripper is None or self._gripper_pos is None:
            rows = self._joint_only
            values = q
        else:
            rows = np.arange(len(self.channels))
            values = np.append(q, float(gripper))
        shaft = values[self._index[rows]] * self._ratio[rows]
        raw = rad_to_tick(shaft, self._zero[rows], self._sign[rows], self._tpr[rows])
        ticks = np.clip(raw, self._lo[rows], self._hi[rows])
        beyond = np.abs(ticks - raw) > RANGE_SLACK_TICKS
        if np.any(beyond):
            bad = [self.channels[r].label for r in rows[beyond]]
            raise ValueError(f"position outside the limits of {', '.join(bad)}")
        return tuple(self.ids[r] for r in rows), ticks

    def positions(self, ticks: ArrayLike) -> tuple[NDArray[np.float64], float | None]:
        """``(q (n,) rad (m for prismatic joints), gripper angle rad or None)`` from ``ticks`` of every servo, in
        :attr:`ids` order. Joint positions come from the primary servos."""
        t = np.asarray(ticks, dtype=float)
        if t.shape != (len(self.channels),):
            raise ValueError(f"expected {len(self.channels)} ticks, got shape {t.shape}")
        p = self._primary
        q = tick_to_rad(t[p], self._zero[p], self._sign[p], self._tpr[p]) / self._ratio[p]
        g = self._gripper_pos
        grip = None if g is None else float(tick_to_rad(t[g], self._zero[g], self._sign[g], self._tpr[g]))
        return q, grip

    def clip_ticks(self, ticks: ArrayLike) -> NDArray[np.int64]:
        """``ticks`` of every servo (map order) inside each one's :attr:`Channel.tick_range`."""
        return np.clip(np.asarray(ticks), self._lo, self._hi)
