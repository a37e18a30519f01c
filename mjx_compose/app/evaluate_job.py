"""The `mjx-compose evaluate` job: learned pre-conditions judged on the states the
supervisor really hands over in.

Push-recovery or stunt runs (seeds the caller keeps apart from harvesting and training)
are run under a supervisor; at every hand-over to a controller, and 50/100/200 ms before
and after it, the state is captured (`harvest.EVALUATION_OFFSETS`). Each state is labelled
by running that controller alone from it, among its own props (the sample scene that
fits the run's props best), with exactly the sampler's
rule (post-conditions held `settle_seconds`: success; expected performance failed, or
`time_limit`: failure), in batches on MJX; a subset is labelled again on MuJoCo C and the
agreement reported. Then the manual pre-condition (`pre > 0`) and the learned one (inside
its data and margin > 0, as a learned-only supervisor reads it) are scored against the
labels.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence

import jax
import numpy as np

from mjx_compose.errors import UserError
from mjx_compose.model import Model, load_model
from mjx_compose.sampler import (DIVERGED, FAILURE, SUCCESS, SamplerConfig, effective_config,
                                 release_samplers, sampler_for)
from mjx_compose.starts import START_CAPACITY, StartSet

CHAINS = ("manual", "learned-only")


def labelling_config(chunk_size: int = 2048) -> SamplerConfig:
    """The sampler's rule with no perturbation: the state itself is labelled."""
    return SamplerConfig(perturb_seconds=0.0, min_force=0.0, max_force=0.0,
                         max_target_offset=0.0, chunk_size=chunk_size)


def label_on_mjx(model: Model, controller, starts: StartSet, config: SamplerConfig):
    """(features (k, d), outcome (k,)) of running `controller` from each state."""
    sampler = sampler_for(model, controller, config.chunk_size)
    xs, outcomes = [], []
    for lo in range(0, starts.count, START_CAPACITY):
        part = starts._replace(qpos=starts.qpos[lo:lo + START_CAPACITY],
                               qvel=starts.qvel[lo:lo + START_CAPACITY])
        for c in range(0, part.count, config.chunk_size):
            batch = sampler.run(np.arange(c, min(c + config.chunk_size, part.count)), config, 0,
                                part)
            xs.append(batch.x)
            outcomes.append(batch.outcome)
    return np.concatenate(xs), np.concatenate(outcomes)


def label_on_mujoco(model: Model, controller, qpos, qvel, config: SamplerConfig) -> int:
    """The same label from MuJoCo C physics: the supervisor's tick with only `controller`
    active (its `post` and `expected` as the tick computes them)."""
    from mjx_compose.supervisor.commands import STOP, UserCommand

    supervisor = _solo_supervisor(model, controller)
    stop = () if controller.stop_after is None else (UserCommand(controller.stop_after, STOP),)
    supervisor.reset(qpos, qvel, stop, only=controller.name, record_window=64)
    layout = supervisor.layout
    config = effective_config(controller, config)
    settled, settle = 0, max(int(round(config.settle_seconds / model.dt)), 1)
    for _ in range(int(round(config.time_limit / model.dt))):
        supervisor.step()
        if supervisor.diverged:
            return DIVERGED
        tick = supervisor.record.ticks[-1]
        settled = settled + 1 if tick[layout["done"].start] > 0.5 else 0
        if settled >= settle:
            return SUCCESS
        if tick[layout["ok"].start] < 0.5:
            return FAILURE
    return FAILURE


@functools.cache
def _solo_supervisor(model: Model, controller):
    from controllers import make_controller
    from mjx_compose.supervisor import Supervisor

    return Supervisor(model, [make_controller(model.name, "default"), controller])


@functools.cache
def _manual_margin_fn(model: Model, controller):
    from mjx_compose import physics, sensors

    def margin(qpos, qvel):
        data = physics.make_data(model, qpos, qvel)
        return controller.pre(sensors.read(model, data), physics.state_of(data))

    return jax.jit(jax.vmap(margin))


def manual_margins(model: Model, controller, starts: StartSet) -> np.ndarray:
    return np.asarray(_manual_margin_fn(model, controller)(starts.qpos, starts.qvel))


def scores(says_yes: np.ndarray, success: np.ndarray) -> dict:
    tp = int(np.sum(says_yes & success))
    predicted, positives = int(says_yes.sum()), int(success.sum())
    return {"precision": tp / predicted if predicted else None,
            "recall": tp / positives if positives else None, "says_yes": predicted}


def auc(values: np.ndarray, success: np.ndarray) -> float | None:
    from sklearn.metrics import roc_auc_score

    if success.all() or not success.any():
        return None
    return float(roc_auc_score(success, values))


def run(preconditions, runs: int, first_seed: int, chain: str = "manual",
        mujoco_check: int = 100, model_name: str | None = None, progress: bool = True,
        say=print, chunk_size: int = 2048, scenario: str = "push-recovery",
        controllers: Sequence[str] | None = None) -> dict:
    """Judges pre-conditions on the hand-over states of `runs` scenario runs: every
    controller handed the figure, or only `controllers`."""
    from controllers import make_controller
    from controllers.registry import known_names
    from mjx_compose.app.harvest import (EVALUATION_OFFSETS, HARVESTED_SCENARIOS, harvest,
                                         require_handovers, sample_scene_models)
    from mjx_compose.app.scenarios import load_preconditions, scenario_repertoire

    if chain not in CHAINS:
        raise UserError(f"unknown --chain {chain!r}; known: {', '.join(CHAINS)}")
    if runs < 1:
        raise UserError(f"--runs must be at least 1, got {runs}")
    if scenario not in HARVESTED_SCENARIOS:
        raise UserError(f"unknown --scenario {scenario!r}; known: "
                        f"{', '.join(HARVESTED_SCENARIOS)}")
    model_name = model_name or _model_of(preconditions)
    model = load_model(model_name)
    names, _ = scenario_repertoire(model_name, scenario)
    judged = [n for n in names if n != "default"] if controllers is None else list(controllers)
    unknown = [n for n in judged if n not in names or n == "default"]
    if unknown:
        raise UserError(f"unknown controller {unknown[0]!r} for --controllers; known: "
                        f"{', '.join(n for n in names if n != 'default')}")
    learned = load_preconditions(model, preconditions, known_names(model_name))
    learned = {n: pre for n, pre in learned.items() if n in names}
    seeds = list(range(first_seed, first_seed + runs))
    say(f"harvesting hand-overs from {runs} {scenario} runs (seeds {seeds[0]}-{seeds[-1]}, "
        f"{chain} pre-conditions)")
    result = harvest(model_name, seeds, None if chain == "manual" else learned,
                     "manual" if chain == "manual" else "no", EVALUATION_OFFSETS,
                     progress=progress, label="evaluating: harvesting", scenario=scenario)
    require_handovers(result, judged)
    config = labelling_config(chunk_size)
    rows = []
    for name in sorted(set(result.starts) & set(judged)):
        controller, starts = make_controller(model_name, name), result.starts[name]
        models = sample_scene_models(model_name, controller)
        scenes = result.scenes.get(name, np.zeros(starts.count, np.int64))
        x, outcome, manual = _labelled(models, controller, starts, scenes, config)
        kept = outcome != DIVERGED
        success = outcome[kept] == SUCCESS
        manual = manual[kept]
        row = {"controller": name, "handovers": result.handovers[name],
               "states": int(kept.sum()), "successes": int(success.sum()),
               "diverged": int((~kept).sum()), "manual": scores(manual > 0, success),
               "manual_auc": auc(manual, success)}
        if name in learned:
            pre = learned[name]
            margin = pre.margin(x[kept])
            z = (x[kept] - pre.feature_mean) / pre.feature_scale
            inside = np.all(np.abs(z) < model_domain_limit(), axis=1)
            row["learned"] = scores(inside & (margin > 0), success)
            # Outside its data a learned pre-condition says no: rank those states lowest.
            row["learned_auc"] = auc(np.where(inside, margin, margin.min() - 1.0), success)
            row["inside_share"] = round(float(inside.mean()), 4)
        row["mujoco_agreement"] = _agreement(models, scenes, controller, starts, outcome,
                                             mujoco_check, config)
        release_samplers()
        rows.append(row)
    return {"model": model_name, "scenario": scenario, "preconditions": str(preconditions),
            "chain": chain,
            "runs": runs, "seeds": [seeds[0], seeds[-1]], "balanced": result.balanced,
            "offsets_s": list(EVALUATION_OFFSETS), "rows": rows}


def model_domain_limit() -> float:
    from mjx_compose.supervisor.config import default_config

    return default_config().domain_limit


def _labelled(models, controller, starts: StartSet, scenes, config):
    """(features, outcome, manual margin) of each state, labelled in its sample scene
    (`scenes[i]` indexes `models`)."""
    parts = []
    for k in np.unique(scenes):
        rows = np.flatnonzero(scenes == k)
        part = starts._replace(qpos=starts.qpos[rows], qvel=starts.qvel[rows])
        parts.append((rows, *label_on_mjx(models[k], controller, part, config),
                      manual_margins(models[k], controller, part)))
    order = np.argsort(np.concatenate([rows for rows, *_ in parts]), kind="stable")
    return tuple(np.concatenate([p[i] for p in parts])[order] for i in (1, 2, 3))


def _agreement(models, scenes, controller, starts: StartSet, outcome, count: int, config
               ) -> dict | None:
    """Labels of the first `count` states (spread over the set) again on MuJoCo C."""
    if count <= 0:
        return None
    picked = np.unique(np.linspace(0, starts.count - 1, min(count, starts.count)).astype(int))
    again = np.array([label_on_mujoco(models[scenes[i]], controller, starts.qpos[i],
                                      starts.qvel[i], config) for i in picked])
    same = (again == SUCCESS) == (outcome[picked] == SUCCESS)
    return {"states": int(len(picked)), "agreement": round(float(same.mean()), 4)}


def _model_of(folder) -> str:
    import json
    import pathlib

    from mjx_compose.app.scenarios import precondition_folders

    folder = pathlib.Path(precondition_folders(folder)[0])
    if not folder.is_dir():
        raise UserError(f"--preconditions {folder}: not a folder")
    for path in [folder / "precondition.json", *sorted(folder.glob("*/precondition.json"))]:
        if path.exists():
            try:
                return str(json.loads(path.read_text())["model"])
            except (json.JSONDecodeError, UnicodeDecodeError, KeyError, TypeError):
                raise UserError(f"{path}: malformed pre-condition") from None
    raise UserError(f"--preconditions {folder}: no learned pre-conditions inside")


def _agreement_text(agreement) -> str:
    return "-" if agreement is None else \
        f"{agreement['agreement']:.2f} of {agreement['states']}"


def table(result: dict) -> str:
    def pr(s):
        p = "-" if s["precision"] is None else f"{s['precision']:.2f}"
        r = "-" if s["recall"] is None else f"{s['recall']:.2f}"
        return f"{p} / {r}"

    def num(v):
        return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.2f}"

    lines = [f"{result['model']}: {result['runs']} {result.get('scenario', 'push-recovery')} "
             f"runs (seeds "
             f"{result['seeds'][0]}-{result['seeds'][1]}, {result['chain']} pre-conditions, "
             f"{result['balanced']} ended balanced); states at each hand-over and "
             f"50/100/200 ms either side, labelled by running the controller alone",
             "| controller | hand-overs | states (successes) | manual precision / recall | "
             "learned precision / recall | learned AUC | inside data | MuJoCo C agreement |",
             "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |"]
    for row in result["rows"]:
        learned = row.get("learned")
        agreement = row["mujoco_agreement"]
        lines.append(
            f"| {row['controller']} | {row['handovers']} | {row['states']} ({row['successes']}) |"
            f" {pr(row['manual'])} | {pr(learned) if learned else 'manual only'} | "
            f"{num(row.get('learned_auc'))} | "
            f"{num(row.get('inside_share'))} | "
            f"{_agreement_text(agreement)} |")
    return "\n".join(lines)
