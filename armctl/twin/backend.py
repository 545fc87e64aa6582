"""The MuJoCo backend: the arm's twin (:mod:`armctl.twin.mjcf`) stepped in lockstep with the controller's clock.

Physics advances only in :meth:`MujocoBackend.wait`, so a run is deterministic and goes as fast as the CPU allows;
``realtime=True`` additionally sleeps so simulated time keeps pace with the wall clock. The simulation starts
settled at the home pose (``qpos = arm.home``, goal = home, gripper open).

The servo loop (:class:`ServoLoop`): ``TUNED`` (default) is each joint's PID (``sim/README.md``) with gravity
compensation (switched on here; the model files leave it off) and feed-forward of the commanded velocity and
acceleration (the latter through the arm's inertia at the present pose), the goal interpolated linearly over each
command period — within the servo's torque and back-EMF speed limits, so a gated trajectory is tracked to a few
hundredths of a degree while a jump still takes the time torque and speed allow. ``STOCK`` is a Dynamixel at
factory gains: P only (Position P Gain 800), goals taken as steps, no gravity compensation — it lags and sags like
the real thing.

Torque semantics follow a Dynamixel: torque off disables the actuators (no servo force, no back-EMF braking,
no gravity compensation: the joints go limp, held back only by gearbox friction) and commands are stored but not
acted on; torque on holds the present position (goal := present) until the next command.

Sim-only extras, for tests and demos (not part of :class:`~armctl.motion.backend.Backend`):
:meth:`~MujocoBackend.hand_guide` / :meth:`~MujocoBackend.release_hand` push the joints as a hand would, through a
spring; :meth:`~MujocoBackend.place` puts the arm at rest at a pose; ``model``/``data`` expose the raw MuJoCo state.
"""

from __future__ import annotations

import time
from enum import Enum
from typing import TYPE_CHECKING, NamedTuple

import mujoco
import numpy as np
from numpy.typing import ArrayLike, NDArray

from armctl.errors import BackendError
from armctl.motion.backend import Backend
from armctl.motion.gate import GatedCommand
from armctl.twin.feedforward import GoalRate, motion_torque
from armctl.twin.geometry import finger_opening
from armctl.twin.mjcf import FF, POS, VEL, load_model

if TYPE_CHECKING:
    from armctl.model.arm import Arm

__all__ = ["MujocoBackend", "ServoLoop"]

HAND_STIFFNESS_FACTOR = 10.0  # a firm hand: spring stiffness = this × the joint servo's kp (N·m/rad)


class ServoLoop(Enum):
    """How the simulated servos close their loop (see the module docstring)."""

    TUNED = "tuned"
    STOCK = "stock"


class _GoalRamp(NamedTuple):
    """The joints' position goals (n,) rad moving from ``start`` to ``goal`` over ``period`` s from time ``t0``."""

    start: NDArray[np.float64]
    goal: NDArray[np.float64]
    t0: float
    period: float


class MujocoBackend(Backend):
    """Simulated arm. ``timestep`` s of physics per step; ``realtime`` paces :meth:`wait` to the wall clock;
    ``torque`` is the torque state after :meth:`connect`; ``servo_loop`` as in :class:`ServoLoop`."""

    def __init__(
        self,
        arm: Arm,
        *,
        timestep: float = 0.002,
        realtime: bool = False,
        torque: bool = True,
        servo_loop: ServoLoop | str = ServoLoop.TUNED,
    ) -> None:
        if not timestep > 0:
            raise ValueError(f"timestep must be positive, got {timestep} s")
        self.arm = arm
        self.timestep = float(timestep)
        self.realtime = realtime
        self.servo_loop = ServoLoop(servo_loop)
        self._torque_on_connect = torque
        self._model: mujoco.MjModel | None = None
        self._data: mujoco.MjData | None = None
        self._torque = False
        self._ramp: _GoalRamp | None = None  # the first-order hold of the last command (TUNED)

    # ---------------------------------------------------------------------------------------- connection

    def connect(self) -> None:
        """Build the twin and start settled at home (idempotent: a second call keeps the running state)."""
        if self._model is not None:
            return
        self._drop_gate()
        model = load_model(self.arm, gravcomp=self.servo_loop is ServoLoop.TUNED)
        model.opt.timestep = self.timestep
        data = mujoco.MjData(model)
        mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
        arm, joint = self.arm, model.joint
        self._jnt = np.array([joint(j.name).id for j in arm.joints])
        self._qadr = model.jnt_qposadr[self._jnt]
        self._dadr = model.jnt_dofadr[self._jnt]
        self._cadr = np.array([model.actuator_ctrladr[model.actuator(j.name).id] for j in arm.joints])
        self._gripper_qadr = self._gripper_cadr = None
        self._finger_qadr = np.zeros(0, dtype=int)
        if arm.gripper is not None:
            g = arm.gripper.name
            self._gripper_qadr = int(model.jnt_qposadr[joint(g).id])
            self._gripper_cadr = int(model.actuator_ctrladr[model.actuator(g).id])
            self._finger_qadr = model.jnt_qposadr[[joint(f"{g}_finger_{s}").id for s in ("left", "right")]]
        self._actuated_dofs = model.jnt_dofadr[model.actuator_trnid[:, 0]]
        if self.servo_loop is ServoLoop.STOCK:  # factory Dynamixel: no I, no D (and no gravity compensation)
            model.actuator_gainprm[:, 0] = 0.0  # pid: gainprm[0] = ki
            model.actuator_biasprm[:, 2] = 0.0  # pid: biasprm = [0, -kp, -kv]
        self._kp = -model.actuator_biasprm[:, 1].copy()
        self._emf_damping = model.actuator_damping.copy()
        self._friction = model.dof_damping[self._dadr].copy()
        self._gravcomp = model.body_gravcomp.copy()
        self._mass = np.zeros((model.nv, model.nv))
        self._rate = GoalRate()
        self._model, self._data = model, data
        self._torque = True
        self._hold_here()
        self._target_time = data.time
        self._wall_anchor = time.perf_counter() - data.time
        if not self._torque_on_connect:
            self.set_torque(False)

    def close(self) -> None:
        """Drop the simulation (idempotent). A later :meth:`connect` starts afresh at home."""
        self._model = self._data = None
        self._torque = False
        self._drop_gate()

    @property
    def connected(self) -> bool:
        return self._model is not None

    @property
    def model(self) -> mujoco.MjModel:
        """The compiled MuJoCo model (raises :class:`BackendError` before :meth:`connect`)."""
        return self._live()[0]

    @property
    def data(self) -> mujoco.MjData:
        """The MuJoCo state (raises :class:`BackendError` before :meth:`connect`)."""
        return self._live()[1]

    def _live(self) -> tuple[mujoco.MjModel, mujoco.MjData]:
        if self._model is None or self._data is None:
            raise BackendError(f"MuJoCo backend for {self.arm.name} is not connected")
        return self._model, self._data

    # ---------------------------------------------------------------------------------------- protocol

    def read_positions(self) -> NDArray[np.float64]:
        """Joint positions (n,) rad, at simulated time :attr:`measured_at`."""
        data = self._live()[1]
        self._measured_at = float(data.time)
        return data.qpos[self._qadr].copy()

    def read_velocities(self) -> NDArray[np.float64]:
        """Joint velocities (n,) rad/s."""
        return self._live()[1].qvel[self._dadr].copy()

    def read_gripper(self) -> float | None:
        """Gripper servo angle in rad, or None without a gripper."""
        data = self._live()[1]
        return None if self._gripper_qadr is None else float(data.qpos[self._gripper_qadr])

    def command_positions(self, command: GatedCommand) -> None:
        """Set the servo goals (rad) from a gated command of this backend's gate (checked again here, see
        :class:`~armctl.motion.backend.Backend`); stored but not acted on while torque is off."""
        model, data = self._live()
        q, gripper = self._accept(command)
        self._sent()
        if gripper is not None and self._gripper_cadr is not None:
            data.ctrl[self._gripper_cadr] = gripper
        if self.servo_loop is ServoLoop.STOCK:
            data.ctrl[self._cadr + POS] = q
            return
        velocity, acceleration, period = self._rate.update(q, command.t)
        damping = self._emf_damping[: self.arm.n] + self._friction  # joint actuators come first
        data.ctrl[self._cadr + VEL] = velocity
        data.ctrl[self._cadr + FF] = motion_torque(model, data, self._dadr, velocity, acceleration, damping, self._mass)
        if period > 0:  # first-order hold: the goal ramps from where it is to q over one period (see wait)
            self._ramp = _GoalRamp(data.ctrl[self._cadr + POS].copy(), q, float(data.time), period)
        else:
            data.ctrl[self._cadr + POS] = q
            self._ramp = None

    @property
    def torque(self) -> bool:
        """Whether the servos are powered."""
        return self._torque

    def set_torque(self, on: bool) -> None:
        """Power the servos (holding the present pose) or let the joints go limp."""
        model, _ = self._live()
        if on == self._torque:
            return
        if on:
            model.opt.disableflags &= ~int(mujoco.mjtDisableBit.mjDSBL_ACTUATION)
            model.actuator_damping[:] = self._emf_damping
            model.body_gravcomp[:] = self._gravcomp
            self._torque = True
            self._hold_here()
            self.resync_gate(force=True)  # the servos hold where they are: so does the gate
        else:
            model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_ACTUATION)
            model.actuator_damping[:] = 0.0  # open windings: no back-EMF braking
            model.body_gravcomp[:] = 0.0  # (the fingers' share is passive: it would stay otherwise)
            self._torque = False

    def now(self) -> float:
        """Simulated time in s since :meth:`connect`."""
        return float(self._live()[1].time)

    def wait(self, dt: float) -> None:
        """Advance the physics by ``dt`` s (rounded to whole steps, without drift over many calls)."""
        if dt < 0:
            raise ValueError(f"cannot wait a negative time ({dt} s)")
        model, data = self._live()
        self._target_time += dt
        steps = int(round((self._target_time - data.time) / self.timestep))
        while steps > 0 and self._ramp is not None:  # the goal at mid-step, until the ramp is done
            start, goal, t0, period = self._ramp
            s = min(1.0, (data.time + 0.5 * self.timestep - t0) / period)
            data.ctrl[self._cadr + POS] = start + s * (goal - start)
            if s >= 1.0:
                self._ramp = None
            mujoco.mj_step(model, data)
            steps -= 1
        if steps > 0:
            mujoco.mj_step(model, data, steps)
        self._check_health(data)
        if self.realtime:
            delay = self._wall_anchor + data.time - time.perf_counter()
            if delay > 0:
                time.sleep(delay)

    def _check_health(self, data: mujoco.MjData) -> None:
        bad = int(mujoco.mjtWarning.mjWARN_BADQACC)
        if data.warning[bad].number or not np.all(np.isfinite(data.qpos)):
            raise BackendError(f"MuJoCo simulation of {self.arm.name} became unstable at t = {data.time:.3f} s")

    def _hold_here(self) -> None:
        """Goal := present position, feed-forward off, and each servo's integral preloaded with the torque that
        holds the present pose against whatever gravity compensation leaves (bumpless: no sag at start)."""
        model, data = self._live()
        data.ctrl[:] = 0.0
        self._ramp = None
        self._rate.reset()
        data.ctrl[self._cadr + POS] = data.qpos[self._qadr]
        if self._gripper_cadr is not None:
            data.ctrl[self._gripper_cadr] = data.qpos[self._gripper_qadr]
        data.act[:] = 0.0
        mujoco.mj_forward(model, data)
        ki, imax = model.actuator_gainprm[:, 0], model.actuator_dynprm[:, 0]  # pid: ki; integral clamp
        if np.any(ki > 0):
            need = (data.qfrc_bias - data.qfrc_gravcomp)[self._actuated_dofs]
            hold = np.divide(need, ki, out=np.zeros_like(need), where=ki > 0)
            data.act[model.actuator_actadr[ki > 0]] = np.clip(hold, -imax, imax)[ki > 0]
            mujoco.mj_forward(model, data)

    # ---------------------------------------------------------------------------------------- sim-only

    def hand_guide(self, q_target: ArrayLike, *, stiffness: float | ArrayLike | None = None) -> None:
        """Push the joints towards ``q_target`` (n,) rad as a hand would: a spring (N·m/rad, default 10× each
        servo's kp, with near-critical damping) acts from the next :meth:`wait` until :meth:`release_hand`.

        Meant for torque off (teach by demonstration); with torque on the hand fights the servos.
        """
        model, data = self._live()
        q = np.clip(np.asarray(q_target, dtype=float), self.arm.lower, self.arm.upper)
        if q.shape != (self.arm.n,):
            raise ValueError(f"q_target must have shape ({self.arm.n},), got {q.shape}")
        k = np.broadcast_to(
            HAND_STIFFNESS_FACTOR * self._kp[: self.arm.n] if stiffness is None else np.asarray(stiffness, dtype=float),
            (self.arm.n,),
        )
        mujoco.mj_fullM(model, data, self._mass)
        inertia = np.diag(self._mass)[self._dadr]
        model.jnt_stiffness[self._jnt] = k
        model.qpos_spring[self._qadr] = q
        model.dof_damping[self._dadr] = self._friction + 2.0 * np.sqrt(k * inertia)

    def release_hand(self) -> None:
        """Let go: remove the hand's spring (the arm then does what torque and gravity make it do)."""
        model, _ = self._live()
        model.jnt_stiffness[self._jnt] = 0.0
        model.dof_damping[self._dadr] = self._friction

    def place(self, q: ArrayLike, gripper: float | None = None) -> None:
        """Put the arm at rest at ``q`` (n,) rad (clipped to the limits) with goal = ``q``: a test fixture, not
        physics. ``gripper`` (rad) sets the gripper likewise."""
        _, data = self._live()
        q = np.clip(np.asarray(q, dtype=float), self.arm.lower, self.arm.upper)
        data.qpos[self._qadr] = q
        if gripper is not None and self.arm.gripper is not None:
            g = float(np.clip(gripper, self.arm.gripper.lower, self.arm.gripper.upper))
            data.qpos[self._gripper_qadr] = g
            data.qpos[self._finger_qadr] = finger_opening(self.arm, g)
        data.qvel[:] = 0.0
        self._hold_here()
        self.resync_gate(force=True)
