"""A continuous Cartesian jog: the tool moving at a commanded velocity, re-targeted every control tick.

Each tick of :meth:`CartesianJog.tick` (1) ramps the tool's velocity (6,) — m/s along and rad/s about the axes of
the base or tool frame — towards the one asked, at a bounded Cartesian acceleration (so a new direction blends
in and a release decelerates, never a jump), (2) moves the Cartesian target by it and solves armctl's DLS IK for
it from the last solution (one warm-started search), (3) refuses a target that cannot be had — IK does not
converge (out of reach, a joint limit, a singularity), the joints would have to move faster than their limits
allow (near a singularity), or the arm would leave its workspace — and then stops in that direction, saying why,
(4) follows the joint target online with ``ruckig`` (bounded joint velocity, acceleration and jerk, with the IK's
joint velocity as the target velocity), and (5) sends the result through :meth:`Controller.tick`, the safety
gate. A command the gate changed resynchronises the generator with the gate. Units: SI (m, rad, s).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray
from ruckig import ControlInterface, InputParameter, OutputParameter, Result, Ruckig, Synchronization

from armctl.kinematics.ik import IKStatus
from armctl.motion.collision import outside_now, workspace_violation
from armctl.motion.line_path import pitch_of
from armctl.motion.planning import JERK_WINDOW
from armctl.text import fmt_joint, joint_scale
from armctl.transforms import pose, rpy_to_matrix

if TYPE_CHECKING:
    from armctl.motion.controller import Controller

__all__ = ["CartesianJog", "RAMP_TIME"]

RAMP_TIME = 0.2  # s: the tool goes from rest to the set speed (and back) in this long: decel distance = v·RAMP_TIME/2
TRACK_TIME = 0.05  # s: the time constant in which the joints close a lag behind the IK target
_REST_POSITION, _REST_SPEED = 1e-6, 1e-4  # rad, rad/s: the joints are on the target and at rest
_AT_LIMIT = math.radians(1.0)  # rad: a joint this close to a limit is at it
_SINGULAR = 1e-3  # a task Jacobian whose singular values span more than 1000:1 is (near) singular


class CartesianJog:
    """One continuous jog of the tool of ``controller``'s arm from where the gate last commanded it, in ``frame``
    ("base" or "tool") with task weights ``mask`` (6,). ``planar_axis``: for a planar-wrist arm (OM-X) the (x, y)
    m of its vertical first joint — base-frame goals then keep the yaw pointing at the tool and turn only the
    pitch, as steps do."""

    def __init__(
        self,
        controller: Controller,
        frame: str,
        mask: NDArray[np.float64],
        planar_axis: NDArray[np.float64] | None = None,
    ) -> None:
        c = self.controller = controller
        self.arm = c.plan_arm  # the limits less the margin, as plans use
        self.frame, self.mask, self.planar_axis = frame, np.asarray(mask, dtype=float), planar_axis
        n = self.arm.n
        last = c.gate.last
        self.q_goal = (c.q if last is None else last).copy()  # the IK solution followed (n,) rad
        self.target = self.arm.fk(self.q_goal)  # the Cartesian target (4, 4)
        self.velocity = np.zeros(6)  # the tool's (6,) m/s, rad/s, in the frame
        self.vmax = self.arm.max_velocity * c.speed
        self.amax = amax = self.arm.max_acceleration * c.speed
        self._otg = Ruckig(n, c.dt)
        self._in, self._out = InputParameter(n), OutputParameter(n)
        self._in.control_interface = ControlInterface.Velocity
        self._in.synchronization = Synchronization.No  # each joint to its velocity as fast as its limits allow
        self._in.max_velocity = self.vmax.tolist()
        self._in.max_acceleration = amax.tolist()
        self._in.max_jerk = (2.0 * amax / JERK_WINDOW).tolist()  # as plans: jerk ≤ 2·a_max/JERK_WINDOW
        self._sync(self.q_goal, c.gate.velocity)
        self._settled_generator = True

    def _sync(self, q: NDArray[np.float64], v: NDArray[np.float64]) -> None:
        self._in.current_position = q.tolist()
        self._in.current_velocity = v.tolist()
        self._in.current_acceleration = [0.0] * self.arm.n

    @property
    def at_rest(self) -> bool:
        """Whether the tool's velocity is zero and the joints have reached the target at rest."""
        return not np.any(self.velocity) and self._settled_generator

    def tick(
        self, desired: NDArray[np.float64], accel: tuple[float, float], gripper: float | None
    ) -> tuple[NDArray[np.float64], str | None]:
        """One control period towards the frame velocity ``desired`` (6,) m/s, rad/s, the velocity changing by at
        most ``accel`` = (m/s², rad/s²) per second; the gripper to ``gripper`` rad (or None). Returns the command
        sent (n,) rad and why the jog stopped in its direction this tick, or None."""
        c, dt = self.controller, self.controller.dt
        change = np.asarray(desired, dtype=float) - self.velocity
        for part, limit in ((slice(0, 3), accel[0] * dt), (slice(3, 6), accel[1] * dt)):
            size = float(np.linalg.norm(change[part]))
            if size > limit:
                change[part] *= limit / size
        self.velocity = self.velocity + change
        if np.all(np.abs(self.velocity) < 1e-12):
            self.velocity = np.zeros(6)
        why = None
        joint_velocity = np.zeros(self.arm.n)
        if np.any(self.velocity):
            goal = self._advance(self.target, self.velocity * dt)
            result = self.arm.ik(goal, q0=self.q_goal, mask=self.mask, max_searches=1)
            why = self._refusal(result.q, result.status)
            if why is None:
                joint_velocity = (result.q - self.q_goal) / dt
                self.target, self.q_goal = goal, result.q.copy()
            else:
                self.velocity = np.zeros(6)
        inp = self._in
        inp.target_position = self.q_goal.tolist()
        # Tracking, not arriving: the generator is asked for the target's joint velocity plus a pull towards the
        # target that closes a lag in TRACK_TIME, reached within the velocity, acceleration and jerk limits. Every
        # joint's lag then decays alike, so the tool stays on its path (a position target reached time-optimally
        # would be reached joint by joint, each on its own schedule, off the path).
        current = np.array(inp.current_position)
        lag = self.q_goal - current
        wanted_velocity = np.clip(joint_velocity + lag / TRACK_TIME, -0.99 * self.vmax, 0.99 * self.vmax)
        inp.target_velocity = wanted_velocity.tolist()
        state = self._otg.update(inp, self._out)
        if state in (Result.Working, Result.Finished):
            self._out.pass_to_input(inp)
            wanted = np.array(self._out.new_position)
            speed = np.abs(np.array(self._out.new_velocity))
            self._settled_generator = (
                not np.any(joint_velocity)
                and float(np.max(np.abs(self.q_goal - wanted))) < _REST_POSITION
                and float(np.max(speed)) < _REST_SPEED
            )
            if self._settled_generator:
                wanted = self.q_goal.copy()  # within 1e-6 rad at a crawl: the target itself
                self._sync(wanted, np.zeros(self.arm.n))
        else:  # the generator refused its input (it should not): ask to hold; the gate brakes within the limits
            wanted = np.array(inp.current_position)
            why = why or f"the trajectory generator stopped ({state})"
            self.velocity = np.zeros(6)
        command = c.tick(wanted, gripper=gripper)
        if command.limited:  # the gate changed it: continue from what it sent
            self._sync(np.array(command.q), c.gate.velocity)
            self._settled_generator = False
            stop = c.gate.workspace_stop
            if stop is not None:
                why = why or f"the edge of the workspace (going on, {stop})"
                self.velocity = np.zeros(6)
                self.q_goal = c.gate.stopping_point()
                self.target = self.arm.fk(self.q_goal)
        return np.array(command.q), why

    def _advance(self, T: NDArray[np.float64], step: NDArray[np.float64]) -> NDArray[np.float64]:
        """``T`` (4, 4) moved by ``step`` (6,) m, rad along/about the frame's axes."""
        if self.frame == "tool":
            return T @ pose(step[:3], step[3:])
        goal = T.copy()
        goal[:3, 3] = T[:3, 3] + step[:3]
        if self.planar_axis is not None:  # a planar wrist: the yaw follows the position, the pitch turns
            p, axis = goal[:3, 3], self.planar_axis
            yaw_now = math.atan2(T[1, 3] - axis[1], T[0, 3] - axis[0])
            yaw = math.atan2(p[1] - axis[1], p[0] - axis[0])
            return pose(p, [0.0, pitch_of(T, yaw_now) + float(step[4]), yaw])
        goal[:3, :3] = rpy_to_matrix(step[3:]) @ T[:3, :3]
        return goal

    def _refusal(self, q: NDArray[np.float64], status: IKStatus) -> str | None:
        """Why the solution ``q`` (n,) rad of the next target cannot be taken (in words), or None."""
        arm = self.arm
        names = arm.joint_names
        if status is not IKStatus.CONVERGED:
            if status is IKStatus.JOINT_LIMITS:
                room = np.minimum(q - arm.lower, arm.upper - q) / arm.per_radian  # a slide's mm counted as deg
                j = int(np.argmin(room))
                return f"a joint limit ({names[j]} at {fmt_joint(float(q[j]), arm.prismatic[j], '.1f')})"
            if status is IKStatus.SINGULAR or self._near_singular():
                return "a singularity"
            return "the edge of the reach"
        speed = np.abs(q - self.q_goal) / self.controller.dt / self.vmax
        j = int(np.argmax(speed))
        if speed[j] > 1.0:
            room = min(self.q_goal[j] - arm.lower[j], arm.upper[j] - self.q_goal[j])
            slides = arm.prismatic[j]
            if room < _AT_LIMIT * arm.per_radian[j]:  # a joint of a full turn, wrapped to its other end: at its limit
                return f"a joint limit ({names[j]} at {fmt_joint(float(self.q_goal[j]), slides, '.1f')})"
            need, most = float(speed[j] * self.vmax[j]), float(self.vmax[j])
            return (
                f"a singularity ({names[j]} would have to {'move' if slides else 'turn'} "
                f"{fmt_joint(need, slides, '.0f', per='/s')}, over its {most * joint_scale(slides):.0f})"
            )
        if outside_now(arm, q)[0]:
            return f"the edge of the workspace ({workspace_violation(arm, q)})"
        return None

    def _near_singular(self) -> bool:
        """Whether the task Jacobian where the joints are aimed is (nearly) singular: its smallest singular value
        under :data:`_SINGULAR` of its largest (a target that IK cannot follow there is a singularity, not the
        edge of the reach)."""
        J = self.arm.jacobian(self.q_goal)[self.mask > 0]
        sv = np.linalg.svd(J, compute_uv=False)
        return bool(sv.size and sv[-1] < _SINGULAR * max(float(sv[0]), 1e-12))
