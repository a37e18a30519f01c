"""The supervisor's bidding (with small fake controllers), the planar repertoire, the
get-up chain, and the Rerun recording."""

from __future__ import annotations

import collections
import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import mjx_compose  # noqa: F401  (JAX set-up before jax is used)
from controllers import make_controller, poses
from controllers.registry import REGISTRY
from learning.kernels import KernelParams
from learning.precondition import LearnedPrecondition
from mjx_compose.controller import Controller
from mjx_compose.errors import UserError
from mjx_compose.model import load_model, with_scene
from mjx_compose.physics import Command
from mjx_compose.sampler import feature_names
from learning.bank import SVMBank as LearnedBank
from mjx_compose.supervisor import (SMALL_BUFFER, Supervisor, SupervisorConfig, UserCommand,
                                   parse_command)

BACKWARD_PUSH_N = 350.0  # N for 0.2 s: the figure falls backward (balance cannot hold it)


@pytest.fixture(scope="module")
def planar():
    return load_model("planar")


class Fake(Controller):
    """Holds the standing pose. Eligible (margin 1) inside [start, stop) of simulated time;
    its expected performance fails `fail_after` s after it wins (0: at once)."""

    def __init__(self, model, name, priority, start=0.0, stop=1e9, fail_after=None,
                 voluntary=False):
        super().__init__(model)
        self.name, self.priority, self.voluntary = name, priority, voluntary
        self.window, self.fail_after = (start, stop), fail_after
        self._pose = jnp.asarray(poses.standing_pose(model), jnp.float32)
        self._kp = jnp.asarray(model.per_joint(poses.STAND_KP))
        self._kd = jnp.asarray(model.per_joint(poses.STAND_KD))

    def pre(self, sensors, state):
        inside = (state.time >= self.window[0]) & (state.time < self.window[1])
        return jnp.where(inside, 1.0, -1.0)

    def expected(self, sensors, state, memory):
        if self.fail_after is None:
            return jnp.asarray(True)
        return memory < self.fail_after

    def act(self, sensors, state, memory, t):
        command = Command(self._pose, self._kp, self._kd, jnp.zeros_like(self._pose))
        return command, memory + self.model.dt


def run(model, controllers, seconds=0.4, commands=(), preconditions=None):
    supervisor = Supervisor(model, controllers, preconditions)
    supervisor.reset(*poses.standing_state(model), commands)
    record = supervisor.run(seconds)
    return [link["controller"] for link in record.chain()], record


def test_highest_priority_wins_and_default_is_the_fallback(planar):
    chain, record = run(planar, [make_controller(planar, "default"),
                                 Fake(planar, "low", 1.0), Fake(planar, "high", 5.0, stop=0.2)])
    # The winner keeps the figure until it succeeds or fails, even once its pre-conditions
    # stop holding (at 0.2 s): no bid runs meanwhile.
    assert chain == ["high"]
    chain, _ = run(planar, [make_controller(planar, "default"), Fake(planar, "late", 1.0,
                                                                     start=0.2)])
    assert chain == ["default", "late"]
    assert record.arrays()["eligible"].shape == (200, 3)


def test_failure_starts_a_new_bid(planar):
    chain, record = run(planar, [make_controller(planar, "default"), Fake(planar, "backup", 1.0),
                                 Fake(planar, "brittle", 5.0, fail_after=0.1, stop=0.15)])
    assert chain == ["brittle", "backup"]
    assert any("brittle -> backup (failure)" in e.text for e in record.events)


class Finisher(Fake):
    """A Fake that reaches its post-conditions `done_after` s after it wins; its
    pre-conditions still hold there."""

    def __init__(self, model, name, priority, done_after, sustains=False):
        super().__init__(model, name, priority)
        self.done_after, self.sustains = done_after, sustains

    def post(self, sensors, state, memory=None):
        return memory >= self.done_after


def test_a_controller_that_succeeded_hands_over_unless_it_sustains(planar):
    """Its work is done, whatever its pre-conditions say of its own end (a learned one
    may say yes there); one that sustains keeps the figure until another bids."""
    chain, record = run(planar, [make_controller(planar, "default"), Fake(planar, "next", 1.0),
                                 Finisher(planar, "finisher", 5.0, done_after=0.1)])
    assert chain == ["finisher", "next"]
    assert any("finisher -> next (success)" in e.text for e in record.events)
    chain, _ = run(planar, [make_controller(planar, "default"), Fake(planar, "next", 1.0),
                            Finisher(planar, "holder", 5.0, done_after=0.1, sustains=True)])
    assert chain == ["holder"]


def test_loop_guard_stops_a_controller_that_fails_at_once(planar):
    chain, record = run(planar, [make_controller(planar, "default"),
                                 Fake(planar, "flaky", 5.0, fail_after=0.0)], seconds=0.4)
    guards = [e for e in record.events if e.kind == "guard"]
    assert guards and "flaky" in guards[0].text
    # Without the guard it would win and fail every other step; with it, it sits out 0.5 s.
    assert len(chain) <= 3 and chain[-1] == "default"


def test_command_boosts_a_voluntary_controller_and_forces_a_bid(planar):
    controllers = [make_controller(planar, "default"), Fake(planar, "stand", 5.0),
                   Fake(planar, "crouch", 1.0, voluntary=True)]
    chain, _ = run(planar, controllers)
    assert chain == ["stand"]  # voluntary: never bids on its own
    chain, record = run(planar, controllers, commands=[UserCommand(0.2, "crouch")])
    assert chain == ["stand", "crouch"]
    switch = next(e for e in record.events if "-> crouch" in e.text)
    assert switch.time == pytest.approx(0.2, abs=0.005) and "(command)" in switch.text


def test_command_strings_parse_and_bad_ones_are_refused(planar):
    assert parse_command("2.0:sit") == UserCommand(2.0, "sit")
    for bad in ("2.0sit", ":sit", "two:sit", "2.0:"):
        with pytest.raises(UserError):
            parse_command(bad)
    supervisor = Supervisor(planar, [make_controller(planar, "default")])
    with pytest.raises(UserError, match="unknown controller"):
        supervisor.reset(*poses.standing_state(planar), [UserCommand(1.0, "sit")])


class UprightFake(Fake):
    def pre(self, sensors, state):  # the same test a learned linear machine encodes below
        return sensors.up[2] - 0.5


def test_learned_and_manual_preconditions_are_interchangeable(planar):
    learned = _linear_machine(planar, "upright", "up_z", 0.5)
    controllers = [make_controller(planar, "default"), Fake(planar, "low", 1.0),
                   UprightFake(planar, "upright", 5.0)]
    manual_chain, manual = run(planar, controllers)
    learned_chain, learned_record = run(planar, controllers, preconditions={"upright": learned})
    assert manual_chain == learned_chain == ["upright"]
    np.testing.assert_allclose(learned_record.arrays()["margin"][:, 2],
                               manual.arrays()["margin"][:, 2], atol=1e-5)


def test_outside_its_training_data_a_learned_precondition_gives_way_to_the_manual_one(planar):
    names = feature_names(planar)
    never = LearnedPrecondition(  # a constant -1 machine, trained where up_z is about 0
        model="planar", model_sha256=planar.xml_sha256, controller="upright",
        feature_names=names, kernel=KernelParams("linear", 1.0, 3, 0.0),
        support_vectors=np.zeros((1, len(names)), np.float32),
        dual_coef=np.ones(1, np.float32), intercept=-1.0, threshold=0.0,
        feature_mean=np.zeros(len(names), np.float32),
        feature_scale=np.full(len(names), 1e3, np.float32), info={})
    controllers = [make_controller(planar, "default"), UprightFake(planar, "upright", 5.0)]
    chain, record = run(planar, controllers, preconditions={"upright": never})
    assert chain == ["default"]  # inside its data (every feature within 6 std): it says no
    narrow = dataclasses.replace(never, feature_scale=np.full(len(names), 1e-3, np.float32))
    chain, record = run(planar, controllers, preconditions={"upright": narrow})
    assert chain == ["upright"]  # standing is far outside: the manual margin answers
    np.testing.assert_allclose(record.arrays()["margin"][:, 1],
                               run(planar, controllers)[1].arrays()["margin"][:, 1], atol=1e-5)


def _random_machine(planar, rng, kind, count, controller="upright"):
    names = feature_names(planar)
    return LearnedPrecondition(
        model="planar", model_sha256=planar.xml_sha256, controller=controller,
        feature_names=names, kernel=KernelParams(kind, 0.05, 2, 0.5),
        support_vectors=rng.normal(size=(count, len(names))).astype(np.float32),
        dual_coef=rng.normal(size=count).astype(np.float32), intercept=0.3, threshold=-0.1,
        feature_mean=rng.normal(size=len(names)).astype(np.float32),
        feature_scale=rng.uniform(0.5, 2.0, len(names)).astype(np.float32), info={})


def test_the_learned_bank_gives_each_machines_own_margin_and_training_region(planar):
    rng = np.random.default_rng(0)
    machines = [_random_machine(planar, rng, kind, count)
                for kind, count in (("rbf", 30), ("linear", 7), ("poly", 12), ("rbf", 1))]
    bank = LearnedBank(machines, domain_limit=1.5)
    # Half the points inside the first machine's region, half with one feature 2 std out.
    m, width = machines[0], len(machines[0].feature_names)
    unit = rng.uniform(-1.4, 1.4, (64, width))
    unit[32:, 0] = 2.0
    x = (m.feature_mean + m.feature_scale * unit).astype(np.float32)
    values = np.asarray(jax.jit(jax.vmap(bank.values))(x))
    inside = np.asarray(jax.jit(jax.vmap(bank.inside))(x))
    for i, machine in enumerate(machines):
        np.testing.assert_allclose(values[:, i], machine.margin(x), rtol=1e-4, atol=1e-4)
        z = np.abs((x - machine.feature_mean) / machine.feature_scale)
        np.testing.assert_array_equal(inside[:, i], np.all(z < 1.5, axis=1))
    assert inside[:32, 0].all() and not inside[32:, 0].any()


class _UprightRule:
    """A new kind of learned pre-condition, outside `learning/`: margin up_z - level,
    answering everywhere. It reaches the supervisor through `margin_bank` alone."""

    def __init__(self, controller: str, index: int, level: float):
        self.controller, self.index, self.level = controller, index, level

    @classmethod
    def margin_bank(cls, learned, domain_limit):
        class Bank:
            count = len(learned)

            def values(self, x):
                return jnp.stack([x[r.index] - r.level for r in learned])

            def inside(self, x):
                return jnp.ones(len(learned), bool)
        return Bank()


def test_a_new_kind_of_learned_precondition_needs_no_supervisor_change(planar):
    """Mixed with an SVM, each kind answers for its own controller, in slot order."""
    up_z = feature_names(planar).index("up_z")
    controllers = [make_controller(planar, "default"), UprightFake(planar, "svm", 4.0),
                   UprightFake(planar, "rule", 5.0)]
    svm = _linear_machine(planar, "svm", "up_z", 0.5)
    never = _UprightRule("rule", up_z, 2.0)  # up_z never exceeds 1: says no
    chain, record = run(planar, controllers, preconditions={"rule": never, "svm": svm})
    assert chain == ["svm"]
    margins = record.arrays()["margin"]
    up = record.arrays()["manual_margin"][:, 1] + 0.5  # UprightFake's margin is up_z - 0.5
    np.testing.assert_allclose(margins[:, 2], up - 2.0, atol=1e-5)
    np.testing.assert_allclose(margins[:, 1], up - 0.5, atol=1e-4)
    chain, _ = run(planar, controllers, preconditions={"rule": _UprightRule("rule", up_z, 0.5)})
    assert chain == ["rule"]  # now it says yes, and its priority wins


@pytest.fixture(scope="module")
def repertoire(planar):
    return Supervisor(planar, [make_controller(planar, n) for n in REGISTRY["planar"]])


@pytest.mark.parametrize("name", [n for n in REGISTRY["planar"] if n != "default"])
def test_each_controller_reaches_its_post_conditions_from_its_nominal_state(
        planar, repertoire, name):
    """A controller that goes on until stopped (walk) is asked to stop after 1 s; one
    whose nominal state needs props (a chair) runs with them."""
    controller = make_controller(planar, name)
    stops = controller.stop(controller.init_memory()) is not None
    if controller.nominal_scene() is not None:
        repertoire = Supervisor(with_scene("planar", controller.nominal_scene()),
                                [make_controller(planar, "default"), controller])
    repertoire.reset(*controller.nominal_state(planar), only=name,
                     commands=[UserCommand(1.0, "stop")] if stops else ())
    reached = False
    for _ in range(int((6.0 if stops else 4.0) / planar.dt)):
        out = repertoire._call(repertoire.active, False)
        reached |= out.done
        assert out.ok or reached, f"{name} failed before reaching its post-conditions"
        repertoire.step()
    assert reached and not repertoire.diverged


def test_kneel_to_crouch_gives_up_once_back_on_hands_and_knees(planar, repertoire):
    name = "kneel-to-crouch"
    repertoire.reset(*make_controller(planar, name).nominal_state(planar), only=name)
    out = repertoire._call(repertoire.active, True)
    assert out.ok  # kneeling is where it starts
    i = repertoire.names.index(name)
    repertoire.memories[i] = out.memory
    repertoire.set_memory(i, repertoire.memory(i)._replace(phase=jnp.int32(3)))  # squatting
    out = repertoire._call(i, False)
    assert not out.ok  # still (or again) kneeling: the sit-back failed, so it reports failure


def test_supine_to_kneel_gives_up_once_flat_on_its_back_again(planar, repertoire):
    name = "supine-to-kneel"
    repertoire.reset(*make_controller(planar, name).nominal_state(planar), only=name)
    out = repertoire._call(repertoire.active, True)
    assert out.ok  # lying on its back is where the roll starts
    i = repertoire.names.index(name)
    repertoire.memories[i] = out.memory
    last = repertoire.controllers[i].fsm.n - 1
    repertoire.set_memory(i, repertoire.memory(i)._replace(phase=jnp.int32(last)))  # kneeling
    out = repertoire._call(i, False)
    assert not out.ok  # still flat on its back: the roll fell back, so it reports failure


@pytest.mark.parametrize("name", ["prone-to-kneel", "supine-to-kneel", "sit-to-crouch"])
def test_a_get_up_step_holds_its_end_pose_until_the_next_controller_takes_it(planar, name):
    """With nobody to take the kneel (or the squat) it reached, the controller keeps the
    figure there instead of handing it to `default`, so a successor whose pre-conditions
    come true a moment later still finds it (until the holder's time limit)."""
    controller = make_controller(planar, name)
    scene = controller.nominal_scene()
    model = planar if scene is None else with_scene("planar", scene)
    supervisor = Supervisor(model, [make_controller(planar, "default"), controller])
    commands = [UserCommand(0.0, name)] if controller.voluntary else ()
    supervisor.reset(*controller.nominal_state(planar), commands)
    reached = False
    for _ in range(int(0.95 * controller.config.time_limit / planar.dt)):
        supervisor.step()
        out = supervisor._call(supervisor.active, False)
        reached |= bool(out.done)
        assert not reached or (out.ok and supervisor.names[supervisor.active] == name)
    assert reached and not supervisor.diverged
    assert [link["controller"] for link in supervisor.record.chain()][-1] == name


def test_the_automatic_chain_gets_up_from_prone(planar, repertoire, tmp_path):
    from mjx_compose.app.scenarios import ended_balanced
    from viz.run_view import log_run

    repertoire.reset(*poses.lying_state(planar, face_down=True))
    record = repertoire.run(8.0)
    chain = [link["controller"] for link in record.chain()]
    for step in ("prone-to-kneel", "kneel-to-crouch", "crouch-to-stand", "balance"):
        assert step in chain
    assert chain.index("prone-to-kneel") < chain.index("kneel-to-crouch") \
        < chain.index("crouch-to-stand")
    assert ended_balanced(record)

    import rerun.chunk

    path = log_run(record, planar, tmp_path / "prone.rrd")
    store = rerun.chunk.RrdReader(path).store()
    entities = set(store.schema().entity_paths())
    for name in REGISTRY["planar"]:
        assert f"/bids/margin/{name}" in entities
    for entity in ("/supervisor/active", "/supervisor/events", "/world/com",
                   "/world/com_ground", "/world/support", "/world/contacts",
                   "/world/figure/torso_c", "/world/figure/head_c"):
        assert entity in entities
    summary = store.summary()
    assert "/bids/margin/balance rows=4000" in summary.replace("  ", " ")


@pytest.mark.parametrize("seed", [9100, 9101])
def test_face_down_with_the_arms_along_the_body_it_takes_the_pike_path_and_gets_up(
        planar, repertoire, seed):
    """Where a limp fall leaves the figure (`getup-random`; seeds no tuning looked at):
    prone-to-kneel's first path would drive the hands into the floor, so it starts on
    its pike path, hands its kneel to kneel-to-crouch, and the figure ends balanced
    within the scenario's time. (From seed 9101's kneel the first sit-back tips onto the
    back; supine-to-kneel and a second kneel-to-crouch get it up at 13 s.)"""
    from mjx_compose.app.scenarios import (GETUP_RANDOM_SECONDS, fallen_state,
                                           run_until_balanced)

    qpos, qvel = fallen_state(planar, seed)
    prone_to_kneel = make_controller(planar, "prone-to-kneel")
    angles = jnp.asarray(qpos[planar.actuated_qpos], jnp.float32)
    assert int(prone_to_kneel.init_memory(angles).phase) == prone_to_kneel.pike_phase
    repertoire.reset(qpos, qvel)
    balanced, _ = run_until_balanced(repertoire, GETUP_RANDOM_SECONDS, 0.5)
    chain = [link["controller"] for link in repertoire.record.chain()]
    assert balanced, chain
    assert chain[:2] == ["prone-to-kneel", "kneel-to-crouch"]
    assert chain[-2:] == ["crouch-to-stand", "balance"]


def test_lying_with_the_hands_by_the_shoulders_prone_to_kneel_takes_its_hands_path(planar):
    prone_to_kneel = make_controller(planar, "prone-to-kneel")
    qpos, _ = prone_to_kneel.nominal_state(planar)
    angles = jnp.asarray(qpos[planar.actuated_qpos], jnp.float32)
    assert int(prone_to_kneel.init_memory(angles).phase) == prone_to_kneel.hands_phase
    overhead = jnp.asarray(planar.pose({"shoulder": 150}), jnp.float32)
    assert int(prone_to_kneel.init_memory(overhead).phase) == prone_to_kneel.hands_phase


def test_a_medium_push_is_caught_by_a_protective_step(planar, repertoire):
    from mjx_compose.app.scenarios import pelvis_push, ended_balanced

    # 160 N forward: balance holds for a while, then the figure topples slowly over its
    # toes (the kind of topple the step starts for).
    repertoire.reset(*poses.standing_state(planar))
    record = repertoire.run(5.0, pelvis_push(planar, 160.0, 0.0))
    chain = [link["controller"] for link in record.chain()]
    assert chain == ["balance", "protective-step", "balance"], chain  # no fall
    step = record.chain()[1]
    a = record.arrays()
    during = (a["time"] >= step["start"]) & (a["time"] <= step["end"])
    feet_x = a["support"][during][:, [0, 4], 0]  # left and right heel
    assert np.ptp(feet_x, axis=0).max() > 0.2  # a foot really stepped
    assert ended_balanced(record)


@pytest.mark.parametrize("force, direction, get_up", [
    (350.0, 0.0, "prone-to-kneel"),  # forward: lands on hands and knees, then the chest
    (BACKWARD_PUSH_N, 180.0, "supine-to-kneel"),  # backward: lies back, rolls over
])
def test_pushed_hard_it_falls_gets_up_and_ends_balanced(planar, repertoire, force, direction,
                                                        get_up):
    from mjx_compose.app.scenarios import pelvis_push, ended_balanced

    repertoire.reset(*poses.standing_state(planar))
    record = repertoire.run(10.0, pelvis_push(planar, force, direction))
    chain = [link["controller"] for link in record.chain()]
    order = ["fall", get_up, "kneel-to-crouch", "crouch-to-stand"]
    assert all(step in chain for step in order), chain
    assert [chain.index(s) for s in order] == sorted(chain.index(s) for s in order)
    assert chain[-1] == "balance" and ended_balanced(record)


def _push_recovery(planar, repertoire, seed: int, band: str) -> tuple[bool, list[str]]:
    """The benchmark's push-recovery run for one seed: whether it ended balanced, and the
    chain of active controllers."""
    from mjx_compose.app.scenarios import PUSH_DURATION, PUSH_START, pelvis_push, random_push
    from mjx_compose.app.scenarios import run_until_balanced

    force, direction = random_push(planar, seed, band)
    repertoire.reset(*poses.standing_state(planar))
    recovered, _ = run_until_balanced(repertoire, 10.0, 0.5, pelvis_push(planar, force, direction),
                                      after=PUSH_START + PUSH_DURATION)
    return recovered, [link["controller"] for link in repertoire.record.chain()]


def test_crouch_to_stand_rises_from_a_squat_handed_over_while_still_rising(
        planar, repertoire):
    # Medium push seed 40: kneel-to-crouch hands over at 6.56 s with the pelvis rising at
    # 0.5 m/s, and as crouch-to-stand's stiffer gains take over both feet leave the floor
    # for a few ms. That is no failure (it was, and the figure then fell).
    recovered, chain = _push_recovery(planar, repertoire, 40, "medium")
    assert chain[-3:] == ["kneel-to-crouch", "crouch-to-stand", "balance"], chain
    assert recovered


def test_crouch_to_stand_does_not_launch_itself_off_its_feet_at_the_top_of_the_rise(
        planar, repertoire):
    # Large push seed 2001: the squat crouch-to-stand rises from has the hands pushing
    # off the floor, the COM climbed at 1 m/s into full extension and both feet left the
    # floor (a fall at 7.1 s). The rise is now paced by the COM's vertical speed.
    recovered, chain = _push_recovery(planar, repertoire, 2001, "large")
    assert chain[-3:] == ["kneel-to-crouch", "crouch-to-stand", "balance"], chain
    rising = repertoire.record.arrays()
    c2s = np.asarray(rising["active"]) == repertoire.names.index("crouch-to-stand")
    climb = np.diff(rising["com_pos"][:, 2]) / planar.dt
    assert climb[c2s[1:]].max() < 0.95  # m/s (1.07 unpaced)
    assert recovered


def test_crouch_to_stand_carries_on_when_both_feet_bounce_off_the_floor_for_a_moment(
        planar, repertoire):
    # Large push seed 4080: 0.3 s into the rise the foot contacts chatter and for 10 ms
    # neither foot touches; that was a failure, a restart of the rise, and a fall.
    recovered, chain = _push_recovery(planar, repertoire, 4080, "large")
    assert chain[-3:] == ["kneel-to-crouch", "crouch-to-stand", "balance"], chain
    assert chain.count("crouch-to-stand") == 1
    assert recovered


def test_the_automatic_chain_gets_up_from_supine(planar, repertoire):
    from mjx_compose.app.scenarios import ended_balanced

    repertoire.reset(*poses.lying_state(planar, face_down=False))
    record = repertoire.run(8.0)
    chain = [link["controller"] for link in record.chain()]
    assert chain[:3] == ["supine-to-kneel", "kneel-to-crouch", "crouch-to-stand"], chain
    assert chain[-1] == "balance" and ended_balanced(record)


def test_every_tick_reads_and_returns_vectors_small_enough_to_run_on_the_calling_thread(
        planar, repertoire):
    # The supervisor's speed rests on this (`SMALL_BUFFER`): a bigger vector hands every
    # kernel of the tick to XLA's thread pool.
    rng = np.random.default_rng(1)
    learned = {name: _random_machine(planar, rng, "rbf", 300, name)
               for name in ("balance", "crouch-to-stand")}
    from mjx_compose.scene import Scene, chair, stairs

    stunt = Scene(stairs(2.5, 5, 0.15, landing=4.0) + chair(-0.2, level=0.75))  # 7 props
    for supervisor in (repertoire, Supervisor(planar, repertoire.controllers, learned),
                       Supervisor(with_scene("planar", stunt), repertoire.controllers)):
        supervisor.reset(*poses.standing_state(planar))
        for i in range(len(supervisor.names)):
            sensed, state = supervisor._pack_input[i](supervisor.memories[i])
            out, handover = supervisor._tick_vector(i, False)
            sizes = [sensed.size, state.size, out.size] + (
                [] if handover is None else [handover.size])
            assert max(sizes) <= SMALL_BUFFER, (supervisor.names[i], sizes)


def test_a_reset_supervisor_repeats_a_fresh_ones_run_bit_for_bit(planar, repertoire):
    from mjx_compose.app.scenarios import pelvis_push

    push = pelvis_push(planar, 160.0, 0.0)
    runs = []
    for supervisor in (repertoire, repertoire, Supervisor(planar, repertoire.controllers)):
        supervisor.reset(*poses.standing_state(planar))  # the repertoire's MjData is reused
        runs.append(supervisor.run(1.5, push).arrays())
    for other in runs[1:]:
        for key in ("time", "margin", "eligible", "active", "qpos", "com_pos", "contacts"):
            np.testing.assert_array_equal(runs[0][key], other[key])


def _linear_machine(planar, controller, feature, offset):
    """A learned pre-condition `feature - offset`, trained on data around 0 with unit
    spread (so a standing figure lies inside its region)."""
    names = feature_names(planar)
    unit = np.zeros((1, len(names)), np.float32)
    unit[0, names.index(feature)] = 1.0
    return LearnedPrecondition(
        model="planar", model_sha256=planar.xml_sha256, controller=controller,
        feature_names=names, kernel=KernelParams("linear", 1.0, 3, 0.0), support_vectors=unit,
        dual_coef=np.ones(1, np.float32), intercept=-offset, threshold=0.0,
        feature_mean=np.zeros(len(names), np.float32),
        feature_scale=np.ones(len(names), np.float32), info={})


@pytest.mark.parametrize("outside", ["manual", "no"])
def test_the_online_learned_bid_picks_the_winner_that_every_machines_margin_gives(
        planar, repertoire, outside):
    # On-line the bid evaluates only the machines that can still win; the record evaluates
    # every machine. At every step of a push that topples the figure, both pick the same
    # controller, and that controller changes (the bid is not trivially default's).
    from mjx_compose.app.scenarios import pelvis_push

    rng = np.random.default_rng(3)
    names = [n for n in repertoire.names if n != "default"]
    learned = {n: dataclasses.replace(  # varies along the run: unit feature scale
        _random_machine(planar, rng, "rbf", 40, controller=n),
        feature_mean=np.zeros(len(feature_names(planar)), np.float32),
        feature_scale=np.ones(len(feature_names(planar)), np.float32))
        for n in names[1::2]}
    learned |= {n: _linear_machine(planar, n, "up_z", 0.9) for n in names[::2]}
    config = SupervisorConfig(outside_data=outside, domain_limit=4.0)
    push = pelvis_push(planar, BACKWARD_PUSH_N, 180.0)

    def run_pushed(learned):
        supervisor = Supervisor(planar, repertoire.controllers, learned, config)
        supervisor.reset(*poses.standing_state(planar))
        record = supervisor.run(3.0, push)
        return supervisor, record, list(record.pending.values())

    _, _, handovers = run_pushed(learned)
    x = np.stack([np.asarray(h)[:len(feature_names(planar))] for h in handovers])
    learned = {n: m if m.kernel.kind == "linear" else dataclasses.replace(  # says yes half
        m, threshold=m.threshold + float(np.median(m.margin(x))))  # the run
        for n, m in learned.items()}
    supervisor, record, handovers = run_pushed(learned)
    assert len(handovers) == len(record)
    winner_at = supervisor.layout["winner"].start
    online = [int(supervisor._learned_winner(h)) for h in handovers]
    every = [int(supervisor._learned_decision(h)[winner_at]) for h in handovers]
    assert online == every
    assert len(set(online)) >= 3, collections.Counter(online)


def test_learned_margins_read_every_step_or_only_at_the_end_give_the_same_run(
        planar, repertoire, tmp_path):
    # The learned bid runs on-line only when a bid is due; the record fills in the rest
    # when it is read. Both ways must be the same run, recorded the same, bit for bit.
    from mjx_compose.app.scenarios import pelvis_push

    learned = {"balance": _linear_machine(planar, "balance", "up_z", 0.97),
               "crouch-to-stand": _linear_machine(planar, "crouch-to-stand", "com_margin", 0.0)}
    supervisor = Supervisor(planar, repertoire.controllers, learned)
    push = pelvis_push(planar, 160.0, 0.0)
    runs = []
    for eager in (True, False):
        supervisor.reset(*poses.standing_state(planar))
        seen = []
        while supervisor.data.time < 1.5:
            supervisor.force = push(supervisor.data.time)
            supervisor.step()
            if eager:
                seen.append(supervisor.margins.copy())
        record = supervisor.record
        assert (len(record.pending) == 0) if eager else (len(record.pending) > len(record) / 2)
        runs.append(record.arrays())
        if eager:
            np.testing.assert_array_equal(np.stack(seen), runs[-1]["margin"])
    for key in ("time", "margin", "eligible", "bid", "active", "qpos", "manual_margin"):
        np.testing.assert_array_equal(runs[0][key], runs[1][key])
    balance = supervisor.names.index("balance")
    assert np.any(runs[0]["margin"][:, balance] != runs[0]["manual_margin"][:, balance])

    import rerun.chunk
    from viz.run_view import log_run

    # The recording shows each learned pre-condition beside the manual one it replaced.
    store = rerun.chunk.RrdReader(log_run(record, planar, tmp_path / "learned.rrd")).store()
    entities = set(store.schema().entity_paths())
    assert {"/bids/manual_margin/balance", "/bids/manual_margin/crouch-to-stand"} <= entities
    assert "/bids/manual_margin/fall" not in entities and "/bids/margin/fall" in entities
