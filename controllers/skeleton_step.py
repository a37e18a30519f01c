"""`protective-step` on the skeleton: a push from any direction that carries the capture
point out of the feet is caught by a step toward it, and a second step closes the stance.

The capture point of the linear inverted pendulum (COM + its horizontal velocity /
sqrt(g / COM height)) is where the body would come to rest over a foot. When it leaves
the feet sideways (by more than `side_choice` m from their centre, across the figure's
heading) the foot on that side steps, so the legs never cross; otherwise the foot farther
from it does. The swing ankle is aimed `overshoot` m beyond where the capture point will
be at touchdown (it runs away from the stance foot as exp(omega t)), at least `min_width`
to its own side of the stance foot and at most `max_step` from it, re-aimed while it
swings and placed by the legs' inverse kinematics (`legs.SkeletonLegs`); the stance hip
rights the trunk in pitch and levels the pelvis in roll, the stance ankle soft.

Once the foot is down, both legs are set by inverse kinematics from a pelvis goal: upright
at the standing lean, facing the heading, moved toward putting the COM over the front
foot, as high as the front leg reaches. The rear foot unloads; `transfer_time` later, or
as soon as it lifts, it steps up beside the front one, to where the capture point will be
across the heading (the skeleton's feet cannot roll, so the feet must bracket it), and
the body stands on both feet with the COM between them until balance takes over. A
closing step that had to land ahead of the front foot leaves the feet apart; once the
figure has slowed over them (or the other foot lifts) that one steps up beside it.

Pre-conditions: standing (a foot down, pelvis above `min_height`, within `max_tilt_deg` of
  vertical), the capture point outside the feet by at least `min_outside` and at most
  `max_start_outside`, within `max_reach` of the nearer ankle.
Post-conditions: caught: both feet on the ground within `together` m of each other, the
  COM inside their support by 1 cm and slower than `settled_speed`, the capture point
  within `caught_outside` of the feet (inside what balance's expected performance holds),
  the pelvis within `settled_tilt_deg` of vertical.
Expected performance: the pelvis within `max_tilt_deg` + 15 deg of vertical and above
  `min_height` - 0.2 m, nothing but the feet on the ground, each swing foot down within
  `swing_time` + 0.3 s, the capture point back within `max_outside` of the feet
  `settle_time` s after each touchdown (else a new bid takes another step), and caught
  within `time_limit` s.
Nominal state: standing at the equilibrium lean, toppling forward about the ankles with
  the COM at `nominal_speed` (the capture point beyond the toes, as after a medium push).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from controllers import poses
from controllers.legs import SkeletonLegs, quat_matrix
from controllers.lie_flat import roll
from controllers.margins import (both_feet_down, horizontal, sign_margin, soft_min,
                                 upright_margin)
from mjx_compose import fused
from mjx_compose.controller import Controller
from mjx_compose.model import SUPPORT_GEOMS
from mjx_compose.physics import Command, joint_angles
from mjx_compose.sensors import GRAVITY, capture_outside, capture_point

SWING, TRANSFER, CLOSING, CLOSED = 0, 1, 2, 3


@dataclass(frozen=True)
class SkeletonStepConfig:
    min_height: float = 0.85  # m, pelvis
    max_tilt_deg: float = 25.0
    min_outside: float = 0.02  # m: capture point outside the feet
    max_start_outside: float = 0.3
    max_reach: float = 0.9  # m: capture point from the nearer ankle
    side_choice: float = 0.03  # m across the heading: the foot on that side steps
    swing_time: float = 0.32  # s
    closing_time: float = 0.45  # s
    reach_share: float = 0.9  # share of the swing by which the foot is over its target
    clearance: float = 0.08  # m: swing ankle lift at mid-swing
    overshoot: float = -0.1  # m: land this far beyond the capture point (short of it)
    foot_middle: float = 0.08  # m: the foot's middle ahead of the ankle
    min_width: float = 0.14  # m: the swing foot lands at least this far to its side
    max_step: float = 0.6  # m: landing, from the stance ankle
    together: float = 0.35  # m: ankles this close stand together
    transfer_time: float = 0.25  # s planted before the closing step may start
    close_com: float = 0.05  # m: the COM this close to the front foot's middle and
    close_com_speed: float = 0.25  # m/s slower than this: the closing step starts
    width: float = 0.18  # m: the closing step's feet apart, at least,
    max_close_width: float = 0.4  # at most, and
    close_margin: float = 0.08  # m beyond the capture point across the heading
    min_close_ahead: float = -0.05  # m: the closing foot's ankle from the front one's,
    max_close_ahead: float = 0.35  # along the heading, its middle this far beyond the
    close_margin_ahead: float = 0.0  # capture point
    max_outside: float = 0.05  # m: capture point outside the feet `settle_time` after a
    settle_time: float = 0.2  # touchdown: the step did not catch the figure
    settled_speed: float = 0.3  # m/s
    # m: at 0.3 m/s the capture point runs 9 cm ahead of the COM, past what balance holds
    caught_outside: float = 0.02
    settled_tilt_deg: float = 12.0
    time_limit: float = 3.0
    lateral_gain: float = 1.0  # rad of pelvis roll per m of capture point beside the foot
    max_lean: float = 0.2  # rad
    press: float = 0.03  # m: planted ankles' targets below where they stand
    stance_ankle_kp: float = 100.0
    stance_hip_kp: float = 600.0
    trunk_pitch_deg: float = 3.0  # swing: the stance hip's trunk target, forward
    pelvis_com_gain: float = 1.0  # planted: m of pelvis goal per m of COM error,
    pelvis_velocity_gain: float = 0.25  # per m/s of COM velocity,
    max_pelvis_shift: float = 0.15  # at most (m)
    knee_bend: float = 0.03  # m: the pelvis goal below its standing height, at most
    reach_margin: float = 0.97  # share of the leg's length a planted leg stretches to
    nominal_speed: float = 0.6  # m/s


def default_config() -> SkeletonStepConfig:
    return SkeletonStepConfig()


class SkeletonStepMemory(NamedTuple):
    phase: jax.Array  # SWING, TRANSFER, CLOSING or CLOSED
    front_right: jax.Array  # bool: the right foot took the first step (the front one)
    start: jax.Array  # (2,) swing ankle at the swing's start, world
    left: jax.Array  # (2,) the figure's left at activation, world
    swing_time: jax.Array
    phase_time: jax.Array
    feet: jax.Array  # (2, 2) left and right ankle at the last touchdown, world
    elapsed: jax.Array


def _left_axis(sensors) -> jax.Array:
    lateral = jnp.cross(sensors.up, sensors.facing)[:2]
    return lateral / jnp.maximum(jnp.linalg.norm(lateral), 1e-6)


def _forward(left_axis) -> jax.Array:
    return jnp.stack([left_axis[1], -left_axis[0]])


def _pitch(sensors) -> jax.Array:
    return jnp.arctan2(-sensors.facing[2], jnp.linalg.norm(sensors.facing[:2]))


def _upright_quat(forward, lean: float) -> jax.Array:
    """(w, x, y, z): facing `forward` (2,), pitched forward by `lean` rad, no roll."""
    yaw = jnp.arctan2(forward[1], forward[0])
    cy, sy = jnp.cos(yaw / 2), jnp.sin(yaw / 2)
    cp, sp = np.cos(lean / 2), np.sin(lean / 2)
    return jnp.stack([cy * cp, -sy * sp, cy * sp, sy * cp])


def toppling_state(model, speed: float) -> tuple[np.ndarray, np.ndarray]:
    """Standing, the figure above the ankles rotating forward about them so its COM moves
    at `speed` m/s, the feet still: how a push from behind leaves a figure whose feet have
    not yet moved."""
    mj = model.mj_model
    qpos, qvel = poses.standing_state(model)
    data = mujoco.MjData(mj)
    data.qpos[:] = qpos
    mujoco.mj_forward(mj, data)
    feet = [mj.body(name).id for name in ("foot_l", "foot_r")]
    pivot = np.mean([data.xpos[b] for b in feet], axis=0)
    omega = np.array([0.0, 1.0, 0.0]) * speed / (data.subtree_com[0][2] - pivot[2])
    root = mj.body("pelvis").id
    qvel = qvel.copy()
    qvel[:3] = np.cross(omega, data.xpos[root] - pivot)
    qvel[3:6] = data.xmat[root].reshape(3, 3).T @ omega
    for body in feet:  # the legs' joints turn so that each foot stays where it is
        jacp, jacr = np.zeros((3, mj.nv)), np.zeros((3, mj.nv))
        mujoco.mj_jacBody(mj, data, jacp, jacr, body)
        jac = np.vstack([jacp, jacr])
        leg = [i for i in range(6, mj.nv) if np.any(jac[:, i])]
        qvel[leg] = -np.linalg.lstsq(jac[:, leg], jac[:, :6] @ qvel[:6], rcond=None)[0]
    return qpos, qvel


class SkeletonStep(Controller):
    name = "protective-step"
    priority = 4.5
    sampled_contacts = SUPPORT_GEOMS

    @staticmethod
    def default_config():
        return default_config()

    def __init__(self, model, config=None):
        super().__init__(model, config)
        c = self.config
        self.legs = legs = SkeletonLegs(model)
        self._pose = jnp.asarray(poses.standing_pose(model), jnp.float32)
        self._stand_kp = jnp.asarray(model.per_joint(poses.STAND_KP))
        self._kd = jnp.asarray(model.per_joint(poses.STAND_KD))
        self._swing_kp = {}
        for swing, stance in (("r", "l"), ("l", "r")):
            kp = model.per_joint(poses.STAND_KP)
            kp[[legs.hip_x[stance], legs.hip_y[stance]]] = c.stance_hip_kp
            kp[legs.ankle[stance]] = c.stance_ankle_kp
            self._swing_kp[swing] = jnp.asarray(kp)
        self._stand_height = float(poses.standing_state(model)[0][2])

    def init_memory(self, joint_angles=None):
        zero, two = jnp.zeros((), jnp.float32), jnp.zeros(2, jnp.float32)
        return SkeletonStepMemory(jnp.zeros((), jnp.int32), jnp.zeros((), bool), two, two,
                                  zero, zero, jnp.zeros((2, 2), jnp.float32), zero)

    def _feet_apart(self, sensors) -> jax.Array:
        left, right = self.legs.sensed_ankles(sensors)
        return jnp.linalg.norm(left - right)

    def pre(self, sensors, state):
        c, contacts = self.config, sensors.contacts
        left, right = self.legs.sensed_ankles(sensors)
        cp = capture_point(sensors)
        nearest = jnp.minimum(jnp.linalg.norm(cp - left), jnp.linalg.norm(cp - right))
        outside = capture_outside(self.model, sensors)
        return soft_min(sign_margin(contacts.foot_l | contacts.foot_r),
                        (sensors.pelvis_pos[2] - c.min_height) / 0.1,
                        upright_margin(sensors, c.max_tilt_deg),
                        (outside - c.min_outside) / 0.05,
                        (c.max_start_outside - outside) / 0.05,
                        (c.max_reach - nearest) / 0.1)

    def post(self, sensors, state, memory=None):
        c = self.config
        return (both_feet_down(sensors) & (self._feet_apart(sensors) < c.together)
                & (sensors.com_margin > 0.01)
                & (capture_outside(self.model, sensors) < c.caught_outside)
                & (upright_margin(sensors, c.settled_tilt_deg) > 0)
                & (horizontal(sensors.com_vel) < c.settled_speed))

    def expected(self, sensors, state, memory):
        c, contacts = self.config, sensors.contacts
        others = (contacts.hand_l | contacts.hand_r | contacts.knee_l | contacts.knee_r
                  | contacts.head | contacts.pelvis | contacts.torso | contacts.thigh_l
                  | contacts.thigh_r)
        swinging = (memory.phase == SWING) | (memory.phase == CLOSING)
        still_falling = (~swinging & (memory.phase_time > c.settle_time)
                         & (capture_outside(self.model, sensors) > c.max_outside))
        return ((upright_margin(sensors, c.max_tilt_deg + 15.0) > 0)
                & (sensors.pelvis_pos[2] > c.min_height - 0.2) & ~others
                & ~(swinging & (memory.swing_time > c.swing_time + 0.3))
                & ~still_falling & (memory.elapsed < c.time_limit))

    def _first_swing(self, sensors, left_axis):
        """True: the right foot steps first."""
        left, right = self.legs.sensed_ankles(sensors)
        cp = capture_point(sensors)
        across = jnp.dot(cp - 0.5 * (left + right), left_axis)
        farther_right = jnp.linalg.norm(cp - right) >= jnp.linalg.norm(cp - left)
        return jnp.where(jnp.abs(across) > self.config.side_choice, across < 0, farther_right)

    def _aim(self, sensors, memory, swing_right, stance):
        """Where the swing ankle lands (2,), world, from where the capture point will be
        at touchdown: the first step's foot middle short of it, the closing step's foot
        beside the front one with the feet bracketing it across the heading."""
        c, left_axis = self.config, memory.left
        forward = _forward(left_axis)
        side = jnp.where(swing_right, -1.0, 1.0)
        omega = jnp.sqrt(-GRAVITY[2] / jnp.maximum(sensors.com_pos[2], 0.3))
        to_go = jnp.maximum(c.swing_time - memory.swing_time, 0.0)
        away = (capture_point(sensors) - stance) * jnp.exp(omega * to_go)
        step = away * (1.0 + c.overshoot / jnp.maximum(jnp.linalg.norm(away), 1e-6))
        step = step - c.foot_middle * forward
        across = side * jnp.maximum(side * jnp.dot(step, left_axis), c.min_width)
        first = jnp.stack([jnp.dot(step, forward), across])
        first = first * jnp.minimum(1.0, c.max_step / jnp.maximum(jnp.linalg.norm(first), 1e-6))
        closing = jnp.stack([
            jnp.clip(jnp.dot(away, forward) - c.foot_middle + c.close_margin_ahead,
                     c.min_close_ahead, c.max_close_ahead),
            side * jnp.clip(side * jnp.dot(away, left_axis) + c.close_margin, c.width,
                            c.max_close_width)])
        rel = jnp.where(memory.phase == CLOSING, closing, first)
        return stance + rel[0] * forward + rel[1] * left_axis

    def act(self, sensors, state, memory, t):
        c, legs, dt = self.config, self.legs, self.model.dt
        first = memory.elapsed == 0.0
        left_axis = jnp.where(first, _left_axis(sensors), memory.left)
        front_right = jnp.where(first, self._first_swing(sensors, left_axis), memory.front_right)
        left_ankle, right_ankle = legs.sensed_ankles(sensors)
        start = jnp.where(first, jnp.where(front_right, right_ankle, left_ankle), memory.start)
        memory = memory._replace(left=left_axis, front_right=front_right, start=start)

        swing_right = front_right ^ (memory.phase >= CLOSING)
        stance = jnp.where(swing_right, left_ankle, right_ankle)
        swing_target, s = self._swing_targets(sensors, state, memory, swing_right, stance)
        swinging = (memory.phase == SWING) | (memory.phase == CLOSING)
        touched = jnp.where(swing_right, sensors.contacts.foot_r, sensors.contacts.foot_l)
        landed_now = swinging & touched & (s >= 1.0)
        feet = jnp.where(landed_now, jnp.stack([left_ankle, right_ankle]), memory.feet)
        front_mid = jnp.where(front_right, feet[1], feet[0]) + c.foot_middle * _forward(left_axis)

        between = self._planted(sensors, state, memory, feet, 0.5 * (feet[0] + feet[1]))
        over_front = jnp.where(front_right, self._planted(sensors, state, memory, feet,
                                                          front_mid, height_from="r"),
                               self._planted(sensors, state, memory, feet, front_mid,
                                             height_from="l"))
        closing = jnp.where(
            swing_right,
            self._planted(sensors, state, memory, feet, front_mid, "l", swing_target),
            self._planted(sensors, state, memory, feet, front_mid, "r", swing_target))
        planted = jnp.where(memory.phase == CLOSED, between, over_front)
        target = jnp.where(landed_now, planted, jnp.where(
            memory.phase == SWING, swing_target,
            jnp.where(memory.phase == CLOSING, closing, planted)))
        swing_kp = jnp.where(swing_right, self._swing_kp["r"], self._swing_kp["l"])
        kp = jnp.where((memory.phase == SWING) & ~landed_now, swing_kp, self._stand_kp)

        rear_down = jnp.where(front_right, sensors.contacts.foot_l, sensors.contacts.foot_r)
        settled_over_front = (jnp.linalg.norm(sensors.com_pos[:2] - front_mid) < c.close_com) \
            & (horizontal(sensors.com_vel) < c.close_com_speed)
        close_now = (memory.phase == TRANSFER) & (memory.phase_time >= c.transfer_time) & (
            settled_over_front | ~rear_down)
        together = self._feet_apart(sensors) < c.together
        # A closing step that landed ahead of the front foot leaves the feet apart: once
        # the figure has slowed over them, or the other foot lifts, that one steps up.
        slowed = horizontal(sensors.com_vel) < c.close_com_speed
        gather_now = (memory.phase == CLOSED) & (memory.phase_time >= c.transfer_time) \
            & ~together & (slowed | ~jnp.where(front_right, sensors.contacts.foot_r,
                                               sensors.contacts.foot_l))
        front_right = front_right ^ gather_now
        close_now = close_now | gather_now
        phase = jnp.where(landed_now, jnp.where((memory.phase == SWING) & ~together,
                                                TRANSFER, CLOSED), memory.phase)
        phase = jnp.where(close_now, CLOSING, phase)
        memory = SkeletonStepMemory(
            phase.astype(jnp.int32), front_right,
            jnp.where(close_now, jnp.where(front_right, left_ankle, right_ankle), start),
            left_axis, jnp.where(close_now | landed_now, 0.0,
                                 jnp.where(swinging, memory.swing_time + dt, 0.0)),
            jnp.where(phase != memory.phase, 0.0, memory.phase_time + dt), feet,
            memory.elapsed + dt)
        return Command(target, kp, self._kd, jnp.zeros_like(target)), memory

    def _swing_targets(self, sensors, state, memory, swing_right, stance):
        """Joint targets while a foot swings toward `_aim`, and the swing's progress (0-1)."""
        c, legs = self.config, self.legs
        aim = self._aim(sensors, memory, swing_right, stance)
        duration = jnp.where(memory.phase == CLOSING, c.closing_time, c.swing_time)
        s = jnp.clip(memory.swing_time / duration, 0.0, 1.0)
        sx = jnp.clip(s / c.reach_share, 0.0, 1.0)
        xy = memory.start + sx * sx * (3.0 - 2.0 * sx) * (aim - memory.start)
        z = legs.sole - 0.02 + (c.clearance + 0.02) * jnp.sin(np.pi * s)
        point = jnp.concatenate([xy, z[None]])
        angles = joint_angles(self.model, state.qpos)
        pitch, rho = _pitch(sensors), jnp.arcsin(jnp.clip(roll(sensors), -1.0, 1.0))
        # Leaning the body away from where the capture point leaves the stance foot
        # sideways keeps it over the foot while the other swings.
        drift = jnp.dot(capture_point(sensors) - stance, memory.left)
        rho = rho - jnp.clip(c.lateral_gain * drift, -c.max_lean, c.max_lean)
        trunk = np.deg2rad(c.trunk_pitch_deg)
        target = jnp.where(
            swing_right, self._swing(state, angles, pitch, rho, trunk, point, "r", "l"),
            self._swing(state, angles, pitch, rho, trunk, point, "l", "r"))
        return target, s

    def _swing(self, state, angles, pitch, rho, trunk, point, swing_side, stance_side):
        """The swing ankle at `point`; the stance hip rights the trunk in pitch and levels
        the pelvis in roll, the stance foot level."""
        legs = self.legs
        target = fused.set_at(self._pose, legs.joints[swing_side],
                              legs.reach(state.qpos, pitch, swing_side, point))
        hip_x, hip_y = legs.hip_x[stance_side], legs.hip_y[stance_side]
        knee = legs.knee[stance_side]
        level = -(pitch + angles[hip_x] + angles[knee])
        sign = 1.0 if stance_side == "r" else -1.0  # hip_y's axis: +x on the right
        stance = jnp.stack([angles[hip_x] + pitch - trunk, angles[hip_y] + sign * rho,
                            self._pose[knee], level])
        return fused.set_at(target, legs.joints[stance_side], stance)

    def _pelvis_goal(self, sensors, state, memory, feet, com_target, height_from):
        """qpos's first 7 for a pelvis that moves the COM toward `com_target` (2,), upright
        at the standing lean, facing the heading, at its standing height less `knee_bend`
        or lower, where the `height_from` legs reach their feet."""
        c, legs = self.config, self.legs
        shift = (c.pelvis_com_gain * (com_target - sensors.com_pos[:2])
                 - c.pelvis_velocity_gain * sensors.com_vel[:2])
        shift = shift * jnp.minimum(1.0, c.max_pelvis_shift
                                    / jnp.maximum(jnp.linalg.norm(shift), 1e-6))
        xy = state.qpos[:2] + shift
        quat = _upright_quat(_forward(memory.left), poses.EQUILIBRIUM_LEAN)
        rotation = quat_matrix(quat)
        longest = c.reach_margin * (legs.thigh + legs.shank)
        z = jnp.float32(self._stand_height - c.knee_bend)
        for i, side in enumerate("lr"):
            if side in height_from:
                hip = rotation @ legs.hip_offset[side]
                apart = jnp.linalg.norm(xy + hip[:2] - feet[i])
                z = jnp.minimum(z, legs.sole + jnp.sqrt(jnp.maximum(longest ** 2 - apart ** 2,
                                                                    0.0)) - hip[2])
        return jnp.concatenate([xy, z[None], quat])

    def _planted(self, sensors, state, memory, feet, com_target, only="lr", swing_target=None,
                 height_from=None):
        """Joint targets that keep the planted ankles (the `only` sides) where they landed
        (`feet`) under the pelvis goal (`_pelvis_goal`, its height from the `height_from`
        legs, default the planted ones); the other leg keeps `swing_target`."""
        c, legs = self.config, self.legs
        goal = self._pelvis_goal(sensors, state, memory, feet, com_target, height_from or only)
        goal = jnp.concatenate([goal, state.qpos[7:]])
        target = self._pose if swing_target is None else swing_target
        for i, side in enumerate("lr"):
            if side in only:
                point = jnp.concatenate([feet[i], jnp.full((1,), legs.sole - c.press,
                                                           jnp.float32)])
                target = fused.set_at(target, legs.joints[side],
                                      legs.reach(goal, poses.EQUILIBRIUM_LEAN, side, point))
        return target

    def nominal_state(self, model=None):
        return toppling_state(model or self.model, self.config.nominal_speed)
