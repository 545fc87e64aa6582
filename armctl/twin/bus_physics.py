"""The MuJoCo twin behind a virtual bus: a :class:`~armctl.dynamixel.virtual_bus.PhysicsHook` driven by the servos' registers.

``VirtualBus.from_arm(arm, physics=TwinPhysics(arm))`` makes the emulated servos move the twin (:mod:`armctl.twin.mjcf`)
instead of following their kinematic profile model: Goal Position sets the joint's position actuator, Torque Enable
switches it on or off (off: no servo force and no back-EMF braking, so the joint falls under gravity as a real
limp arm does), Present Position reads the simulated joint. Ticks follow the config's servo map
(:mod:`armctl.dynamixel.servo_map`; the twin stands for the physical arm, so calibration files do not apply to it).

Threading: a background thread steps the physics in real time (in chunks of at most ``max_chunk`` steps). The
bus calls the hook methods with its own lock held, so each of them only takes this object's lock, which the
stepping thread holds for one chunk (well under a millisecond) and never while it waits for anything else: no
deadlock, and replies are never held up by physics. A read or a goal first steps the twin up to the wall
clock (so on a machine too busy to run the thread on time, the servos still report the arm as it is now, not
as it was when the thread last ran). If the machine cannot keep up (more than ``max_lag`` s behind),
simulated time is let slip rather than run in a burst.

Modelling choices: each servo is the twin's PID position loop; it holds its load through its integral term,
preloaded with the torque that holds the present pose whenever torque comes on (so torque on is bumpless), rather
than through the model's gravity compensation, which acts on whole bodies and so cannot follow one servo's torque
switch. Both servos of a two-servo joint drive the twin's one actuator (its gains already count both);
it is on while either servo has torque on and aims at the mean of their goals (two equal position servos pulling
against each other settle there). The power-up pose is ``q0`` (default the home pose) with torque off; a bus
built ``powered`` (``VirtualBus.from_arm``) turns each servo's torque on at once, holding it there.

Feed-forward (X-series Feedforward 1st/2nd Gain, factory 0): while a joint's servo has torque on and non-zero
feed-forward gains (``DynamixelBackend`` writes them at connect), the joint is driven as
:class:`~armctl.twin.backend.MujocoBackend` ``TUNED`` drives it (:mod:`armctl.twin.feedforward`): the goal
ramps over the time since the previous goal, the goal rate goes into the actuator's velocity input, and its torque
input gets the torque the motion needs plus the joint's gravity/bias torque at the present state (so the integral
starts at zero). A goal stream that stops (no goal for :data:`STREAM_TIMEOUT` s past its period) holds, without
feed-forward of motion; a goal after a longer pause than :data:`MAX_GOAL_PERIOD` is a step.
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray

from armctl.dynamixel.servo_map import Channel, Role, ServoMap
from armctl.twin.feedforward import GoalRate, motion_torque
from armctl.twin.geometry import finger_opening
from armctl.twin.mjcf import FF, POS, TIMESTEP, VEL, load_model

if TYPE_CHECKING:
    from armctl.model.arm import Arm

__all__ = ["TwinPhysics"]

MAX_GOAL_PERIOD = 0.1  # s: a goal later than this after the previous one is a step, not a stream
STREAM_TIMEOUT = 0.05  # s
SAME_GOAL = 0.001  # s: goals of one joint's servos closer than this count as one
CLOCK_SAMPLES = 20  # goal periods averaged for a stream's clock (arrival times jitter with the bus)


class _Address(NamedTuple):
    """Where one joint (or the gripper) lives in the MuJoCo model."""

    actuator: int  # actuator id
    qpos: int  # qpos address of the joint
    dof: int  # dof address of the joint


@dataclass(frozen=True)
class _Ramp:
    """A feed-forward joint's position goal (rad): from ``start`` to ``goal`` over ``period`` s from simulated time
    ``t0`` (``period`` 0: held at ``goal``), with the desired ``velocity`` (rad/s) and ``acceleration`` (rad/s²)."""

    start: float
    goal: float
    t0: float
    period: float
    velocity: float
    acceleration: float

    @classmethod
    def hold(cls, goal: float, t0: float) -> _Ramp:
        """Held at ``goal`` from ``t0``: no stream, no feed-forward of motion."""
        return cls(goal, goal, t0, 0.0, 0.0, 0.0)


class _StreamClock(NamedTuple):
    """A joint's goal stream: the last goal's arrival (s, simulated), the stream time it stood for, the mean period
    between goals (s) and how many periods went into it."""

    arrival: float
    stream: float
    period: float
    periods: int


class TwinPhysics:
    """The twin of ``arm`` as a physics hook; see the module docstring. ``q0`` (n,) rad and ``gripper`` (rad) are
    the power-up pose; ``timestep`` s the physics step."""

    def __init__(
        self,
        arm: Arm,
        *,
        q0: ArrayLike | None = None,
        gripper: float | None = None,
        timestep: float = TIMESTEP,
        max_chunk: int = 50,
        max_lag: float = 0.5,
    ) -> None:
        import mujoco

        self._mj = mujoco
        self.arm = arm
        self.servo_map = ServoMap.from_arm(arm)
        model = load_model(arm)
        model.opt.timestep = float(timestep)
        data = mujoco.MjData(model)
        mujoco.mj_resetDataKeyframe(model, data, model.key("home").id)
        self.model, self.data = model, data
        self.max_chunk, self.max_lag = int(max_chunk), float(max_lag)
        self._catch_up_steps = max(self.max_chunk, int(math.ceil(self.max_lag / float(timestep))))
        # every actuator in its own group, so that each can be disabled on its own (opt.disableactuator)
        model.actuator_group[:] = np.arange(model.nactuator)
        self._damping = model.actuator_damping.copy()
        self._adr: dict[int, _Address] = {}  # joint index (n: the gripper) -> where it is in the model
        self._ctrl: dict[int, int] = {}  # actuator -> its position input in data.ctrl
        names = [j.name for j in arm.joints] + ([arm.gripper.name] if arm.gripper is not None else [])
        for index, name in enumerate(names):
            joint = model.joint(name)
            actuator = model.actuator(name).id
            self._adr[index] = _Address(actuator, int(joint.qposadr[0]), int(joint.dofadr[0]))
            self._ctrl[actuator] = int(model.actuator_ctrladr[actuator])
        self._fingers = []
        if arm.gripper is not None:
            self._fingers = [int(model.joint(f"{arm.gripper.name}_finger_{s}").qposadr[0]) for s in ("left", "right")]
        if q0 is not None:
            q0 = np.asarray(q0, dtype=float)
            for i in range(arm.n):
                data.qpos[self._adr[i].qpos] = q0[i]
        if gripper is not None and arm.gripper is not None:
            self._place_gripper(float(gripper))
        data.qvel[:] = 0.0
        data.ctrl[:] = 0.0  # every input (velocity and feed-forward ones included) off; goals below
        for actuator, qadr, _ in self._adr.values():
            data.ctrl[self._ctrl[actuator]] = data.qpos[qadr]
        data.act[:] = 0.0
        # each servo holds its load through its own integral term (preloaded at torque on), not through the
        # model's body-wide gravity compensation, which cannot be switched off joint by joint
        model.body_gravcomp[:] = 0.0
        model.opt.disableactuator = (1 << model.nactuator) - 1  # power-up: torque off everywhere
        model.actuator_damping[:] = 0.0
        mujoco.mj_forward(model, data)
        self._on = {c.servo_id: False for c in self.servo_map.channels}
        self._goal = {c.servo_id: self._joint_q(c) for c in self.servo_map.channels}
        self._ffon = {c.servo_id: False for c in self.servo_map.channels}  # non-zero Feedforward gains
        self._inputs = {a: int(model.actuator_ctrlnum[a]) for a in range(model.nactuator)}
        self._drive: dict[int, _Ramp] = {}  # the joints driven with feed-forward, by index
        self._rate = {i: GoalRate(SAME_GOAL) for i in range(arm.n)}
        self._clock: dict[int, _StreamClock] = {}
        self._fdamp = {
            i: float(self._damping[self._adr[i].actuator] + model.dof_damping[self._adr[i].dof]) for i in range(arm.n)
        }
        self._mass = np.zeros((model.nv, model.nv))
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._anchor = 0.0
        self.error: str | None = None  # set if the simulation went unstable (it then stops advancing)

    # ------------------------------------------------------------------------------------------- the hook

    def read_ticks(self, servo_id: int) -> float:
        """Present Position of ``servo_id`` in ticks (unrounded). An id the arm does not have (a servo being
        built, still at its factory ID, or one added to the bus by hand) reads its model's centre tick."""
        self._ensure_running()
        if servo_id not in self.servo_map:
            return 2048.0
        c = self.servo_map.channel(servo_id)
        with self._lock:
            self._advance(self._catch_up_steps)
            q = self._joint_q(c)
        return c.to_tick_unrounded(q)

    def write_goal(self, servo_id: int, tick: int) -> None:
        """A servo's Goal Position took effect: aim its joint's actuator there."""
        self._ensure_running()
        if servo_id not in self.servo_map:
            return
        c = self.servo_map.channel(servo_id)
        with self._lock:
            self._advance(self._catch_up_steps)
            self._goal[servo_id] = c.to_rad(tick)
            self._update_actuator(c.index, new_goal=True)

    def set_torque(self, servo_id: int, on: bool) -> None:
        """Torque Enable changed on ``servo_id``."""
        self._ensure_running()
        if servo_id not in self.servo_map:
            return
        c = self.servo_map.channel(servo_id)
        with self._lock:
            self._on[servo_id] = bool(on)
            self._update_actuator(c.index)

    def servo_settings(self, servo_id: int, settings: dict[str, int]) -> None:
        """The servo's controller registers (Feedforward 1st/2nd Gain): non-zero gains switch feed-forward on."""
        if servo_id not in self.servo_map:
            return
        c = self.servo_map.channel(servo_id)
        on = bool(settings.get("Feedforward 1st Gain", 0) or settings.get("Feedforward 2nd Gain", 0))
        with self._lock:
            if on != self._ffon[servo_id]:
                self._ffon[servo_id] = on
                self._update_actuator(c.index)

    def set_ticks(self, servo_id: int, tick: float) -> None:
        """Move ``servo_id``'s joint to ``tick`` by hand (at rest); the other servo of the joint follows."""
        c = self.servo_map.channel(servo_id)
        q = c.to_rad(tick)
        with self._lock:
            if c.role is Role.GRIPPER:
                self._place_gripper(q)
            else:
                adr = self._adr[c.index]
                self.data.qpos[adr.qpos] = q
                self.data.qvel[adr.dof] = 0.0
            self._mj.mj_forward(self.model, self.data)

    # ------------------------------------------------------------------------------------------ lifecycle

    def start(self) -> TwinPhysics:
        """Start stepping in real time (idempotent; the hook methods start it too)."""
        self._ensure_running()
        return self

    def close(self) -> None:
        """Stop the stepping thread (idempotent)."""
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=2.0)

    def __enter__(self) -> TwinPhysics:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def time(self) -> float:
        """Simulated time in s."""
        with self._lock:
            return float(self.data.time)

    def at_rest(self, tolerance: float) -> bool:
        """Whether every joint (gripper fingers included) moves slower than ``tolerance`` (rad/s, m/s)."""
        self._ensure_running()
        with self._lock:
            return bool(np.abs(self.data.qvel).max(initial=0.0) < tolerance)

    def positions(self) -> NDArray[np.float64]:
        """The simulated joints (n,) rad."""
        with self._lock:
            return np.array([self.data.qpos[self._adr[i].qpos] for i in range(self.arm.n)])

    # ------------------------------------------------------------------------------------------ internals

    def _ensure_running(self) -> None:
        if self._thread is None and not self._stop.is_set():
            self._anchor = time.monotonic() - self.data.time
            self._thread = threading.Thread(target=self._run, name=f"TwinPhysics({self.arm.name})", daemon=True)
            self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(0.001):
            with self._lock:
                self._advance(self.max_chunk)

    def _advance(self, max_steps: int) -> None:
        """Step (lock held) towards the wall clock, at most ``max_steps`` steps. The stepping thread calls it in
        chunks; a read or a goal calls it too, so that on a machine too busy to run that thread on time the
        servos still answer with the arm as it is now, and goals take effect when they come."""
        mj, model, data, dt = self._mj, self.model, self.data, self.model.opt.timestep
        if self.error is not None:
            return
        behind = int((time.monotonic() - self._anchor - data.time) / dt)
        if behind * dt > self.max_lag:  # cannot keep up: let simulated time slip
            self._anchor += (behind - self.max_chunk) * dt
            behind = self.max_chunk
        steps = min(behind, max_steps)
        if steps > 0 and self._drive:
            for _ in range(steps):  # the feed-forward inputs at every step
                mj.mj_step1(model, data)
                self._drive_inputs(float(data.time) + 0.5 * dt)
                mj.mj_step2(model, data)
        elif steps > 0:
            mj.mj_step(model, data, steps)
        if steps > 0 and not np.all(np.isfinite(data.qpos)):
            self.error = f"the twin of {self.arm.name} became unstable at t = {data.time:.3f} s"

    def _joint_q(self, c: Channel) -> float:
        return float(self.data.qpos[self._adr[c.index].qpos])

    def _update_actuator(self, index: int, new_goal: bool = False) -> None:
        """Actuator of joint ``index``: on while any of its servos is; aimed at the mean goal of those that are.
        Only a goal written (``new_goal``) feeds a feed-forward joint's goal stream."""
        model, data = self.model, self.data
        actuator, _, dof = self._adr[index]
        servos = [c.servo_id for c in self.servo_map.channels if c.index == index]
        active = [self._goal[i] for i in servos if self._on[i]]
        bit = 1 << actuator
        was_on = not model.opt.disableactuator & bit
        ctrl = self._ctrl[actuator]
        driven = (
            index < self.arm.n and self._inputs[actuator] > FF and any(self._ffon[i] for i in servos if self._on[i])
        )
        if active:
            goal = math.fsum(active) / len(active)
            if not was_on:
                model.opt.disableactuator &= ~bit
                model.actuator_damping[actuator] = self._damping[actuator]
            if driven != (index in self._drive) or not was_on:
                self._drive.pop(index, None)
                data.ctrl[ctrl + VEL : ctrl + self._inputs[actuator]] = 0.0  # velocity and feed-forward inputs
                if driven:
                    self._rate[index].reset()
                    self._clock.pop(index, None)
                    self._drive[index] = _Ramp.hold(goal, float(data.time))  # not a stream
                    data.ctrl[ctrl + POS] = goal
                self._preload(actuator, dof, driven)
            if driven and new_goal:
                self._new_goal(index, goal)
            elif driven and goal != self._drive[index].goal:  # the servos aimed otherwise (torque of one of two)
                self._drive[index] = _Ramp.hold(goal, float(data.time))
            elif not driven:
                data.ctrl[ctrl + POS] = goal
        elif was_on:
            model.opt.disableactuator |= bit
            model.actuator_damping[actuator] = 0.0  # open windings: no back-EMF braking
            self._drive.pop(index, None)
            data.ctrl[ctrl + VEL : ctrl + self._inputs[actuator]] = 0.0

    def _new_goal(self, index: int, goal: float) -> None:
        """A goal for feed-forward joint ``index``: ramp to it from the present desired position over the time
        since the previous goal, with that rate (and its change) as the desired velocity (acceleration)."""
        now = float(self.data.time)
        velocity, acceleration, period = self._rate[index].update([goal], self._stream_time(index, now))
        start = float(self.data.ctrl[self._ctrl[self._adr[index].actuator] + POS])
        if 0 < period <= MAX_GOAL_PERIOD:
            self._drive[index] = _Ramp(start, goal, now, period, float(velocity[0]), float(acceleration[0]))
        else:  # the first goal of a stream, or one after a pause: a step, no feed-forward of motion
            self._drive[index] = _Ramp.hold(goal, now)

    def _stream_time(self, index: int, now: float) -> float:
        """The time a goal of joint ``index`` arriving at ``now`` stands for: goals come at a steady rate but
        arrive with the bus's jitter, so within a stream its clock advances by the mean period between arrivals
        (differences of raw arrival times would make the acceleration mostly noise)."""
        last = self._clock.get(index)
        if last is not None and 0 <= now - last.arrival < SAME_GOAL:
            return last.stream
        if last is None or not 0 < now - last.arrival <= MAX_GOAL_PERIOD:
            self._clock[index] = _StreamClock(now, now, 0.0, 0)
            return now
        raw = now - last.arrival
        if last.periods:  # an outlier (a late goal, or two close together) counts as at most twice / half the mean
            raw = min(max(raw, 0.5 * last.period), 2.0 * last.period)
        periods = last.periods + 1
        period = last.period + (raw - last.period) / min(periods, CLOCK_SAMPLES)  # running mean, then moving average
        self._clock[index] = _StreamClock(now, last.stream + period, period, periods)
        return last.stream + period

    def _drive_inputs(self, t: float) -> None:
        """Set the feed-forward joints' actuator inputs for the step around ``t`` (after mj_step1)."""
        model, data = self.model, self.data
        indices = sorted(self._drive)
        dofs = [self._adr[i].dof for i in indices]
        velocity, acceleration = np.zeros(len(indices)), np.zeros(len(indices))
        for k, index in enumerate(indices):
            ramp = self._drive[index]
            ctrl = self._ctrl[self._adr[index].actuator]
            v, a = ramp.velocity, ramp.acceleration
            if ramp.period > 0:
                s = min(1.0, (t - ramp.t0) / ramp.period)
                data.ctrl[ctrl + POS] = ramp.start + s * (ramp.goal - ramp.start)
                if s >= 1.0:  # at the goal, the reference stands: no rate past it (a late goal must not overshoot)
                    v = a = 0.0
                if t > ramp.t0 + ramp.period + STREAM_TIMEOUT:  # the stream stopped: hold there
                    self._drive[index] = _Ramp.hold(ramp.goal, ramp.t0)
            else:
                data.ctrl[ctrl + POS] = ramp.goal
            velocity[k], acceleration[k] = v, a
        torque = motion_torque(model, data, dofs, velocity, acceleration, [self._fdamp[i] for i in indices], self._mass)
        torque += data.qfrc_bias[dofs]  # gravity and the velocity-dependent bias of the present state
        for k, index in enumerate(indices):
            ctrl = self._ctrl[self._adr[index].actuator]
            data.ctrl[ctrl + VEL] = velocity[k]
            data.ctrl[ctrl + FF] = torque[k]

    def _preload(self, actuator: int, dof: int, driven: bool = False) -> None:
        """Bumpless torque on: the integral starts with the torque that holds the joint against gravity (zero
        when the feed-forward input carries that torque)."""
        model, data = self.model, self.data
        self._mj.mj_forward(model, data)
        ki, imax = model.actuator_gainprm[actuator, 0], model.actuator_dynprm[actuator, 0]
        adr = model.actuator_actadr[actuator]
        if adr >= 0 and ki > 0:
            data.act[adr] = 0.0 if driven else float(np.clip(data.qfrc_bias[dof] / ki, -imax, imax))
        if driven:
            self._drive_inputs(float(data.time))

    def _place_gripper(self, angle: float) -> None:
        g = self.arm.gripper
        assert g is not None  # only called for an arm with a gripper
        angle = float(np.clip(angle, g.lower, g.upper))
        horn = self._adr[self.arm.n]
        self.data.qpos[horn.qpos] = angle
        self.data.qvel[horn.dof] = 0.0
        for finger in self._fingers:
            self.data.qpos[finger] = finger_opening(self.arm, angle)
