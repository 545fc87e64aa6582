"""Keyboard teleoperation logic: key names → actions on a :class:`~armctl.motion.controller.Controller`, no terminal I/O.

A :class:`Teleop` has two modes (``m`` toggles them). **Continuous** (the default): a motion key starts the tool
moving at the set speed along/about an axis of the base or the tool frame (:class:`~armctl.motion.cartesian_jog.
CartesianJog`: the target re-targeted every tick, IK each tick, ``ruckig`` joint motion, stopping in that direction,
with the reason, at a joint limit, the edge of the reach or the workspace, or a singularity); every repeat of the
key keeps it moving, another key blends into the new direction, and once no repeat has come for a release timeout
the tool decelerates to a stop. A terminal sends no key-up: a held key arrives as auto-repeat, the first repeat
after the terminal's repeat delay, so the timeout is :data:`FIRST_RELEASE` until the key has repeated, then
:data:`REPEAT_RELEASE`. **Step**: one key is one step of the tool (±x/y/z in m, ±roll/pitch/yaw in rad), planned in
full as a short straight Cartesian line (:meth:`Controller.plan_move`, ``path="line"``) before anything moves; a
step that cannot be planned leaves the arm holding and says why; motion keys that arrive during a step are
ignored. Both modes, the home and sleep joint moves and the gripper stream through :meth:`Controller.tick` (the
safety gate), one tick per :meth:`Teleop.update`, so the caller stays free to read keys between ticks; while idle,
``update`` holds the last target. ``-``/``+`` change the speed (continuous) or the step (step mode) along one
ladder. Units: SI in the API; mm and degrees in :class:`Status`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from enum import Enum
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numpy.typing import NDArray

from armctl.errors import PlanningError, UsageError
from armctl.kinematics.ik import arm_task, pose_error
from armctl.model.poses import named_pose
from armctl.motion.cartesian_jog import RAMP_TIME, CartesianJog
from armctl.motion.planning import joint_move, relative_goal
from armctl.text import joint_scale, joint_unit
from armctl.transforms import rotation_angle, rpy_from_matrix

if TYPE_CHECKING:
    from armctl.model.arm import Arm
    from armctl.motion.controller import Controller
    from armctl.motion.trajectory import Trajectory

__all__ = [
    "Action",
    "Binding",
    "Frame",
    "Mode",
    "KEYMAP",
    "STEP_LADDER",
    "SPEED_LADDER",
    "FIRST_RELEASE",
    "REPEAT_RELEASE",
    "DEFAULT_STEP",
    "SETTLE_TIMEOUT",
    "Status",
    "Teleop",
    "offered_axes",
    "help_lines",
]


class Action(Enum):
    STEP = "step"  # move the tool by one step along/about an axis
    STEP_UP = "step size up"
    STEP_DOWN = "step size down"
    FRAME = "toggle frame"
    MODE = "toggle step/continuous"
    GRIPPER_OPEN = "open gripper"
    GRIPPER_CLOSE = "close gripper"
    HOME = "home"
    SLEEP = "sleep"  # a joint move to the arm's sleep pose ([poses] sleep)
    STOP = "stop"
    QUIT = "quit"
    NONE = "unbound key"


class Frame(Enum):
    BASE = "base"  # steps along/about the base axes, turning about the tool point
    TOOL = "tool"  # steps along/about the tool's own axes


class Mode(Enum):
    CONTINUOUS = "continuous"  # a held key moves the tool at the set speed; releasing stops it
    STEP = "step"  # one key, one planned step


class Binding(NamedTuple):
    action: Action
    axis: int | None = None  # 0..5 = x, y, z, roll, pitch, yaw
    sign: int = 0


AXES = ("x", "y", "z", "roll", "pitch", "yaw")
# Top row +, home row −, column by column: w/s x, r/f z, u/j roll, i/k pitch, o/l yaw; a/d y (a = +y, to the left
# of +x). Arrow keys and page up/down alias x, y and z.
KEYMAP: dict[str, Binding] = {
    **{
        key: Binding(Action.STEP, axis, sign)
        for key, axis, sign in (
            ("w", 0, 1),
            ("s", 0, -1),
            ("a", 1, 1),
            ("d", 1, -1),
            ("r", 2, 1),
            ("f", 2, -1),
            ("u", 3, 1),
            ("j", 3, -1),
            ("i", 4, 1),
            ("k", 4, -1),
            ("o", 5, 1),
            ("l", 5, -1),
            ("up", 0, 1),
            ("down", 0, -1),
            ("left", 1, 1),
            ("right", 1, -1),
            ("pageup", 2, 1),
            ("pagedown", 2, -1),
        )
    },
    "+": Binding(Action.STEP_UP),
    "=": Binding(Action.STEP_UP),
    "-": Binding(Action.STEP_DOWN),
    "_": Binding(Action.STEP_DOWN),
    "t": Binding(Action.FRAME),
    "m": Binding(Action.MODE),
    "v": Binding(Action.GRIPPER_OPEN),
    "c": Binding(Action.GRIPPER_CLOSE),
    "h": Binding(Action.HOME),
    "z": Binding(Action.SLEEP),
    "space": Binding(Action.STOP),
    "q": Binding(Action.QUIT),
    "ctrl-c": Binding(Action.QUIT),
}
HELP = (
    "w/s ±x  a/d ±y  r/f ±z  u/j ±roll  i/k ±pitch  o/l ±yaw  arrows, PgUp/PgDn: xyz",
    "t frame  m mode  -/+ speed  v/c gripper  h home  z sleep  space stop  q quit",
)
_AXIS_KEYS = ("w/s", "a/d", "r/f", "u/j", "i/k", "o/l")


def offered_axes(arm: Arm) -> tuple[int, ...]:
    """The step axes (0..5 = x, y, z, roll, pitch, yaw) teleop offers ``arm``: those of its task
    (:func:`armctl.kinematics.ik.arm_task`; OM-X: x, y, z and pitch, no roll or yaw)."""
    components = arm_task(arm).components
    return tuple(i for i, name in enumerate(AXES) if name in components)


def help_lines(arm: Arm) -> tuple[str, str]:
    """:data:`HELP` with only the step keys of ``arm``'s task."""
    axes = offered_axes(arm)
    steps = "  ".join(f"{_AXIS_KEYS[i]} ±{AXES[i]}" for i in axes)
    return f"{steps}  arrows, PgUp/PgDn: xyz", HELP[1]


# (translation mm, rotation deg) per step-size level, smallest first
STEP_LADDER: tuple[tuple[float, float], ...] = (
    (1.0, 0.5),
    (2.0, 1.0),
    (5.0, 2.0),
    (10.0, 5.0),
    (20.0, 10.0),
    (50.0, 15.0),
)
# (translation mm/s, rotation deg/s) per level in continuous mode, on the same level as the step ladder
SPEED_LADDER: tuple[tuple[float, float], ...] = (
    (2.0, 1.0),
    (5.0, 2.0),
    (10.0, 5.0),
    (20.0, 10.0),
    (50.0, 20.0),
    (100.0, 30.0),
)
DEFAULT_STEP = 3  # 10 mm / 5 deg; 20 mm/s / 10 deg/s
# Release timeouts (s): a held key arrives as auto-repeat; the tool stops once no repeat has come for this long.
# Until the key has repeated once the wait must outlast the terminal's repeat delay: 660 ms is the X server's
# default (xset), 500 ms GNOME's and Windows', 250-600 ms most others; 0.75 s covers them all with room for a
# busy machine, so a single tap moves the tool for 0.75 s (15 mm at the default speed; step mode is for taps).
# Once repeats come, they come at 25-40 Hz (25-40 ms apart; X: 25 Hz): 0.15 s is 3-6 repeats missed, short enough
# that the tool stops within a few mm of where the key was let go (20 mm/s · 0.15 s = 3 mm, then the ramp down).
FIRST_RELEASE = 0.75
REPEAT_RELEASE = 0.15
SETTLE_TIMEOUT = 1.0  # s: a finished motion holds its last sample this long at most, waiting for the arm to settle
# the last goal stands in for the measured pose as the next step's start when the arm is this close to it (m,
# rad), so that settling errors do not add up over many steps
_SNAP_POSITION, _SNAP_ROTATION = 1e-3, math.radians(0.5)


@dataclass(frozen=True)
class Status:
    """What the readout shows: the measured tool pose in mm and deg, the joints (name, value, unit: deg, or mm for
    a prismatic joint), the gripper servo angle in deg (None without one), the frame and step size, the motion
    running (None when idle), the last message, the mode and the continuous speed (mm/s, deg/s)."""

    xyz_mm: tuple[float, float, float]
    rpy_deg: tuple[float, float, float]
    joints: tuple[tuple[str, float, str], ...]
    gripper_deg: float | None
    frame: Frame
    step_mm: float
    step_deg: float
    moving: str | None
    message: str
    mode: Mode = Mode.STEP
    speed_mm_s: float = 0.0
    speed_deg_s: float = 0.0


@dataclass
class _Motion:
    label: str
    plan: Trajectory
    goal: NDArray[np.float64] | None  # the tool pose (4, 4) aimed at, for a Cartesian step
    mask: NDArray[np.float64] | None
    k: int = 0  # samples sent so far
    settle_ticks: int = 0


@dataclass
class _Jog:
    """The continuous motion running: the jog, its start (measured pose), the key held and when it last came."""

    jog: CartesianJog
    start: NDArray[np.float64]
    axis: int | None  # the key held (None: released)
    sign: int
    last_key: float  # clock time (s) of its last arrival
    repeats: int = 0
    settle_ticks: int = 0
    first_axis: int = 0  # the axis the label names once the key is let go
    why: str | None = None  # the line that said why it stopped in a direction


class Teleop:
    """Keyboard teleoperation of the arm behind ``controller`` in ``mode``; start at level ``step`` of ``ladder``
    (and of :data:`SPEED_LADDER`). ``clock`` (s, monotonic) times the key arrivals for the release timeouts."""

    def __init__(
        self,
        controller: Controller,
        *,
        ladder: tuple[tuple[float, float], ...] = STEP_LADDER,
        step: int = DEFAULT_STEP,
        mode: Mode = Mode.CONTINUOUS,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        if not ladder or not 0 <= step < len(ladder):
            raise ValueError(f"step level must index the ladder (0..{len(ladder) - 1}), got {step}")
        if len(ladder) != len(SPEED_LADDER):
            raise ValueError(f"the step ladder must have {len(SPEED_LADDER)} levels, as the speed ladder")
        self.mode = mode
        self.clock = clock
        self._jog: _Jog | None = None
        self._blocked: tuple[int, int] | None = None  # the direction a jog stopped in, until another key or a release
        self._planar_axis = _planar_axis(controller.arm)
        self.controller = controller
        self.arm = controller.arm
        self.axes = offered_axes(self.arm)  # the step axes of the arm's task
        self.ladder = ladder
        self.level = step
        self.frame = Frame.BASE
        self.message = "ready"
        self.done = False
        self._motion: _Motion | None = None
        self._hold = controller.q
        self._gripper = controller.backend.read_gripper()  # the gripper target (rad); read, never commanded here
        self._last_goal: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None  # (goal, mask)

    # ------------------------------------------------------------------------------------------ state

    @property
    def step_m(self) -> float:
        return self.ladder[self.level][0] / 1000.0

    @property
    def step_rad(self) -> float:
        return math.radians(self.ladder[self.level][1])

    @property
    def speed_m_s(self) -> float:
        return SPEED_LADDER[self.level][0] / 1000.0

    @property
    def speed_rad_s(self) -> float:
        return math.radians(SPEED_LADDER[self.level][1])

    @property
    def busy(self) -> bool:
        """True while a motion is streaming or settling."""
        return self._motion is not None or self._jog is not None

    def _activity(self) -> str | None:
        if self._motion is not None:
            return self._motion.label
        if self._jog is not None:
            j = self._jog
            return self._jog_label(j.first_axis if j.axis is None else j.axis, j.sign)
        return None

    def status(self) -> Status:
        q = self.controller.q
        T = self.arm.fk(q)
        gripper = self.controller.backend.read_gripper()
        mm, deg = self.ladder[self.level]
        x, y, z = (float(v) * 1000.0 for v in T[:3, 3])
        roll, pitch, yaw = (math.degrees(float(v)) for v in rpy_from_matrix(T[:3, :3]))
        return Status(
            (x, y, z),
            (roll, pitch, yaw),
            tuple(
                (j.name, float(v) * joint_scale(j.prismatic), joint_unit(j.prismatic))
                for j, v in zip(self.arm.joints, q)
            ),
            None if gripper is None else math.degrees(gripper),
            self.frame,
            mm,
            deg,
            self._activity(),
            self.message,
            self.mode,
            *SPEED_LADDER[self.level],
        )

    # ------------------------------------------------------------------------------------------- keys

    def press(self, key: str) -> Action:
        """Act on one key name ('w', 'up', 'space', ...; see :data:`KEYMAP`); returns the action taken."""
        binding = KEYMAP.get(key, Binding(Action.NONE))
        action = binding.action
        if action is Action.STEP:
            assert binding.axis is not None
            if binding.axis not in self.axes:
                self.message = (
                    f"key {key!r} ({AXES[binding.axis]}) does nothing: {self.arm.name} controls "
                    f"{arm_task(self.arm).describe()}"
                )
                return Action.NONE
            if self.mode is Mode.STEP:
                self._step(binding.axis, binding.sign)
            else:
                self._hold_key(binding.axis, binding.sign)
        elif action in (Action.STEP_UP, Action.STEP_DOWN):
            level = self.level + (1 if action is Action.STEP_UP else -1)
            what = "step" if self.mode is Mode.STEP else "speed"
            if 0 <= level < len(self.ladder):
                self.level = level
                self.message = f"{what} {self._step_text()}"
            else:
                self.message = f"{what} {self._step_text()} is the {'largest' if level > 0 else 'smallest'}"
        elif action is Action.FRAME:
            if self._jog is not None:
                self.message = "frame change ignored while moving (space stops)"
                return Action.NONE
            self.frame = Frame.TOOL if self.frame is Frame.BASE else Frame.BASE
            self.message = f"{'steps' if self.mode is Mode.STEP else 'moves'} in the {self.frame.value} frame"
        elif action is Action.MODE:
            if self.busy:
                self.message = f"mode change ignored: busy with {self._activity()} (space stops)"
                return Action.NONE
            self.mode = Mode.CONTINUOUS if self.mode is Mode.STEP else Mode.STEP
            self.message = f"{self.mode.value} mode: {self._step_text()}" + (
                "" if self.mode is Mode.STEP else " (hold a key to move, let go to stop)"
            )
        elif action in (Action.GRIPPER_OPEN, Action.GRIPPER_CLOSE):
            self._set_gripper(action is Action.GRIPPER_OPEN)
        elif action in (Action.HOME, Action.SLEEP):
            self._home(action.value)
        elif action is Action.STOP:
            if not self.busy:
                self.message = "nothing to stop: holding"
            self.stop()
        elif action is Action.QUIT:
            self.stop()
            self.done = True
            self.message = "quit"
        else:
            self.message = f"key {key!r} does nothing"
        return action

    def _step_text(self) -> str:
        if self.mode is Mode.CONTINUOUS:
            mm_s, deg_s = SPEED_LADDER[self.level]
            return f"{mm_s:g} mm/s / {deg_s:g} deg/s"
        mm, deg = self.ladder[self.level]
        return f"{mm:g} mm / {deg:g} deg"

    # ------------------------------------------------------------------------------------- continuous

    def _jog_label(self, axis: int, sign: int) -> str:
        mm_s, deg_s = SPEED_LADDER[self.level]
        speed = f"{mm_s:g} mm/s" if axis < 3 else f"{deg_s:g} deg/s"
        return f"{'+' if sign > 0 else '-'}{AXES[axis]} {speed} ({self.frame.value})"

    def _hold_key(self, axis: int, sign: int) -> None:
        """A motion key in continuous mode: start moving, keep moving (a repeat), or turn to a new direction."""
        now = self.clock()
        jog = self._jog
        if self._motion is not None:
            self.message = f"{self._jog_label(axis, sign)} ignored: busy with {self._motion.label} (space stops)"
            return
        if jog is not None and jog.axis == axis and jog.sign == sign:
            jog.repeats += 1  # the same key again within its release timeout (else update() let it go)
            jog.last_key = now
            return
        if self._blocked != (axis, sign):
            self._blocked = None
        if jog is None:
            values = np.zeros(6)
            values[axis] = sign * 1e-3  # only its mask is used: the task weights of a move along this axis
            _, mask = relative_goal(
                self.arm, self.controller.pose(), values[:3], values[3:], self.frame.value, self.controller.q
            )
            cj = CartesianJog(self.controller, self.frame.value, mask, self._planar_axis)
            self._jog = jog = _Jog(cj, self.controller.pose(), axis, sign, now, first_axis=axis)
        else:
            jog.axis, jog.sign, jog.last_key, jog.repeats, jog.settle_ticks = axis, sign, now, 0, 0
            jog.first_axis, jog.why = axis, None
        self._last_goal = None
        if self._blocked is None:
            self.message = f"{self._jog_label(axis, sign)}..."

    def _update_jog(self, jog: _Jog) -> None:
        c = self.controller
        if jog.axis is not None:
            timeout = REPEAT_RELEASE if jog.repeats else FIRST_RELEASE
            if self.clock() - jog.last_key > timeout:
                if self._blocked == (jog.axis, jog.sign):
                    self._blocked = None  # let go: the next press tries that direction again
                jog.axis = None
        desired = np.zeros(6)
        if jog.axis is not None and self._blocked != (jog.axis, jog.sign):
            desired[jog.axis] = jog.sign * (self.speed_m_s if jog.axis < 3 else self.speed_rad_s)
        accel = (self.speed_m_s / RAMP_TIME, self.speed_rad_s / RAMP_TIME)
        label = self._jog_label(jog.first_axis if jog.axis is None else jog.axis, jog.sign)
        command, why = jog.jog.tick(desired, accel, self._gripper)
        if why is not None and self._blocked is None:
            self._blocked = (jog.first_axis if jog.axis is None else jog.axis, jog.sign)
            jog.why = f"{label} stopped at {why}"
            self.message = jog.why
        if jog.axis is not None or not jog.jog.at_rest:
            jog.settle_ticks = 0
            return
        self._hold = command
        jog.settle_ticks += 1
        settled = float(np.max(np.abs(c.q - command))) <= c.settle_tolerance and not c.gate.moving
        if settled or jog.settle_ticks * c.dt >= SETTLE_TIMEOUT:
            self._jog = None
            T = c.pose()
            moved = float(np.linalg.norm(T[:3, 3] - jog.start[:3, 3])) * 1000.0
            turned = math.degrees(rotation_angle(T[:3, :3] @ jog.start[:3, :3].T))
            summary = f"moved {moved:.1f} mm" + (f", turned {turned:.1f} deg" if turned >= 0.05 else "")
            if jog.why is not None:
                self.message = f"{jog.why}; {summary}"
            else:
                self.message = f"{label}: done, {summary}" + ("" if settled else " (still settling)")

    def _step(self, axis: int, sign: int) -> None:
        label = (
            f"{'+' if sign > 0 else '-'}{AXES[axis]} "
            + (f"{self.ladder[self.level][0]:g} mm" if axis < 3 else f"{self.ladder[self.level][1]:g} deg")
            + f" ({self.frame.value})"
        )
        if self._motion is not None:
            self.message = f"{label} ignored: busy with {self._motion.label} (space stops)"
            return
        values = np.zeros(6)
        values[axis] = sign * (self.step_m if axis < 3 else self.step_rad)
        goal, mask = relative_goal(
            self.arm, self._reference(), values[:3], values[3:], self.frame.value, self.controller.q
        )
        try:
            plan = self.controller.plan_move(goal, path="line", mask=mask)
        except PlanningError as exc:
            self.message = f"{label} refused, not moving: {exc}"  # (its hint, a joint-space move, is no teleop step)
            return
        self._start(_Motion(label, plan, goal, mask))

    def _reference(self) -> NDArray[np.float64]:
        """The pose a step starts from: the measured tool pose, or the last goal when the arm stands on it."""
        T = self.controller.pose()
        if self._last_goal is None:
            return T
        goal, mask = self._last_goal
        e = pose_error(goal, T)
        if np.linalg.norm(e[:3]) > _SNAP_POSITION:
            return T
        reference = T.copy()
        reference[:3, 3] = goal[:3, 3]
        if np.all(mask[3:] > 0) and np.linalg.norm(e[3:]) <= _SNAP_ROTATION:
            reference[:3, :3] = goal[:3, :3]
        return reference

    def _home(self, pose: str = "home") -> None:
        if self.busy:
            self.message = f"{pose} ignored: busy with {self._activity()} (space stops)"
            return
        c = self.controller
        try:
            plan = joint_move(self.arm, c.q, named_pose(self.arm, pose), dt=c.dt, speed=c.speed)
        except (PlanningError, UsageError) as exc:  # UsageError: the arm has no such pose
            self.message = f"{pose} refused, not moving: {exc}"
            return
        self._last_goal = None
        self._start(_Motion(pose, plan, None, None))

    def _set_gripper(self, open_: bool) -> None:
        g = self.arm.gripper
        if g is None:
            self.message = f"{self.arm.name} has no gripper"
            return
        self._gripper = g.open if open_ else g.closed
        self.message = f"gripper {'opening' if open_ else 'closing'} to {math.degrees(self._gripper):.1f} deg"

    # ------------------------------------------------------------------------------------------ ticks

    def _start(self, motion: _Motion) -> None:
        self._motion = motion
        self.message = f"{motion.label}..."

    def update(self) -> None:
        """One control tick: the next sample of the running motion, else hold the last target."""
        motion = self._motion
        c = self.controller
        if motion is None:
            if self._jog is not None:
                self._update_jog(self._jog)
                return
            c.tick(self._hold, gripper=self._gripper)
            return
        plan = motion.plan
        steps = max(1, int(math.ceil(plan.duration / c.dt - 1e-9)))
        if motion.k < steps:
            motion.k += 1
            q, _ = plan.sample(plan.t[0] + motion.k * c.dt)
            c.tick(q, gripper=self._gripper)
            return
        self._hold = plan.q[-1].copy()
        c.tick(self._hold, gripper=self._gripper)
        motion.settle_ticks += 1
        settled = float(np.max(np.abs(c.q - self._hold))) <= c.settle_tolerance
        if settled or motion.settle_ticks * c.dt >= SETTLE_TIMEOUT:
            self._finish(motion, settled)

    def _finish(self, motion: _Motion, settled: bool) -> None:
        self._motion = None
        note = "" if settled else " (still settling)"
        if motion.goal is None or motion.mask is None:
            self.message = f"{motion.label}: done{note}"
            return
        e = pose_error(motion.goal, self.controller.pose()) * (motion.mask > 0)
        self._last_goal = (motion.goal, motion.mask)
        turn = f", {math.degrees(float(np.linalg.norm(e[3:]))):.2f} deg" if np.any(motion.mask[3:] > 0) else ""
        self.message = f"{motion.label}: done, {np.linalg.norm(e[:3]) * 1000:.2f} mm{turn} from the goal{note}"

    def notice(self, text: str) -> None:
        """Show ``text`` (one line: a protective stop resumed, the gate holding the arm at the workspace's edge)
        as the message."""
        self.message = text

    def stop(self) -> None:
        """Abandon the running motion (if any): brake within the limits, then hold where the arm came to rest."""
        label = self._activity()
        if label is None:
            return
        self._motion = self._jog = None
        self._blocked = None
        self.controller.stop()
        last = self.controller.gate.last
        self._hold = self.controller.q if last is None else last
        self._last_goal = None
        self.message = f"stopped {label}"


def _planar_axis(arm: Arm) -> NDArray[np.float64] | None:
    """For a planar-wrist arm (task: position + pitch, OM-X) the (x, y) m of its vertical first joint, else None."""
    task = arm_task(arm)
    if task.full or "pitch" not in task.components or "yaw" in task.components:
        return None
    return np.array(arm.chain_constants[0][:2, 3])
