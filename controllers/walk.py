"""`walk`: a stable gait on flat ground, started and stopped on command (voluntary).

A SIMBICON-style pose machine (Yin, Loken and van de Panne, 2007): each step has a
swing part (`step_seconds`: the swing knee lifts, the thigh swings forward) and a
landing part that lasts until the swing foot touches down, when the legs swap roles. The
trunk is held at `lean` from vertical in the world frame by the stance hip (its torque
is the trunk's PD torque less the swing hip's, the swing hip's reaction on the pelvis),
and the swing thigh's world angle is placed by the balance feedback
`hip + distance_gain * d + velocity_gain * v` (d, v: the COM's offset ahead of the
stance ankle and its forward speed), which is what keeps the gait stable: a figure
ahead of its feet, or fast, steps farther.

A stop (the `stop` command; `stop(memory)`) slows the gait over a few steps (a longer
swing, more velocity feedback, the trunk upright), then closing steps put the swing
foot under the point where the COM comes to rest until one lands beside the other foot; the ankles then keep the COM over the feet (as balance
does) until the figure is at rest, when balance takes over.

Pre-conditions: standing: both feet down, the pelvis above `min_height`, within
  `max_tilt_deg` of vertical, the COM inside the support and slower than `max_speed`.
Post-conditions: stopped: the closing step is down, both feet on the ground, the COM
  inside their support by `stopped_margin` and slower than `stopped_speed`.
Expected performance: the pelvis above `walking_min_height` and within
  `walking_max_tilt_deg` of vertical, nothing but the feet on the ground, every swing
  foot down within `max_swing_seconds` of lifting off, and at rest within
  `stopped_seconds` of the closing step.
Nominal state: standing at the equilibrium lean, at rest (as balance holds it).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from controllers import poses
from controllers.legs import PlanarLegs
from controllers.margins import (ankle_com_offset, both_feet_down, horizontal, sign_margin,
                                 soft_min, upright_margin)
from mjx_compose import fused
from mjx_compose.controller import Controller
from mjx_compose.model import SUPPORT_GEOMS
from mjx_compose.physics import Command, joint_angles, joint_velocities
from mjx_compose.sensors import GRAVITY


@dataclass(frozen=True)
class WalkConfig:
    step_seconds: float = 0.3  # the swing part of each step
    landing_delay: float = 0.02  # s into the landing part before a touch-down counts
    # Swing thigh world angle (rad, forward positive) in the swing and landing parts.
    swing_hip: float = 0.4
    landing_hip: float = -0.1
    swing_knee: float = 1.1  # rad of flexion
    landing_knee: float = 0.05
    stance_knee: float = 0.05
    swing_foot: float = -0.2  # world foot angle (negative: toes up)
    distance_gain: float = 0.5  # rad of swing thigh per m of COM ahead of the stance ankle
    velocity_gain: float = 0.2  # rad per m/s of COM speed
    lean: float = 0.06  # rad: trunk (pelvis) forward of vertical while walking
    trunk_kp: float = 1000.0  # N m / rad, applied through the stance hip
    trunk_kd: float = 100.0
    swing_hip_kp: float = 600.0
    swing_hip_kd: float = 50.0
    # Stopping: a slower gait (a longer swing, more velocity feedback, an upright trunk)
    # for at least `min_slowing_steps` steps, until the COM is slower than `close_speed`
    # at a touch-down (at most `max_slowing_steps`); then the closing step, whose knee
    # flexes by `stop_lift` (and the hip by half of it) while it swings, as the stance
    # ankle keeps the COM over the foot with the `stop_ankle` gains.
    slowing_swing_hip: float = 0.6
    slowing_velocity_gain: float = 0.6
    slowing_lean: float = 0.0
    min_slowing_steps: int = 2
    max_slowing_steps: int = 6
    close_speed: float = 0.3  # m/s
    stop_lift: float = 0.4  # rad
    close_reach: float = 0.3  # m: the closing step lands at most this far from the stance foot
    # Closing steps go on until one lands with the ankles this close (a step that caught
    # the COM far from the stance foot is followed by one that brings the feet together).
    together: float = 0.08  # m
    stop_ankle_gain: float = 1.0  # rad per m
    stop_ankle_velocity_gain: float = 0.6  # rad per m/s
    stopped_margin: float = 0.01  # m: the COM inside the support, once stopped
    stopped_speed: float = 0.25  # m/s: balance takes it from there
    stopped_seconds: float = 1.5  # s the figure may take to come to rest once stopped
    # Pre-conditions
    min_height: float = 0.85  # m, pelvis
    max_tilt_deg: float = 20.0
    max_speed: float = 0.6  # m/s
    # Expected performance
    walking_min_height: float = 0.75
    walking_max_tilt_deg: float = 35.0
    max_swing_seconds: float = 1.2


def default_config() -> WalkConfig:
    return WalkConfig()


WALKING, SLOWING, CLOSE, STOPPED = 0, 1, 2, 3  # `WalkMemory.mode`


class WalkMemory(NamedTuple):
    swing_right: jax.Array  # bool: the right leg swings
    phase_time: jax.Array  # s since the swing foot lifted off
    mode: jax.Array  # int32: WALKING, SLOWING, CLOSE or STOPPED
    mode_steps: jax.Array  # int32: touch-downs in this mode
    stop: jax.Array  # bool: a stop was asked for
    steps: jax.Array  # int32: touch-downs since activation
    elapsed: jax.Array


class Walk(Controller):
    name = "walk"
    priority = 6.0
    voluntary = True
    # Alone (sampled, labelled), a walk is a few steps and a stop: success is standing
    # still again, balanced, without a fall.
    stop_after = 1.5  # s
    time_limit = 8.0  # s
    # A sample ends (standing, or failing its expected performance: any other part
    # touching) while the figure is still on its feet.
    sampled_contacts = SUPPORT_GEOMS

    @staticmethod
    def default_config():
        return default_config()

    def __init__(self, model, config=None):
        super().__init__(model, config)
        self.legs = legs = PlanarLegs(model)
        self._stand = jnp.asarray(poses.standing_pose(model), jnp.float32)
        self._kp = jnp.asarray(model.per_joint(poses.STAND_KP))
        self._kd = jnp.asarray(model.per_joint(poses.STAND_KD))
        self._ankles = np.array([legs.ankle["l"], legs.ankle["r"]])
        self._leg = {s: (legs.hip[s], legs.knee[s], legs.ankle[s]) for s in "lr"}

    def init_memory(self, joint_angles=None):
        zero = jnp.zeros((), jnp.float32)
        count = jnp.zeros((), jnp.int32)
        return WalkMemory(jnp.zeros((), bool), zero, count, count, jnp.zeros((), bool), count,
                          zero)

    def stop(self, memory: WalkMemory) -> WalkMemory:
        """Asks the walk to come to a stop (the `stop` command)."""
        return memory._replace(stop=jnp.asarray(True))

    def pre(self, sensors, state):
        c = self.config
        return soft_min(sign_margin(both_feet_down(sensors)),
                        (sensors.pelvis_pos[2] - c.min_height) / 0.1,
                        upright_margin(sensors, c.max_tilt_deg),
                        sensors.com_margin / 0.03,
                        (c.max_speed - horizontal(sensors.com_vel)) / c.max_speed)

    def post(self, sensors, state, memory=None):
        if memory is None:  # standing is where a walk starts as well as where it ends
            return jnp.asarray(False)
        return ((memory.mode == STOPPED) & both_feet_down(sensors)
                & (sensors.com_margin > self.config.stopped_margin)
                & (horizontal(sensors.com_vel) < self.config.stopped_speed))

    def expected(self, sensors, state, memory):
        c, contacts = self.config, sensors.contacts
        others = (contacts.hand_l | contacts.hand_r | contacts.knee_l | contacts.knee_r
                  | contacts.head | contacts.pelvis | contacts.torso | contacts.thigh_l
                  | contacts.thigh_r)
        return ((sensors.pelvis_pos[2] > c.walking_min_height)
                & (upright_margin(sensors, c.walking_max_tilt_deg) > 0) & ~others
                & (memory.phase_time < jnp.where(memory.mode == STOPPED, c.stopped_seconds,
                                                  c.max_swing_seconds)))

    def act(self, sensors, state, memory, t):
        memory = self._touch_down(sensors, state, memory)
        angles = joint_angles(self.model, state.qpos)
        walking = self._walking_command(sensors, state, memory, angles)
        stopped = self._stopped_command(sensors, state)
        command = jax.tree.map(lambda a, b: jnp.where(memory.mode == STOPPED, a, b),
                               stopped, walking)
        return command, memory._replace(phase_time=memory.phase_time + self.model.dt,
                                        elapsed=memory.elapsed + self.model.dt)

    def _touch_down(self, sensors, state, memory: WalkMemory) -> WalkMemory:
        """Swaps the legs when the swing foot lands in the landing part, and moves a
        stopping walk on (slowing, closing step, stopped)."""
        c = self.config
        foot = jnp.where(memory.swing_right, sensors.contacts.foot_r, sensors.contacts.foot_l)
        landed = (foot & (memory.phase_time > c.step_seconds + c.landing_delay)
                  & (memory.mode != STOPPED))
        slowed = (((memory.mode_steps + 1 >= c.min_slowing_steps)
                   & (sensors.com_vel[0] < c.close_speed))
                  | (memory.mode_steps + 1 >= c.max_slowing_steps))
        angles = joint_angles(self.model, state.qpos)
        left, right = self.legs.ankles_x(state.qpos, angles)
        together = jnp.abs(left - right) < c.together
        advance = jnp.select([memory.mode == WALKING, memory.mode == SLOWING],
                             [memory.stop, slowed], together)
        advance = landed & advance
        counted = landed.astype(jnp.int32)
        return memory._replace(
            swing_right=jnp.where(landed, ~memory.swing_right, memory.swing_right),
            phase_time=jnp.where(landed, 0.0, memory.phase_time),
            mode=memory.mode + advance.astype(jnp.int32),
            mode_steps=jnp.where(advance, 0, memory.mode_steps + counted),
            steps=memory.steps + counted)

    def _walking_command(self, sensors, state, memory, angles) -> Command:
        c, legs = self.config, self.legs
        pitch, pitch_rate = state.qpos[2], state.qvel[2]
        right = memory.swing_right
        swinging = memory.phase_time < c.step_seconds
        left_ankle, right_ankle = legs.ankles_x(state.qpos, angles)
        stance_x = jnp.where(right, left_ankle, right_ankle)
        ahead = sensors.com_pos[0] - stance_x
        speed = sensors.com_vel[0]
        slowing = memory.mode == SLOWING
        swing_hip = jnp.where(slowing, c.slowing_swing_hip, c.swing_hip)
        velocity_gain = jnp.where(slowing, c.slowing_velocity_gain, c.velocity_gain)
        thigh = -(jnp.where(swinging, swing_hip, c.landing_hip)
                  + c.distance_gain * ahead + velocity_gain * speed)
        hip = thigh - pitch
        knee = jnp.where(swinging, c.swing_knee, c.landing_knee)
        # The closing step puts the swing foot's middle under the capture point of the
        # linear inverted pendulum, where the COM comes to rest (leg inverse kinematics,
        # the knee lifted while it swings), at most `close_reach` from the stance foot.
        omega = jnp.sqrt(-GRAVITY[2] / jnp.maximum(sensors.com_pos[2], 0.3))
        foot_middle = 0.5 * (legs.heel_x + legs.toe_x)
        goal = jnp.clip(sensors.com_pos[0] + speed / omega - foot_middle,
                        stance_x - c.close_reach, stance_x + c.close_reach)
        hip_x, hip_z = legs.hip_position(state.qpos)
        reach_hip, reach_knee, _ = legs.reach(pitch, goal - hip_x, legs.sole - hip_z)
        lift = jnp.where(swinging, c.stop_lift, 0.0)
        closing = memory.mode == CLOSE
        hip = jnp.where(closing, reach_hip - 0.5 * lift, hip)
        knee = jnp.where(closing, reach_knee + lift, knee)
        foot = jnp.where(closing | ~swinging, 0.0, c.swing_foot)
        ankle = foot - (pitch + hip + knee)

        stance_hip_angle = jnp.where(right, angles[legs.hip["l"]], angles[legs.hip["r"]])
        stance_knee_angle = jnp.where(right, angles[legs.knee["l"]], angles[legs.knee["r"]])
        level = -(pitch + stance_hip_angle + stance_knee_angle)
        stance_ankle = jnp.where(closing, level + jnp.clip(
            c.stop_ankle_gain * (sensors.com_pos[0] - stance_x - 0.08)
            + c.stop_ankle_velocity_gain * speed, -0.3, 0.3), 0.0)

        target, kp, kd = self._stand, self._kp, self._kd
        for side, swing_leg in (("r", right), ("l", ~right)):
            h, k, a = self._leg[side]
            target = fused.set_at(target, np.array([h, k, a]), jnp.where(
                swing_leg, jnp.stack([hip, knee, ankle]),
                jnp.stack([angles[h], c.stance_knee, stance_ankle])))
            kp = fused.set_at(kp, np.array([h]), jnp.where(swing_leg, c.swing_hip_kp,
                                                           0.0)[None])
            kd = fused.set_at(kd, np.array([h]), jnp.where(swing_leg, c.swing_hip_kd,
                                                           0.0)[None])
        velocities = joint_velocities(self.model, state.qvel)
        swing_hip_index = jnp.where(right, legs.hip["r"], legs.hip["l"])
        swing_torque = (c.swing_hip_kp * (hip - angles[swing_hip_index])
                        - c.swing_hip_kd * velocities[swing_hip_index])
        lean = jnp.where(slowing | closing, c.slowing_lean, c.lean)
        trunk = c.trunk_kp * (lean - pitch) - c.trunk_kd * pitch_rate
        stance_torque = -trunk - swing_torque
        feedforward = jnp.zeros_like(target)
        for side, stance_leg in (("l", right), ("r", ~right)):
            feedforward = fused.set_at(feedforward, np.array([legs.hip[side]]),
                                       jnp.where(stance_leg, stance_torque, 0.0)[None])
        return Command(target, kp, kd, feedforward)

    def _stopped_command(self, sensors, state) -> Command:
        """Both feet down: the ankles keep the COM over the feet (as balance does) and
        the hips share the trunk's torque, so the pelvis settles at `lean` whatever the
        split of the feet."""
        c, legs = self.config, self.legs
        offset = ankle_com_offset(sensors, c.stop_ankle_gain, c.stop_ankle_velocity_gain,
                                  0.03)
        target = fused.add_at(self._stand, self._ankles, offset)
        hips = np.array([legs.hip["l"], legs.hip["r"]])
        trunk = c.trunk_kp * (poses.EQUILIBRIUM_LEAN - state.qpos[2]) - c.trunk_kd * state.qvel[2]
        kp = fused.set_at(self._kp, hips, jnp.zeros(2, jnp.float32))
        kd = fused.set_at(self._kd, hips, jnp.zeros(2, jnp.float32))
        feedforward = fused.set_at(jnp.zeros_like(target), hips,
                                   jnp.full(2, -0.5, jnp.float32) * trunk)
        return Command(target, kp, kd, feedforward)

    def nominal_state(self, model=None):
        return poses.standing_state(model or self.model)
