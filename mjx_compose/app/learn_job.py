"""The `mjx-compose learn` job: a learned pre-condition for every controller of a model,
sampled where the supervisor hands over (docs/design.md, "Learning where the chain hands
over").

Each round harvests hand-over states from push-recovery runs and, on a model with the
voluntary repertoire, from stunt runs (sit, rise, walk, plunge down stairs, get up; on a
model with the chair controllers but not the stunt's, chair runs instead; round
1 under manual pre-conditions, later rounds under the previous round's learned
pre-conditions alone; with the states of holds, where a sustaining controller waited for
the next to bid, and of commands waiting for their controller: `harvest`), samples each
controller from them (plus its nominal state, where it has one) with a short
perturbation, among its own props (`Controller.sample_scenes`), and trains the JAX SVM on
every round's samples so far. The folder:

    OUT/learn.json                     the settings (a rerun with others is refused)
    OUT/round-R/harvest.json           hand-overs and runs of round R
    OUT/round-R/starts/<controller>.npz   (<controller>@K.npz: in its K-th sample scene,
                                       a chair of another height, `Controller.sample_scenes`)
    OUT/round-R/data/<controller>/     a dataset (`mjx-compose inspect`; @K alike)
    OUT/round-R/data/<controller>-wider/  more, where every sample ended alike
    OUT/round-R/preconditions/<controller>/
    OUT/preconditions/<controller>/    the last round's: what `run` and `evaluate` take
    OUT/report.json, OUT/report.md     per controller: samples, base rate, held-out
                                       precision and recall, support vectors, times

Every step is kept when done, so an interrupted `learn` resumes where it stopped, and a
rerun with a larger `--rounds` adds rounds to the ones done (any other change is refused).
"""

from __future__ import annotations

import dataclasses
import functools
import json
import pathlib
import shutil
import time

import numpy as np

from mjx_compose.errors import UserError
from mjx_compose.model import load_model
from mjx_compose.sampler import SamplerConfig, release_samplers
from mjx_compose.starts import START_CAPACITY, StartSet
from mjx_compose.starts import load as load_starts

FORMAT = "mjx-compose-learn/1"


def default_sampler_config() -> SamplerConfig:
    """The perturbation of a hand-over state: short and mild, so that the samples stay
    near the states the chain meets (the nominal-state default pushes for 0.3 s), and of a
    random length from none to 0.1 s: the servos damp the joint velocities a state was
    captured with, and a hand-over happens mid-motion."""
    return SamplerConfig(perturb_seconds=0.1, min_perturb_seconds=0.0, min_force=0.0,
                         max_force=150.0, max_target_offset=0.1)


@dataclasses.dataclass(frozen=True)
class LearnSettings:
    model: str
    controllers: tuple
    rounds: int = 4  # each harvests the holds and waits the previous one's learned ones leave
    runs: int = 100  # push-recovery runs harvested per round
    # stunt (or chair) runs harvested per round (`voluntary_scenario`), and as many runs of
    # each scenario that swaps in an alternate the learn samples (`alternate_scenarios`)
    stunt_runs: int = 40
    first_seed: int = 0  # round R harvests seeds first_seed + (R-1)*runs ...
    n: int = 2048  # samples per controller per round
    seed: int = 0  # sampler seed of round 1 (round R: seed + R - 1)
    kernel: str = "rbf"
    C: float | None = None  # None: C and gamma per controller (`train.select_hyperparameters`)
    target_precision: float = 0.98
    sampler: dict = dataclasses.field(default_factory=lambda: default_sampler_config().to_dict())

    def to_dict(self) -> dict:
        return {"format": FORMAT, **dataclasses.asdict(self),
                "controllers": list(self.controllers)}


def learnable(model_name: str) -> list[str]:
    """Every controller the model has (its alternates too) but `default` (which takes the
    figure when nobody else may)."""
    from controllers.registry import known_names

    return [n for n in known_names(model_name) if n != "default"]


def voluntary_scenario(model_name: str) -> str | None:
    """The scenario `learn` harvests for the model's voluntary controllers: the stunt where
    it has the stunt's controllers, else the chair where it has the chair's, else none."""
    from mjx_compose.app.scenarios import SCENARIO_CONTROLLERS

    known = set(learnable(model_name))
    return next((s for s in ("stunt", "chair") if set(SCENARIO_CONTROLLERS[s]) <= known), None)


def _alternates(model_name: str) -> set[str]:
    from controllers.registry import ALTERNATES

    return set(ALTERNATES[model_name])


def alternate_scenarios(settings: LearnSettings) -> list[str]:
    """The scenarios that swap in an alternate the learn samples (`supine-rise` for
    supine-to-crouch, `kip` for the kip): the only runs that hand the figure to it. (A
    learn of alternates alone harvests no stunt or chair runs.)"""
    from mjx_compose.app.harvest import HARVESTED_SCENARIOS
    from mjx_compose.app.scenarios import scenario_controllers

    wanted = _alternates(settings.model) & set(settings.controllers)
    return [s for s in HARVESTED_SCENARIOS
            if wanted & set(scenario_controllers(settings.model, s))]


def _all_learned(model_name: str, scenario: str, learned: dict | None) -> bool:
    """Whether `learned` covers every controller `scenario` bids with (not `default`)."""
    from controllers.registry import automatic_names
    from mjx_compose.app.scenarios import scenario_controllers, scenario_repertoire

    _, alternates = scenario_repertoire(model_name, scenario)
    needed = {*automatic_names(model_name, alternates),
              *scenario_controllers(model_name, scenario)} - {"default"}
    return set(learned or ()) >= needed


def check_settings(settings: LearnSettings) -> None:
    from learning.kernels import KERNELS

    known = learnable(settings.model)
    unknown = [c for c in settings.controllers if c not in known]
    if unknown:
        raise UserError(f"unknown controller {unknown[0]!r} for model {settings.model!r}; "
                        f"learnable: {', '.join(known)}")
    if not settings.controllers:
        raise UserError("--controllers: give at least one controller")
    if settings.kernel not in KERNELS:
        raise UserError(f"unknown kernel {settings.kernel!r}; known: {', '.join(KERNELS)}")
    for name in ("rounds", "runs", "n"):
        if getattr(settings, name) < 1:
            raise UserError(f"--{name} must be at least 1, got {getattr(settings, name)}")
    if settings.stunt_runs < 0:
        raise UserError(f"--stunt-runs must be at least 0, got {settings.stunt_runs}")
    SamplerConfig(**settings.sampler).validate()


def _claim_folder(out: pathlib.Path, settings: LearnSettings, overwrite: bool) -> None:
    path = out / "learn.json"
    if path.exists() and not overwrite:
        try:
            old = json.loads(path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError):
            raise UserError(f"{path}: malformed; use --overwrite to start over") from None
        changed = [k for k, v in settings.to_dict().items() if old.get(k) != v]
        if changed and changed != ["rounds"]:
            raise UserError(f"{out}: holds a learn run with a different "
                            f"{', '.join(k for k in changed if k != 'rounds')}; use "
                            f"--overwrite or another --out")
        if changed and settings.rounds < old["rounds"]:
            raise UserError(f"{out}: holds {old['rounds']} rounds; --rounds may only grow "
                            f"(use --overwrite or another --out)")
        if changed:  # more rounds: the ones done are kept, the new ones follow them
            path.write_text(json.dumps(settings.to_dict(), indent=2) + "\n")
        return
    if overwrite:
        for part in list(out.glob("round-*")) + [out / "preconditions"]:
            if part.is_dir():
                shutil.rmtree(part)
        for name in ("report.json", "report.md"):
            (out / name).unlink(missing_ok=True)
    out.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(settings.to_dict(), indent=2) + "\n")


def run(settings: LearnSettings, out, overwrite: bool = False, progress: bool = True,
        say=print) -> dict:
    from mjx_compose.app.sample_job import FolderLock

    check_settings(settings)
    out = pathlib.Path(out)
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out}: exists and is not a folder")
    with FolderLock(out):
        _claim_folder(out, settings, overwrite)
        start = time.perf_counter()
        rows = {c: {"controller": c, "sample_s": 0.0, "harvested_states": 0}
                for c in settings.controllers}
        own_groups = {c: {} for c in settings.controllers}  # per dataset: each start's group
        for r in range(1, settings.rounds + 1):
            _round(settings, out, r, rows, own_groups, progress, say)
        final = out / "preconditions"
        last = out / f"round-{settings.rounds}" / "preconditions"
        if final.exists():
            shutil.rmtree(final)
        shutil.copytree(last, final)
        harvest_s = sum(json.loads((out / f"round-{r}" / "harvest.json").read_text()).get(
            "wall_s", 0.0) for r in range(1, settings.rounds + 1))
        report = {"format": FORMAT, "model": settings.model, "out": str(out),
                  "preconditions": str(final), "settings": settings.to_dict(),
                  "wall_s": round(time.perf_counter() - start, 1),
                  # The whole job's work, whichever runs did it (a resumed run redoes little):
                  "harvest_s": round(harvest_s, 1), "total_s": round(harvest_s + sum(
                      r["sample_s"] + r["train_s"] for r in rows.values()), 1),
                  "controllers": list(rows.values())}
        (out / "report.json").write_text(json.dumps(report, indent=2) + "\n")
        (out / "report.md").write_text(report_table(report) + "\n")
        return report


def _round(settings: LearnSettings, out: pathlib.Path, r: int, rows: dict, own_groups: dict,
           progress, say):
    from controllers import make_controller
    from learning import train

    model = load_model(settings.model)
    folder = out / f"round-{r}"
    starts = _harvested(settings, out, r, progress, say)
    config = SamplerConfig(**settings.sampler)
    for k, name in enumerate(settings.controllers, 1):
        controller = make_controller(settings.model, name)
        row = rows[name]
        plans = _scene_plans(model, controller, starts, settings.seed + r - 1, settings.n)
        if not plans:
            raise UserError(f"round {r}: no hand-overs to {name} and it has no nominal state; "
                            f"nothing to sample it from (more --runs)")
        row["harvested_states"] += sum(s.count for key, s in starts.items()
                                       if split_key(key)[0] == name)
        for scene, chosen, groups, n in plans:
            key = start_key(name, scene)
            say(f"round {r}/{settings.rounds} [{k}/{len(settings.controllers)}] {key}: "
                f"{n} samples from " + ", ".join(
                    f"{count} {group}" for group, count in chosen.source["states"].items())
                + " states" + _scene_words(controller, scene))
            _sample_into(settings, controller, scene, chosen, n, r, folder / "data" / key,
                         config, row, progress)
            own_groups[name][str(folder / "data" / key)] = groups  # and its wider samples
        if _one_class(_datasets(out, name, r)):
            say(f"  (almost) every {name} sample ended alike: {settings.n} more with the "
                f"nominal-state perturbation (0.3 s, up to 250 N)")
            for scene, chosen, groups, n in plans:
                key = start_key(name, scene)
                _sample_into(settings, controller, scene, chosen, n, r,
                             folder / "data" / f"{key}{WIDER}", wider_config(config), row,
                             progress)
            row["widened_rounds"] = row.get("widened_rounds", []) + [r]
        release_samplers()
        data = _datasets(out, name, r)
        own = np.concatenate([_from_own_handover(
            path, own_groups[name][str(path).removesuffix(WIDER)]) for _, path in data])
        data = [path for _, path in data]
        result = _trained(folder / "preconditions" / name, data)
        if result is None and _one_class(_datasets(out, name, r)):
            say(f"  (almost) every {name} sample still ended alike: its pre-condition says so "
                f"wherever its data reach")
            result = train.train_constant(data, folder / "preconditions" / name,
                                          seed=settings.seed)
        if result is None:
            result = train.train(data, folder / "preconditions" / name, kernel=settings.kernel,
                                 C=settings.C, target_precision=settings.target_precision,
                                 seed=settings.seed, threshold_on=own)
        row.update(samples=result["n_samples"], base_rate=result["base_rate"],
                   precision=result["validation"]["precision"],
                   recall=result["validation"]["recall"],
                   threshold=round(result["validation"]["threshold"], 4),
                   threshold_on=result["threshold_on"],
                   own_precision=result["validation_marked"]["precision"],
                   own_recall=result["validation_marked"]["recall"],
                   n_validation=result["n_validation"], support_vectors=result["n_support"],
                   C=result["C"], gamma=float(result["gamma"]),
                   train_s=round(result["train_seconds"]
                                 + result.get("search", {}).get("seconds", 0.0), 1))


def _sample_into(settings: LearnSettings, controller, scene: int, starts: StartSet, n: int,
                 r: int, folder: pathlib.Path, config: SamplerConfig, row: dict,
                 progress) -> None:
    from mjx_compose.app import sample_job

    sample_job.run(settings.model, controller.name, n, settings.seed + r - 1, folder, config,
                   progress=progress, starts=starts, scene=controller.sample_scenes()[scene])
    meta = json.loads((folder / "meta.json").read_text())
    row["sample_s"] = round(row["sample_s"] + meta.get("wall_s", 0.0), 1)  # when sampled


def _scene_words(controller, scene: int) -> str:
    scenes = controller.sample_scenes()
    if len(scenes) == 1:
        return ""
    where = f"its sample scene {scene + 1} of {len(scenes)}"
    if scenes[scene] is None or not scenes[scene].boxes:
        return f" ({where}: the flat floor)"
    anchor = scenes[scene].boxes[0]  # its first prop: a chair's seat
    return f" ({where}: {anchor.name} top {anchor.z1:.2f} m)"


def start_key(name: str, scene: int) -> str:
    """The name of a controller's start set (and dataset) in its `scene`-th sample scene:
    the controller's own name in its first."""
    return name if scene == 0 else f"{name}@{scene}"


def split_key(key: str) -> tuple[str, int]:
    name, _, scene = key.partition("@")
    return name, int(scene or 0)


def _trained(folder: pathlib.Path, data: list) -> dict | None:
    """What `train.train` returned for `data` when it saved the pre-condition in `folder`
    (a resumed `learn`: training is deterministic, so it is not redone), else None."""
    from learning import precondition

    if not (folder / "precondition.json").is_file():
        return None
    try:
        pre = precondition.load(folder)
    except UserError:
        return None
    metas = [json.loads((path / "meta.json").read_text()) for path in data]
    labelled = sum(m["n_success"] + m["n_failure"] for m in metas)
    info = pre.info
    if info.get("dataset") != [str(path) for path in data] or info.get("n_samples") != labelled:
        return None
    constant = info.get("backend") == "constant"
    return {**info, "n_support": 0 if constant else int(len(pre.support_vectors))}


WIDER = "-wider"  # the folder suffix of a round's samples under `wider_config`


def wider_config(config: SamplerConfig) -> SamplerConfig:
    """The nominal-state perturbation (`sampler.default_config`) with `config`'s time
    limit, settle time and chunks: for a controller whose every sample from its hand-over
    states ended alike (plunge-and-roll lands on its back whatever the mild push), where a
    classifier has nothing to separate."""
    from mjx_compose.sampler import default_config

    return dataclasses.replace(default_config(), time_limit=config.time_limit,
                               settle_seconds=config.settle_seconds,
                               chunk_size=config.chunk_size)


def _datasets(out: pathlib.Path, name: str, r: int) -> list:
    """(round, folder) of every dataset of `name` sampled in rounds 1-r (each round: its
    scenes in order, each with its wider samples after it)."""
    found = []
    for q in range(1, r + 1):
        data = out / f"round-{q}" / "data"
        keys = sorted({split_key(p.name.removesuffix(WIDER)) for p in data.glob(f"{name}*")
                       if split_key(p.name.removesuffix(WIDER))[0] == name},
                      key=lambda item: item[1])
        for _, scene in keys:
            for suffix in ("", WIDER):
                path = data / f"{start_key(name, scene)}{suffix}"
                if (path / "meta.json").exists():
                    found.append((q, path))
    return found


def _one_class(data: list) -> bool:
    """Whether too few samples of one class (`train.MIN_CLASS`) ended otherwise to train on."""
    from learning import train

    metas = [json.loads((path / "meta.json").read_text()) for _, path in data]
    return min(sum(m["n_success"] for m in metas),
               sum(m["n_failure"] for m in metas)) < train.MIN_CLASS


# Shares of a controller's start set: its own hand-over states, the other controllers'
# (where the supervisor also asks it, and where it mostly fails), its nominal state.
START_SHARES = {"own": 0.5, "others": 0.25, "nominal": 0.25}


def _from_own_handover(folder: pathlib.Path, tags) -> "np.ndarray":
    """Per labelled sample of a `learn` dataset (in `dataset.load` order): whether it
    started from one of its controller's own hand-over states."""
    from mjx_compose import dataset
    from mjx_compose.sampler import DIVERGED

    meta = dataset.read_meta(folder)
    shards = [dataset.read_shard(folder, i, len(meta["feature_names"]))
              for i in range(meta["n_shards"])]
    index = np.concatenate([b.index for b in shards])
    kept = np.concatenate([b.outcome for b in shards]) != DIVERGED
    return (tags[index % len(tags)] == "own")[kept]


@functools.cache
def _scene_of(model_name: str, key: str):
    """The scene the start set `key` (`start_key`) is sampled in."""
    from controllers import make_controller

    name, scene = split_key(key)
    return make_controller(model_name, name).sample_scenes()[scene]


def _start_set(model, controller, harvested: dict, seed: int, scene: int = 0
               ) -> StartSet | None:
    return _start_rows(model, controller, harvested, seed, scene)[0]


def _start_rows(model, controller, harvested: dict, seed: int, scene: int = 0):
    """(start set, the group of each of its rows): `START_CAPACITY` start states for
    `controller` in its `scene`-th sample scene: its own hand-over states there, the other
    controllers' that are sampled among the same props, and (its first scene) its nominal
    state, in `START_SHARES` (renormalized over the groups it has), each group's states
    cycled to fill its share, in an order shuffled by `seed` so that any number of samples
    keeps the shares."""
    groups = {}
    own = harvested.get(start_key(controller.name, scene))
    if own is not None:
        groups["own"] = own
    props = controller.sample_scenes()[scene]
    others = [s for key, s in sorted(harvested.items()) if split_key(key)[0] != controller.name
              and _scene_of(model.name, key) == props]
    if others:
        groups["others"] = functools.reduce(StartSet.joined, others)
    if scene == 0 and controller.nominal_state(model) is not None:
        groups["nominal"] = StartSet.nominal(model, controller)
    if not groups or set(groups) == {"others"}:
        return None, None
    total = sum(START_SHARES[g] for g in groups)
    rng = np.random.default_rng(seed)
    qpos, qvel, tags, counts = [], [], [], {}
    for name, group in groups.items():
        rows = int(round(START_CAPACITY * START_SHARES[name] / total))
        pick = np.resize(rng.permutation(group.count), rows)
        qpos.append(group.qpos[pick])
        qvel.append(group.qvel[pick])
        tags.append(np.full(rows, name))
        counts[name] = int(group.count)
    order = rng.permutation(sum(len(q) for q in qpos))[:START_CAPACITY]
    starts = StartSet(np.concatenate(qpos)[order], np.concatenate(qvel)[order], model.name,
                      {"kind": "learn", "controller": controller.name, "states": counts,
                       "shares": {g: START_SHARES[g] / total for g in groups}})
    return starts, np.concatenate(tags)[order]


def _scene_plans(model, controller, harvested: dict, seed: int, n: int) -> list:
    """(scene, start set, groups, samples) for each of `controller`'s sample scenes that
    has states to sample from: `n` samples split over them in proportion to the harvested
    states in each, the nominal state (first scene) counting as a third of them all."""
    plans, weights = [], []
    total = sum(s.count for key, s in harvested.items() if split_key(key)[0] == controller.name)
    for scene in range(len(controller.sample_scenes())):
        chosen, groups = _start_rows(model, controller, harvested, seed, scene)
        if chosen is None:
            continue
        own = chosen.source["states"].get("own", 0)
        nominal = "nominal" in chosen.source["states"]
        plans.append((scene, chosen, groups))
        weights.append(own + (max(total, 1) / 3 if nominal else 0))
    if len(plans) == 1:
        return [(*plans[0], n)]
    counts = np.floor(n * np.asarray(weights) / sum(weights)).astype(int)
    counts[np.argmax(weights)] += n - counts.sum()
    return [(*plan, int(c)) for plan, c in zip(plans, counts) if c > 0]


def _harvested(settings: LearnSettings, out: pathlib.Path, r: int, progress, say) -> dict:
    """Round `r`'s hand-over states per controller, harvested once and kept on disk: from
    push-recovery runs and, where the model has the stunt's controllers, stunt runs."""
    from mjx_compose.app.harvest import TRAINING_OFFSETS, harvest
    from mjx_compose.app.scenarios import load_preconditions

    folder = out / f"round-{r}"
    summary = folder / "harvest.json"
    model = load_model(settings.model)
    if summary.exists():
        meta = json.loads(summary.read_text())
        return {key: load_starts(folder / "starts" / f"{key}.npz", model, capacity=None)
                for key in meta.get("start_sets", meta.get("controllers_with_states"))}
    learned = None
    if r > 1:
        from controllers.registry import known_names

        learned = load_preconditions(model, out / f"round-{r - 1}" / "preconditions",
                                     known_names(settings.model))
    plans = [("push-recovery", settings.runs, settings.first_seed, "no")]
    voluntary = voluntary_scenario(settings.model)
    alternates = alternate_scenarios(settings)
    only_alternates = alternates and set(settings.controllers) <= _alternates(settings.model)
    scenarios = ([voluntary] if voluntary and not only_alternates else []) + alternates
    # Alone only with every controller the scenario runs learned.
    plans += [(scenario, settings.stunt_runs, settings.first_seed,
               "no" if _all_learned(settings.model, scenario, learned) else "manual")
              for scenario in scenarios if settings.stunt_runs]
    began = time.perf_counter()
    parts, runs = [], {}
    for scenario, count, first, outside in plans:
        seeds = range(first + (r - 1) * count, first + r * count)
        outside = "manual" if learned is None else outside
        say(f"round {r}/{settings.rounds}: harvesting hand-overs from {count} {scenario} "
            f"runs (seeds {seeds[0]}-{seeds[-1]}, " + {
                "manual": "manual pre-conditions" if learned is None
                else "learned pre-conditions, manual outside their data",
                "no": "learned pre-conditions only"}[outside] + ")")
        result = harvest(settings.model, seeds, learned, outside, TRAINING_OFFSETS,
                         progress=progress, label=f"round {r}: {scenario}", scenario=scenario,
                         holds=True)
        say(f"  {result.balanced}/{result.runs} runs " + ("completed the stunt" if scenario ==
            "stunt" else "ended balanced") + "; hand-overs: "
            + ", ".join(f"{n} {c}" for n, c in result.handovers.items() if c)
            + ("; held states: " + ", ".join(f"{n} {c}" for n, c in result.holds.items())
               if result.holds else "")
            + ("; states of waiting commands: " + ", ".join(
                f"{n} {c}" for n, c in result.waits.items()) if result.waits else ""))
        parts.append(result)
        runs[scenario] = {"runs": result.runs, "balanced": result.balanced,
                          "handovers": result.handovers, "dropped": result.dropped,
                          "held_states": result.holds, "waited_states": result.waits}
    starts = {}
    for result in parts:
        for key, part in _by_scene(result).items():
            starts[key] = part if key not in starts else starts[key].joined(part)
    for key, part in starts.items():
        part.save(folder / "starts" / f"{key}.npz")
    folder.mkdir(parents=True, exist_ok=True)
    summary.write_text(json.dumps({
        "runs": sum(p.runs for p in parts), "scenarios": runs,
        "wall_s": round(time.perf_counter() - began, 1),
        "start_sets": sorted(starts),
        "states": {n: s.count for n, s in starts.items()}}, indent=2) + "\n")
    return starts


def _by_scene(result) -> dict:
    """A harvest's start sets, split by the sample scene of each state (`start_key`)."""
    found = {}
    for name, part in result.starts.items():
        scene = result.scenes.get(name, np.zeros(part.count, np.int64))
        for k in np.unique(scene):
            rows = scene == k
            found[start_key(name, int(k))] = part._replace(qpos=part.qpos[rows],
                                                           qvel=part.qvel[rows])
    return found


def _hyper(row: dict) -> str:
    if "C" not in row:
        return "-"
    return "constant" if row["C"] is None else f"{row['C']:g}, {row['gamma']:.3g}"


def report_table(report: dict) -> str:
    """Held-out: a quarter of each controller's samples; "own": those of them that started
    from its own hand-over states, where the threshold is chosen when they are enough."""
    def pr(p, r):
        return "-" if p is None or p != p else f"{p:.3f} / {r:.3f}"

    lines = ["| controller | samples | base rate | held-out precision / recall | own hand-over "
             "starts | C, gamma | support vectors | sampling s | training s |",
             "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for row in report["controllers"]:
        own = pr(row.get("own_precision"), row.get("own_recall")) \
            if row.get("threshold_on", "").endswith("marked held-out samples") else "too few"
        lines.append(f"| {row['controller']} | {row['samples']} | {row['base_rate']:.2f} | "
                     f"{pr(row['precision'], row['recall'])} | {own} | "
                     f"{_hyper(row)} | {row['support_vectors']} | {row['sample_s']:.0f} | "
                     f"{row['train_s']:.1f} |")
    return "\n".join(lines)
