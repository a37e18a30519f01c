"""Learned pre-conditions where the chain hands over: start sets, hand-over harvesting,
the learned-only supervisor, and `learn` / `evaluate` end to end."""

import dataclasses
import json

import numpy as np
import pytest

import mjx_compose
from controllers import make_controller
from learning.kernels import KernelParams
from learning.precondition import LearnedPrecondition
from mjx_compose import sampler
from mjx_compose.app import boundary, evaluate_job, learn_job
from mjx_compose.app.cli import main
from mjx_compose.app.harvest import EVALUATION_OFFSETS, Harvest, harvest, require_handovers
from mjx_compose.errors import UserError
from mjx_compose.features import feature_names
from mjx_compose.sampler import FAILURE, SUCCESS
from mjx_compose.starts import StartSet, load as load_starts
from mjx_compose.supervisor import Supervisor, SupervisorConfig

# The program test_sampler compiles: only the chunk size is static.
CONFIG = sampler.SamplerConfig(chunk_size=64, time_limit=2.0)
STILL = dataclasses.replace(CONFIG, perturb_seconds=0.0, max_force=0.0, max_target_offset=0.0)


def quiet(*_):
    pass


@pytest.fixture(scope="module")
def balance(planar):
    return make_controller("planar", "balance")


def test_the_nominal_start_set_gives_the_nominal_samples_bit_for_bit(planar, balance):
    a = sampler.sample(planar, balance, 64, 3, CONFIG)
    b = sampler.sample(planar, balance, 64, 3, CONFIG, StartSet.nominal(planar, balance))
    for field in ("x", "outcome", "steps", "force"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field))


def test_a_random_perturbation_length_keeps_the_fixed_length_bits_at_its_bound(planar, balance):
    fixed = sampler.sample(planar, balance, 64, 4, CONFIG)
    bounded = sampler.sample(planar, balance, 64, 4, dataclasses.replace(
        CONFIG, min_perturb_seconds=CONFIG.perturb_seconds))
    np.testing.assert_array_equal(fixed.x, bounded.x)
    varied = sampler.sample(planar, balance, 64, 4, dataclasses.replace(
        CONFIG, min_perturb_seconds=0.0))
    np.testing.assert_array_equal(fixed.force, varied.force)  # the same pushes, shorter
    assert not np.array_equal(fixed.x, varied.x)
    with pytest.raises(UserError, match="min_perturb_seconds"):
        dataclasses.replace(CONFIG, min_perturb_seconds=0.5).validate()


def _standing_and_falling(planar, balance) -> StartSet:
    qpos, qvel = balance.nominal_state(planar)
    falling = np.array(qvel, np.float32)
    falling[0] = 2.5  # the root moving forward at 2.5 m/s: far past what ankles can stop
    return StartSet(np.stack([qpos, qpos]).astype(np.float32),
                    np.stack([qvel, falling]).astype(np.float32), "planar", {"kind": "test"})


def test_unperturbed_samples_label_each_start_state_itself(planar, balance):
    starts = _standing_and_falling(planar, balance)
    batch = sampler.sample(planar, balance, 4, 0, STILL, starts)
    # Sample i starts from state i mod 2, unperturbed: the same features both times.
    np.testing.assert_array_equal(batch.x[0], batch.x[2])
    np.testing.assert_array_equal(batch.x[1], batch.x[3])
    names = feature_names(planar)
    assert batch.x[1, names.index(f"qvel:{planar.dof_names[0]}")] == pytest.approx(2.5)
    assert list(batch.outcome) == [SUCCESS, FAILURE, SUCCESS, FAILURE]


def test_a_start_set_reads_back_and_a_bad_one_is_refused(tmp_path, planar, balance, skeleton):
    starts = _standing_and_falling(planar, balance)
    starts.save(tmp_path / "s.npz")
    back = load_starts(tmp_path / "s.npz", planar)
    np.testing.assert_array_equal(back.qpos, starts.qpos)
    np.testing.assert_array_equal(back.qvel, starts.qvel)
    assert back.source == {"kind": "test"}
    with pytest.raises(UserError, match="for model 'planar', not 'skeleton'"):
        load_starts(tmp_path / "s.npz", skeleton)
    starts._replace(qpos=starts.qpos[:, :5]).save(tmp_path / "narrow.npz")
    with pytest.raises(UserError, match="needs \\(k, 16\\) positions"):
        load_starts(tmp_path / "narrow.npz", planar)
    nan = starts.qvel.copy()
    nan[0, 0] = np.nan
    starts._replace(qvel=nan).save(tmp_path / "nan.npz")
    with pytest.raises(UserError, match="NaN"):
        load_starts(tmp_path / "nan.npz", planar)
    (tmp_path / "junk.npz").write_bytes(b"not a zip")
    with pytest.raises(UserError, match="not a start set"):
        load_starts(tmp_path / "junk.npz", planar)
    # A harvest may hold more states than a sampler takes: it reads back whole for `learn`.
    many = starts._replace(qpos=np.resize(starts.qpos, (5000, starts.qpos.shape[1])),
                           qvel=np.resize(starts.qvel, (5000, starts.qvel.shape[1])))
    many.save(tmp_path / "many.npz")
    with pytest.raises(UserError, match="at most 4096"):
        load_starts(tmp_path / "many.npz", planar)
    assert load_starts(tmp_path / "many.npz", planar, capacity=None).count == 5000


def test_sample_from_a_start_set_of_another_model_exits_2_and_writes_nothing(
        tmp_path, planar, balance, capsys):
    _standing_and_falling(planar, balance).save(tmp_path / "s.npz")
    out = tmp_path / "data"
    code = main(["sample", "--model", "skeleton", "--controller", "balance", "--n", "8",
                 "--starts", str(tmp_path / "s.npz"), "--out", str(out)])
    assert code == 2
    assert "for model 'planar', not 'skeleton'" in capsys.readouterr().err
    assert not out.exists()


@pytest.fixture(scope="module")
def large_push_harvest():
    # Seed 2 draws a large push: balance, then the fall and get-up chain.
    return harvest("planar", [2], offsets=EVALUATION_OFFSETS)


def test_harvest_captures_every_handover_and_its_neighbours(planar, large_push_harvest):
    h = large_push_harvest
    assert h.handovers["fall"] >= 1 and h.handovers["crouch-to-stand"] >= 1
    for name, starts in h.starts.items():
        at_handover = h.offsets[name] == 0.0
        assert at_handover.sum() == h.handovers[name]
        assert starts.count <= len(EVALUATION_OFFSETS) * h.handovers[name]
        assert set(np.round(h.offsets[name], 3)) <= set(EVALUATION_OFFSETS)
        # Under manual pre-conditions the controller won the bid there: its own held.
        controller = make_controller("planar", name)
        margins = evaluate_job.manual_margins(planar, controller, starts)
        assert np.all(margins[at_handover] > 0), name


def test_an_empty_harvest_is_a_user_error():
    empty = Harvest({}, {}, {}, {"fall": 0}, runs=3, balanced=3)
    with pytest.raises(UserError, match="no hand-overs to fall in 3 runs"):
        require_handovers(empty, ["fall"])


def test_learn_harvests_the_voluntary_controllers_where_each_model_can_use_them():
    # The planar robot has the whole stunt; the skeleton only the chair's controllers.
    assert learn_job.voluntary_scenario("planar") == "stunt"
    assert learn_job.voluntary_scenario("skeleton") == "chair"


def test_learn_samples_the_alternates_and_harvests_the_scenarios_that_swap_them_in():
    assert "supine-to-crouch" in learn_job.learnable("skeleton")
    settings = lambda *names: learn_job.LearnSettings("skeleton", names)  # noqa: E731
    assert learn_job.alternate_scenarios(settings("supine-to-crouch")) == ["supine-rise"]
    assert learn_job.alternate_scenarios(settings("kip")) == ["kip"]
    assert learn_job.alternate_scenarios(settings("balance", "fall")) == []
    assert learn_job.alternate_scenarios(learn_job.LearnSettings("planar", ("balance",))) == []


def test_a_scenario_is_harvested_learned_only_once_every_controller_it_runs_is_learned():
    from controllers.registry import controller_names

    repertoire = dict.fromkeys(n for n in controller_names("skeleton") if n != "default")
    assert learn_job._all_learned("skeleton", "chair", repertoire)
    assert not learn_job._all_learned("skeleton", "supine-rise", repertoire)
    assert learn_job._all_learned("skeleton", "supine-rise",
                                  {**repertoire, "supine-to-crouch": None})
    assert not learn_job._all_learned("skeleton", "chair", {"balance": None})


def _constant_precondition(planar, mean, scale) -> LearnedPrecondition:
    """An RBF machine whose margin is about +1 wherever its (tiny) data region reaches."""
    d = len(feature_names(planar))
    return LearnedPrecondition(
        model="planar", model_sha256=planar.xml_sha256, controller="balance",
        feature_names=feature_names(planar), kernel=KernelParams("rbf", 1e-6, 3, 0.0),
        support_vectors=np.zeros((1, d), np.float32), dual_coef=np.ones(1, np.float32),
        intercept=0.0, threshold=0.0, feature_mean=np.asarray(mean, np.float32),
        feature_scale=np.full(d, scale, np.float32), info={})


@pytest.mark.parametrize("outside, balance_wins", [("manual", True), ("no", False)])
def test_outside_its_data_a_learned_only_precondition_says_no(planar, outside, balance_wins):
    from controllers import poses

    far = np.full(len(feature_names(planar)), 100.0)  # no state of the figure lies there
    pre = _constant_precondition(planar, far, 1e-3)
    controllers = [make_controller("planar", n) for n in ("default", "balance")]
    supervisor = Supervisor(planar, controllers, {"balance": pre},
                            SupervisorConfig(outside_data=outside))
    supervisor.reset(*poses.standing_state(planar))
    for _ in range(20):
        supervisor.step()
    assert (supervisor.names[supervisor.active] == "balance") == balance_wins
    if not balance_wins:
        assert supervisor.margins[1] == -1.0
        assert supervisor.manual_margins[1] > 0  # the manual one would have said yes


def test_inside_its_data_the_learned_margin_decides(planar):
    from controllers import poses
    from mjx_compose import physics, sensors

    qpos, qvel = poses.standing_state(planar)
    data = physics.make_data(planar, qpos, qvel)
    x = np.asarray(mjx_compose.features.features(planar, data, sensors.read(planar, data)))
    pre = _constant_precondition(planar, x, 1.0)
    pre = dataclasses.replace(pre, intercept=-3.0)  # margin about -2 everywhere: never
    supervisor = Supervisor(planar, [make_controller("planar", n) for n in ("default", "balance")],
                            {"balance": pre}, SupervisorConfig(outside_data="no"))
    supervisor.reset(qpos, qvel)
    for _ in range(20):
        supervisor.step()
    assert supervisor.names[supervisor.active] == "default"
    assert supervisor.margins[1] == pytest.approx(-2.0, abs=0.05)


def _refused_everywhere(planar, scene, names):
    """A supervisor (and its controllers) in which the last of `names` has a learned
    pre-condition that says no everywhere, and the others manual ones."""
    never = dataclasses.replace(_constant_precondition(
        planar, np.zeros(len(feature_names(planar))), 1e6), controller=names[-1],
        intercept=-3.0)
    controllers = [make_controller("planar", n) for n in names]
    return Supervisor(scene, controllers, {names[-1]: never},
                      SupervisorConfig(outside_data="manual")), controllers


@pytest.mark.slow
def test_a_hold_the_next_controller_refuses_is_captured_for_it_and_it_rises_from_there(planar):
    # kneel-to-crouch reaches its squat and holds it (it sustains) while crouch-to-stand's
    # learned pre-condition says no everywhere: the hold's states are what it missed.
    from mjx_compose.app.harvest import HOLD_LIMIT, HandoverCapture

    names = ["default", "kneel-to-crouch", "crouch-to-stand"]
    supervisor, controllers = _refused_everywhere(planar, planar, names)
    kneel = controllers[1]
    supervisor.reset(*kneel.nominal_state(planar))
    capture = HandoverCapture(names, planar.dt, (0.0,), hold_for=names)  # default: never
    capture.begin(supervisor)
    for _ in range(int(round(3.0 / planar.dt))):
        supervisor.step()
        capture(supervisor)
    assert supervisor.names[supervisor.active] == "kneel-to-crouch"
    rows = capture.take()
    held = rows["crouch-to-stand"]
    assert 5 <= len(held) <= HOLD_LIMIT and capture.holds["crouch-to-stand"] == len(held)
    assert all(np.isnan(offset) for _, _, offset, _ in held)
    assert [offset for _, _, offset, _ in rows["kneel-to-crouch"]] == [0.0]  # its hand-over
    _assert_missed(planar, make_controller("planar", "crouch-to-stand"), held)


def _assert_missed(scene, controller, captured) -> None:
    """Every captured state is one where `controller`'s manual pre-conditions hold, and
    alone (MuJoCo C) it succeeds from the last of them."""
    starts = StartSet(np.array([q for q, *_ in captured], np.float32),
                      np.array([v for _, v, *_ in captured], np.float32), "planar", {})
    assert np.all(evaluate_job.manual_margins(scene, controller, starts) > 0)
    qpos, qvel, _, _ = captured[-1]
    assert evaluate_job.label_on_mujoco(scene, controller, qpos, qvel,
                                        evaluate_job.labelling_config()) == SUCCESS


def test_learn_and_evaluate_refuse_bad_input_before_any_work(tmp_path, capsys, planar):
    out = tmp_path / "learned"
    _constant_precondition(planar, np.zeros(len(feature_names(planar))), 1.0).save(
        tmp_path / "some" / "balance")
    cases = [
        (["run", "--scenario", "push-recovery", "--preconditions", str(tmp_path / "some"),
          "--learned-only"], "has none for crouch-to-stand, double-stance-to-crouch"),
        (["learn", "--model", "nope", "--out", str(out)], "unknown model 'nope'"),
        (["learn", "--model", "planar", "--controllers", "default", "--out", str(out)],
         "unknown controller 'default' for model 'planar'; learnable: balance"),
        (["learn", "--model", "planar", "--runs", "0", "--out", str(out)], "at least 1"),
        (["learn", "--model", "planar", "--stunt-runs", "-1", "--out", str(out)], "at least 0"),
        (["evaluate", "--preconditions", str(tmp_path / "none")], "--preconditions"),
        (["evaluate", "--preconditions", str(tmp_path / "some"), "--scenario", "walk"],
         "unknown --scenario 'walk'; known: push-recovery, stunt"),
        (["evaluate", "--preconditions", str(tmp_path), "--runs", "5"],
         "no learned pre-conditions inside"),
        (["evaluate", "--preconditions", str(tmp_path / "some"), "--controllers", "walk,nope"],
         "unknown controller 'nope' for --controllers; known: balance"),
        (["run", "--scenario", "push-recovery", "--learned-only"],
         "--learned-only needs --preconditions"),
        (["run", "--controller", "balance", "--learned-only"], "--learned-only needs --scenario"),
    ]
    for argv, message in cases:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1, (argv, err)
    assert not out.exists()


def _tiny_settings(**changes) -> learn_job.LearnSettings:
    config = dataclasses.replace(learn_job.default_sampler_config(), chunk_size=64,
                                 time_limit=2.0)
    settings = learn_job.LearnSettings("planar", ("balance",), rounds=2, runs=3, stunt_runs=1,
                                       n=64, sampler=config.to_dict())
    return dataclasses.replace(settings, **changes)


def test_a_rerun_may_add_rounds_but_not_drop_them_or_change_anything_else(tmp_path):
    out = tmp_path / "learned"
    learn_job._claim_folder(out, _tiny_settings(), overwrite=False)
    learn_job._claim_folder(out, _tiny_settings(rounds=3), overwrite=False)  # adds one
    assert json.loads((out / "learn.json").read_text())["rounds"] == 3
    with pytest.raises(UserError, match="holds 3 rounds; --rounds may only grow"):
        learn_job._claim_folder(out, _tiny_settings(rounds=2), overwrite=False)
    with pytest.raises(UserError, match="a different n;"):
        learn_job._claim_folder(out, _tiny_settings(rounds=4, n=96), overwrite=False)
    assert json.loads((out / "learn.json").read_text())["rounds"] == 3


@pytest.mark.slow
def test_learn_resumes_then_evaluate_scores_it_on_unseen_seeds(tmp_path, capsys, monkeypatch):
    out = tmp_path / "learned"
    # As if round 1's samples all ended alike: it samples 64 more, wider (plunge-and-roll's).
    calls = []
    one_class = lambda data: not calls.append(data) and len(calls) == 1  # noqa: E731
    monkeypatch.setattr(learn_job, "_one_class", one_class)
    report = learn_job.run(_tiny_settings(), out, progress=False, say=quiet)
    row = report["controllers"][0]
    assert row["controller"] == "balance" and row["samples"] == 192  # 2 rounds of 64, 64 wider
    assert row["widened_rounds"] == [1]
    assert (out / "round-1" / "data" / f"balance{learn_job.WIDER}" / "meta.json").is_file()
    assert (out / "preconditions" / "balance" / "precondition.json").is_file()
    second = json.loads((out / "round-2" / "harvest.json").read_text())
    runs = second["scenarios"]
    assert runs["push-recovery"]["runs"] == 3 and runs["push-recovery"]["handovers"]["balance"] >= 3
    # The stunt hands balance the figure after the walk and the get-ups too.
    assert runs["stunt"]["runs"] == 1 and runs["stunt"]["handovers"]["balance"] >= 2
    data = out / "round-2" / "data" / "balance"
    meta = json.loads((data / "meta.json").read_text())
    source = meta["starts"]["source"]  # its own hand-overs, the others' and its nominal state
    assert source["kind"] == "learn" and set(source["shares"]) == {"own", "others", "nominal"}

    # A rerun finds every step done; other settings in the same folder are refused.
    stamp = (data / "shard-00000.npz").stat().st_mtime_ns
    trained = out / "round-2" / "preconditions" / "balance" / "precondition.json"
    trained_stamp = trained.stat().st_mtime_ns
    again = learn_job.run(_tiny_settings(), out, progress=False, say=quiet)
    assert (data / "shard-00000.npz").stat().st_mtime_ns == stamp
    assert trained.stat().st_mtime_ns == trained_stamp  # nor trained again
    assert again["controllers"][0]["train_s"] == row["train_s"]
    assert again["controllers"][0]["threshold"] == row["threshold"]
    with pytest.raises(UserError, match="different n"):
        learn_job.run(_tiny_settings(n=96), out, progress=False, say=quiet)

    result = evaluate_job.run(out / "preconditions", runs=2, first_seed=5000, mujoco_check=4,
                              progress=False, say=quiet, chunk_size=64,
                              controllers=["balance"])
    rows = {r["controller"]: r for r in result["rows"]}
    assert set(rows) == {"balance"}  # the others were handed the figure too, not judged
    assert rows["balance"]["states"] >= 2 and "learned" in rows["balance"]
    assert rows["balance"]["mujoco_agreement"]["agreement"] >= 0.75
    text = evaluate_job.table(result)
    assert "| balance |" in text and "seeds 5000-5001" in text


def test_screening_sees_the_start_states_that_labelling_then_runs(planar, balance):
    starts = StartSet.nominal(planar, balance)
    indices = boundary.SCREEN_OFFSET + np.arange(64)
    screened = boundary.screen(planar, balance, indices, CONFIG, 5, starts)
    labelled = boundary.label(planar, balance, indices, CONFIG, 5, starts)
    np.testing.assert_array_equal(screened[labelled.index - boundary.SCREEN_OFFSET], labelled.x)
    assert len(labelled.y) >= 60 and set(np.unique(labelled.y)) == {-1, 1}


@pytest.mark.slow
def test_boundary_focused_samples_land_nearer_the_boundary_than_uniform_ones(planar, balance):
    starts = StartSet.nominal(planar, balance)
    focused, _ = boundary.boundary_focused(planar, balance, 192, CONFIG, 5, starts, first=64,
                                           batch=64, pool=4)
    uniform = boundary.uniform(planar, balance, 192, CONFIG, 5, starts)
    assert len(focused.y) >= 180 and focused.screened == 2 * 4 * 64
    np.testing.assert_array_equal(focused.x[:64], uniform.x[:64])  # the same first samples
    # The fit on those first samples (the one that chose the next round) is far less sure
    # of the samples labelled next than of uniform ones: what was labelled is what it chose.
    decision = boundary.fit(focused.x[:64], focused.y[:64])
    chosen = np.abs(decision(focused.x[64:128]))
    others = np.abs(decision(uniform.x[64:192]))
    assert np.median(chosen) < 0.5 * np.median(others)


@pytest.mark.slow
def test_a_command_the_learned_precondition_keeps_waiting_is_captured_for_its_controller(
        planar):
    # The figure sits down on command and, seated, is asked for sit-to-crouch, whose
    # learned pre-condition says no everywhere: the states the command waited in (while
    # stand-to-sit kept the figure seated) are what it missed.
    from controllers.stand_to_sit import chair_scene
    from mjx_compose.app.harvest import HOLD_LIMIT, HandoverCapture
    from mjx_compose.model import with_scene
    from mjx_compose.supervisor.commands import UserCommand

    names = ["default", "stand-to-sit", "sit-to-crouch"]
    scene = with_scene("planar", chair_scene())
    supervisor, controllers = _refused_everywhere(planar, scene, names)
    rise = controllers[2]
    supervisor.reset(*controllers[1].nominal_state(planar),
                     [UserCommand(0.1, "stand-to-sit"), UserCommand(3.0, "sit-to-crouch")])
    capture = HandoverCapture(names, planar.dt, (0.0,), waits=True)
    capture.begin(supervisor)
    for _ in range(int(round(4.5 / planar.dt))):
        supervisor.step()
        capture(supervisor)
    assert supervisor.names[supervisor.active] == "stand-to-sit"  # still waiting
    waited = capture.take()["sit-to-crouch"]
    assert 5 <= len(waited) <= HOLD_LIMIT and capture.waits["sit-to-crouch"] == len(waited)
    assert all(np.isnan(offset) for _, _, offset, _ in waited)
    _assert_missed(scene, rise, waited)


@pytest.mark.slow
def test_sit_to_crouch_on_a_low_stunt_seat_is_labelled_on_the_low_chair_where_it_rises():
    # Stunt seeds 16 (a seat 0.4035 m high) and 7 (0.4293 m): each hand-over to
    # sit-to-crouch goes to the sampled chair of the nearest height, where it rises as it
    # did in the stunt. On the nominal 0.42 m chair the low seat's state, lifted 1.5 cm
    # so that its feet leave the floor, fails: a label the learned pre-condition must not see.
    from controllers.stand_to_sit import SAMPLED_SEATS
    from mjx_compose.app.harvest import sample_scene_models

    found = harvest("planar", [16, 7], scenario="stunt", offsets=(0.0,))
    rise = make_controller("planar", "sit-to-crouch")
    models = sample_scene_models("planar", rise)
    starts, scenes = found.starts["sit-to-crouch"], found.scenes["sit-to-crouch"]
    seats = {int(s): SAMPLED_SEATS[k] for s, k in zip(found.seeds["sit-to-crouch"], scenes)}
    assert seats == {16: 0.40, 7: 0.43}
    config = evaluate_job.labelling_config()
    for i in range(starts.count):
        assert evaluate_job.label_on_mujoco(models[scenes[i]], rise, starts.qpos[i],
                                            starts.qvel[i], config) == SUCCESS
    low = int(np.flatnonzero(found.seeds["sit-to-crouch"] == 16)[0])
    assert evaluate_job.label_on_mujoco(models[0], rise, starts.qpos[low], starts.qvel[low],
                                        config) == FAILURE


def test_learn_splits_a_chair_controllers_samples_over_the_chairs_its_states_sat_on(planar):
    rise = make_controller("planar", "sit-to-crouch")
    state = rise.nominal_state(planar)
    states = lambda k: StartSet(np.repeat(np.float32(state[0])[None], k, 0),  # noqa: E731
                                np.repeat(np.float32(state[1])[None], k, 0), "planar", {})
    harvested = {"sit-to-crouch@1": states(30), "sit-to-crouch@3": states(10),
                 "stand-to-sit@1": states(5), "balance": states(7)}
    plans = learn_job._scene_plans(planar, rise, harvested, 0, 2048)
    assert [scene for scene, *_ in plans] == [0, 1, 3]  # the nominal chair has its state
    samples = {scene: n for scene, _, _, n in plans}
    assert sum(samples.values()) == 2048 and samples[1] == 3 * samples[3]
    first, second = plans[0][1].source["states"], plans[1][1].source["states"]
    assert first == {"nominal": 1} and second == {"own": 30, "others": 5}
