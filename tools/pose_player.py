"""Plays a pose controller's timed phases in MuJoCo C, outside JAX, for the tuning tools:
the controller's PD servos toward targets that blend linearly from where the joints were
when a phase began (as `controllers.fsm.PoseFSM` does), plus the joint-limit springs of
`mjx_compose.physics`. One compiled supervisor per worker can then score every candidate.
"""

from __future__ import annotations

from typing import Callable, Sequence

import numpy as np


def play_phases(model, data, phases: Sequence[tuple], kp, kd, seconds: float,
                on_step: Callable[[int, object], bool] | None = None,
                advance_when: Callable[[int, object], bool] | None = None) -> bool:
    """Steps `data` through `phases`, (pose, duration s, blend s[, gain]) each, for at most
    `seconds`; `on_step(step, data) -> True` ends early. A phase's `gain` scales kp (kd by
    its square root), as a controller's per-phase gains do; `advance_when(phase, data) ->
    True` ends a phase before its duration, as `PoseFSM`'s feedback tests do. Returns
    whether it ended early."""
    import mujoco

    mj = model.mj_model
    lo, hi = model.joint_range[:, 0], model.joint_range[:, 1]
    k, phase_time, begin = 0, 0.0, data.qpos[model.actuated_qpos].copy()
    for step in range(int(seconds / model.dt)):
        pose, duration, blend, *gain = phases[k]
        gain = gain[0] if gain else 1.0
        target = begin + min(phase_time / blend, 1.0) * (pose - begin)
        q, qd = data.qpos[model.actuated_qpos], data.qvel[model.actuated_dofs]
        data.ctrl[:] = np.clip(gain * kp * (target - q) - np.sqrt(gain) * kd * qd,
                               -model.torque_limit, model.torque_limit)
        below = np.clip(lo - q, 0, np.deg2rad(4.5))
        above = np.clip(q - hi, 0, np.deg2rad(4.5))
        spring = lambda v: 10.0 * np.expm1(np.rad2deg(v))  # noqa: E731 (physics.py's)
        data.qfrc_applied[:] = 0
        data.qfrc_applied[model.actuated_dofs] = (spring(below) - spring(above)
                                                  - np.where((q < lo) | (q > hi), 2.0 * qd, 0))
        mujoco.mj_step(mj, data)
        phase_time += model.dt
        early = advance_when is not None and advance_when(k, data)
        if (phase_time >= duration or early) and k < len(phases) - 1:
            k, phase_time, begin = k + 1, 0.0, data.qpos[model.actuated_qpos].copy()
        if on_step is not None and on_step(step, data):
            return True
    return False
