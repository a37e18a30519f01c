"""The controller protocol (docs/design.md, "Controllers").

A controller is one object that runs unchanged inside the batched sampler (under
`vmap` and `jit`) and inside the non-batched supervisor. All its methods are pure
functions of arrays; `memory` is a fixed-shape pytree it owns (FSM phase, timers).

    margin = ctrl.pre(sensors, state)            # > 0: pre-conditions hold
    done = ctrl.post(sensors, state, memory)     # post-conditions hold
    ok = ctrl.expected(sensors, state, memory)   # False: failing
    command, memory = ctrl.act(sensors, state, memory, t)   # t: seconds since activation
    memory = ctrl.stop(memory)                   # on the `stop` command; None: cannot stop

The pose-machine helper (`controllers.fsm`) and the margin helpers (`controllers.margins`)
that the repertoire shares live with the controllers.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from mjx_compose.model import Model
from mjx_compose.physics import Command, State
from mjx_compose.sensors import Sensors


class Controller:
    """Base class: subclasses set `name`, `priority`, `voluntary` and override methods."""

    name: str = "controller"
    priority: float = 1.0
    voluntary: bool = False  # True: acts only on a user command
    # True for a controller whose job goes on once its post-conditions hold (balance):
    # after a success it stays eligible in the new bid; others hand the figure over.
    sustains: bool = False
    # How long its post-conditions must hold for a sampled start to count as a success;
    # None: the sampler's `settle_seconds`. A controller whose post-condition is a state it
    # passes through on the way to the next controller (kneel-to-crouch's squat) says so.
    settle_seconds: float | None = None
    # When it runs alone (sampled, labelled): a controller that goes on until told to stop
    # (walk) gets the `stop` command `stop_after` s after it takes over, and one that needs
    # longer than the sampler's `time_limit` to finish declares its own.
    stop_after: float | None = None
    time_limit: float | None = None
    # The figure's contact geoms (`model.PART_GEOMS`) that may touch the ground before a
    # sample of it ends, where that is fewer than all: the sampler then simulates only
    # their pairs (`model.with_contacts`), and the labels must agree with every pair's
    # (tests/test_sampler.py). None: every pair.
    sampled_contacts: tuple[str, ...] | None = None

    def __init__(self, model: Model, config=None):
        self.model = model
        self.config = config if config is not None else self.default_config()

    @staticmethod
    def default_config():
        return None

    def init_memory(self, joint_angles=None):
        """Memory at activation (FSM controllers start their blend from `joint_angles`)."""
        return jnp.zeros((), jnp.float32)

    def pre(self, sensors: Sensors, state: State) -> jax.Array:
        raise NotImplementedError

    def post(self, sensors: Sensors, state: State, memory=None) -> jax.Array:
        """`memory` is the memory after this step's `act`; most post-conditions are a
        state alone, but a controller that starts where it ends (walk: standing) needs it
        to say it has finished."""
        return jnp.asarray(False)

    def expected(self, sensors: Sensors, state: State, memory) -> jax.Array:
        return jnp.asarray(True)

    def act(self, sensors: Sensors, state: State, memory, t) -> tuple[Command, object]:
        raise NotImplementedError

    def stop(self, memory):
        """The memory that makes the controller come to a stop (the `stop` command), or
        None: it cannot be stopped on command."""
        return None

    def nominal_state(self, model: Model | None = None) -> tuple[np.ndarray, np.ndarray] | None:
        """(qpos, qvel) the sampler perturbs; None when the controller has none."""
        return None

    def nominal_scene(self):
        """The props (`mjx_compose.scene.Scene`) its nominal state needs (stand-to-sit: a
        chair), or None: the flat floor."""
        return None

    def sample_scenes(self) -> tuple:
        """The scenes its pre-condition is sampled among, its nominal scene first: by
        default that one alone. A controller whose outcome turns on a prop's size lists
        several (chairs of several seat heights), and `learn` samples each state it
        harvests in the one that fits the props it was captured among best
        (`mjx_compose.reframe.nearest_scene`)."""
        return (self.nominal_scene(),)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.model.name!r})"
