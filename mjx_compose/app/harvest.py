"""Hand-over harvesting: the states in which a supervisor hands the figure to each
controller, captured from push-recovery runs, as start sets for the sampler.

At every moment a controller takes over, the state the bid saw is captured, and so are
the states `offsets` seconds before and after it (near misses: where the bid could have
handed over instead). Run `seed` draws its push from band `BANDS[seed % 3]`, so any run of
consecutive seeds cycles through the bands.
"""

from __future__ import annotations

import collections
from typing import NamedTuple, Sequence

import numpy as np

from mjx_compose.app.scenarios import PUSH_DURATION, PUSH_START
from mjx_compose.errors import UserError
from mjx_compose.model import load_model
from mjx_compose.starts import StartSet
from mjx_compose.supervisor import Supervisor, SupervisorConfig

BANDS = ("small", "medium", "large")
# The states the evaluation labels: the hand-over and 50/100/200 ms either side.
EVALUATION_OFFSETS = (-0.2, -0.1, -0.05, 0.0, 0.05, 0.1, 0.2)
# For training starts: every 10 ms within 200 ms of a hand-over.
TRAINING_OFFSETS = tuple(np.round(np.arange(-0.2, 0.2001, 0.01), 3))
RUN_SECONDS = 10.0  # a run ends when balanced (`HOLD_SECONDS`) or after this long
HOLD_SECONDS = 0.5


class Harvest(NamedTuple):
    starts: dict  # controller -> StartSet
    offsets: dict  # controller -> (k,) seconds from its hand-over of each state
    seeds: dict  # controller -> (k,) the run each state came from
    handovers: dict  # controller -> hand-overs seen
    runs: int
    balanced: int  # runs that ended upright and balanced


def harvest(model_name: str, seeds: Sequence[int], preconditions: dict | None = None,
            outside_data: str = "manual", offsets: Sequence[float] = EVALUATION_OFFSETS,
            progress: bool = False, label: str = "harvesting") -> Harvest:
    """Runs push recovery under a supervisor (manual pre-conditions, or `preconditions`
    answering as `outside_data` says) for each seed and collects the hand-over states."""
    from controllers import make_controller
    from controllers.registry import controller_names
    from mjx_compose.app.scenarios import pelvis_push, random_push, start_state

    model = load_model(model_name)
    names = controller_names(model_name)
    supervisor = Supervisor(model, [make_controller(model_name, n) for n in names],
                            preconditions or {}, SupervisorConfig(outside_data=outside_data))
    qpos0, qvel0 = start_state(model, "push-recovery")
    supervisor.reset(qpos0, qvel0)
    supervisor.warm_up()
    dt = model.dt
    shifts = np.round(np.asarray(offsets) / dt).astype(int)
    back = int(max(0, -shifts.min()))
    collected = {n: [] for n in names if n != "default"}
    handovers = dict.fromkeys(collected, 0)
    balanced = 0
    bar = _bar(progress, len(seeds), label)
    for seed in seeds:
        force, direction = random_push(model, seed, BANDS[seed % len(BANDS)])
        push = pelvis_push(model, force, direction)
        supervisor.reset(qpos0, qvel0, record_window=int(round(1.0 / dt)))
        balanced += _one_run(supervisor, push, shifts, back, collected, handovers, seed)
        if bar is not None:
            bar.update(1)
            bar.set_postfix(balanced=f"{balanced}/{bar.n}")
    if bar is not None:
        bar.close()
    return _assemble(model_name, collected, handovers, len(seeds), balanced, {
        "kind": "harvest", "scenario": "push-recovery", "seeds": [int(seeds[0]), int(seeds[-1])],
        "runs": len(seeds), "offsets_s": list(map(float, offsets)),
        "preconditions": "manual" if not preconditions else "learned",
        "outside_data": outside_data})


def _one_run(supervisor, push, shifts, back, collected, handovers, seed) -> bool:
    """Steps one reset run, capturing hand-over states. Returns whether it ended balanced."""
    names, dt = supervisor.names, supervisor.model.dt
    balance = names.index("balance")
    recent = collections.deque(maxlen=back + 1)  # the states the last steps' ticks saw
    due = []  # (step, controller, offset) captures still to come
    held, steps = 0, int(round(RUN_SECONDS / dt))
    settled_after = PUSH_START + PUSH_DURATION + HOLD_SECONDS
    for step in range(steps):
        supervisor.force = push(supervisor.data.time)
        state = (supervisor.data.qpos.copy(), supervisor.data.qvel.copy())
        recent.append(state)
        for item in [d for d in due if d[0] == step]:
            collected[item[1]].append((*state, item[2], seed))
            due.remove(item)
        before = supervisor.active
        supervisor.step()
        if supervisor.diverged:
            return False
        after = supervisor.active
        if after != before and names[after] in collected:
            name = names[after]
            handovers[name] += 1
            for shift in shifts:
                if shift <= 0 and -shift < len(recent):
                    collected[name].append((*recent[-1 + shift], shift * dt, seed))
                elif shift > 0:
                    due.append((step + shift, name, shift * dt))
        holding = after == balance and supervisor.manual_margins[balance] > 0
        held = held + 1 if holding else 0
        if held * dt >= HOLD_SECONDS and not due and supervisor.data.time > settled_after:
            return True
    return False


def _assemble(model_name, collected, handovers, runs, balanced, source) -> Harvest:
    starts, offsets, seeds = {}, {}, {}
    for name, rows in collected.items():
        if not rows:
            continue
        qpos, qvel, offset, seed = zip(*rows)
        starts[name] = StartSet(np.asarray(qpos, np.float32), np.asarray(qvel, np.float32),
                                model_name, {**source, "controller": name})
        offsets[name] = np.round(np.asarray(offset, np.float64), 4)
        seeds[name] = np.asarray(seed, np.int64)
    return Harvest(starts, offsets, seeds, handovers, runs, balanced)


def require_handovers(result: Harvest, names: Sequence[str]) -> None:
    """`UserError` when none of `names` was ever handed the figure."""
    if not any(n in result.starts for n in names):
        raise UserError(f"no hand-overs to {', '.join(names)} in {result.runs} runs: nothing "
                        f"to sample from (more --runs, or other seeds)")


def _bar(enabled: bool, total: int, label: str):
    if not enabled:
        return None
    from tqdm import tqdm

    return tqdm(total=total, unit="run", desc=label, dynamic_ncols=True, leave=False)
