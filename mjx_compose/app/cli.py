"""`mjx-compose`: the command line. Every subcommand prints a human summary, or one
JSON object with `--json`, and exits 2 with a one-line reason on bad input."""

from __future__ import annotations

import argparse
import json
import sys
import textwrap

from mjx_compose.app import checks
from mjx_compose.app.demo import DEMO_PUSH_SEED
from mjx_compose.app.viewer import rerun_command
from mjx_compose.errors import UserError


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, exit 2 (argparse prints usage + message)
        raise UserError(f"{self.prog}: {message}")


def _comma_list(text: str | None) -> tuple[str, ...] | None:
    """The names of a comma-separated option (None where it was not given)."""
    if text is None:
        return None
    return tuple(name.strip() for name in text.split(",") if name.strip())


def _emit(args, payload: dict, text: str) -> None:
    print(json.dumps(payload) if args.json else text)


def cmd_models(args) -> int:
    from mjx_compose.model import MODEL_NAMES, load_model

    names = [args.model] if args.model else list(MODEL_NAMES)
    summaries = {n: load_model(n).summary() for n in names}
    lines = [f"{'model':<10}{'DOF':>5}{'mass (kg)':>12}{'actuators':>11}{'contact pairs':>15}"]
    for s in summaries.values():
        lines.append(f"{s['name']:<10}{s['dof']:>5}{s['total_mass_kg']:>12.2f}"
                     f"{s['actuators']:>11}{s['contact_pairs']:>15}")
    _emit(args, {"models": summaries}, "\n".join(lines))
    return 0


def cmd_run(args) -> int:
    if args.scenario:
        return _run_scenario(args)
    given = [flag for flag, value in (("--rrd", args.rrd), ("--command", args.command),
                                      ("--push-band", args.push_band))
             if value is not None] + (["--preconditions"] if args.preconditions != "manual" else []
                                      ) + (["--learned-only"] if args.learned_only else [])
    if given:
        raise UserError(f"{', '.join(given)} {'needs' if len(given) == 1 else 'need'} "
                        f"--scenario (a supervisor run); one "
                        f"controller runs alone with its manual pre-conditions")
    from mjx_compose.app import single
    args.seconds = 4.0 if args.seconds is None else args.seconds
    args.push_force = 0.0 if args.push_force is None else args.push_force
    args.push_direction = 0.0 if args.push_direction is None else args.push_direction
    args.push_start = 0.5 if args.push_start is None else args.push_start
    result = single.run_controller(args.model, args.controller, args.seconds,
                                   args.push_force, args.push_direction, args.push_start,
                                   args.push_duration)
    text = (f"{args.model}/{args.controller}: {args.seconds:.1f} s, push "
            f"{args.push_force:.0f} N for {args.push_duration:.2f} s toward "
            f"{args.push_direction:.0f} deg -> {'upright' if result['upright'] else 'fell'}"
            f", expected performance {'held' if result['expected_held'] else 'failed'}"
            f", post-conditions {'hold' if result['post'] else 'do not hold'} at the end"
            f" ({result['wall_s']:.1f} s wall)")
    _emit(args, result, text)
    return 0


def _run_scenario(args) -> int:
    from mjx_compose.app import scenarios
    from mjx_compose.supervisor import parse_command

    commands = [parse_command(c) for c in args.command or []]
    if args.rrd is not None:
        checks.output_file(args.rrd, "--rrd")
    if args.learned_only and args.preconditions == "manual":
        raise UserError("--learned-only needs --preconditions FOLDER (`mjx-compose learn` "
                        "writes one)")
    result, _ = scenarios.run_scenario(
        args.model, args.scenario, args.seed, args.seconds,
        commands, args.preconditions, args.push_force, args.push_direction, args.push_band,
        args.rrd, progress=not args.json, push_start=args.push_start,
        push_duration=args.push_duration, learned_only=args.learned_only,
        walk_distance=args.walk_distance, seat_height=args.seat_height,
        chair_gap=args.chair_gap, stairs_distance=args.stairs_distance,
        stair_steps=args.stair_steps, stair_rise=args.stair_rise)
    _emit(args, result, scenarios.describe(result))
    return 0


def _start_distributed(args) -> None:
    """jax.distributed.initialize. Gloo (the CPU collectives) greets on file descriptor 1,
    which would corrupt `--json` output: from here on C++ writes to fd 1 land on stderr,
    and Python's stdout keeps the real standard output."""
    import os

    import jax

    sys.stdout.flush()
    real_stdout = os.dup(1)
    os.dup2(2, 1)
    sys.stdout = os.fdopen(real_stdout, "w", buffering=1)
    jax.distributed.initialize(args.coordinator, args.num_processes, args.process_id)


def cmd_sample(args) -> int:
    checks.output_folder(args.out, "--out")
    if args.min_force > args.max_force:
        raise UserError(f"--min-force {args.min_force:g} exceeds --max-force {args.max_force:g}")
    if args.coordinator and (args.num_processes is None or args.process_id is None
                             or not 0 <= args.process_id < args.num_processes):
        raise UserError("--coordinator needs --num-processes N and --process-id from 0 to N-1")
    if args.coordinator:  # before anything creates a JAX array (some modules do on import)
        _start_distributed(args)
    from mjx_compose.app import sample_job
    from mjx_compose.sampler import SamplerConfig

    config = SamplerConfig(perturb_seconds=args.perturb_seconds,
                           min_perturb_seconds=args.min_perturb_seconds, min_force=args.min_force,
                           max_force=args.max_force,
                           max_target_offset=args.max_offset, time_limit=args.time_limit,
                           settle_seconds=args.settle_seconds, chunk_size=args.chunk_size)
    starts = None
    if args.starts is not None:
        from mjx_compose.model import load_model
        from mjx_compose.starts import load

        starts = load(args.starts, load_model(args.model))
    s = sample_job.run(args.model, args.controller, args.n, args.seed, args.out, config,
                       overwrite=args.overwrite, progress=not args.no_progress,
                       chunk_timeout=args.chunk_timeout, starts=starts)
    if "process" in s:
        text = f"process {s['process']}: done in {s['wall_s']:.1f} s (process 0 wrote {s['out']})"
    elif s["already_complete"]:
        text = f"{s['out']}: already complete ({s['n']} samples); nothing to do"
    else:
        rate = f"{s['samples_per_s']:.1f} samples/s" if s["samples_per_s"] else "resumed"
        text = (f"{s['out']}: n={s['n']} successes={s['n_success']} failures={s['n_failure']}"
                f" diverged={s['n_diverged']} wall={s['wall_s']:.1f} s ({rate}"
                f"{', resumed after shard ' + str(s['resumed_shards'] - 1) if s['resumed_shards'] else ''})")
    _emit(args, s, text)
    return 0


def cmd_inspect(args) -> int:
    from mjx_compose import dataset

    (x, y, meta), diverged = dataset.load(checks.input_folder(args.data, "--data"),
                                          diverged=True)
    info = {k: meta[k] for k in ("model", "controller", "seed", "n", "n_success", "n_failure",
                                 "n_diverged", "config")}
    info.update(path=args.data, n_features=x.shape[1], feature_names=meta["feature_names"])
    text = (f"{args.data}: {meta['model']}/{meta['controller']}, seed {meta['seed']}, "
            f"{meta['n']} samples: {meta['n_success']} success, {meta['n_failure']} failure, "
            f"{meta['n_diverged']} diverged; {x.shape[1]} features:\n"
            + _wrapped(meta["feature_names"]))
    _emit(args, info, text)
    return 0


def _wrapped(words, width: int = 88) -> str:
    return textwrap.fill(", ".join(words), width, initial_indent="  ", subsequent_indent="  ")


def _gamma(value: str):
    if value in ("scale", "auto"):
        return value
    try:
        gamma = float(value)
    except ValueError:
        raise UserError(f"--gamma must be 'scale', 'auto' or a positive number, got {value!r}") from None
    if not gamma > 0 or gamma == float("inf"):
        raise UserError(f"--gamma must be positive, got {value!r}")
    return gamma


def cmd_train(args) -> int:
    from learning import train

    checks.input_folder(args.data, "--data")
    checks.output_folder(args.out, "--out")
    if args.backend not in train.BACKENDS:
        raise UserError(f"unknown backend {args.backend!r}; known: {', '.join(train.BACKENDS)}")
    r = train.train(args.data, args.out, kernel=args.kernel, backend=args.backend,
                    C=args.C, gamma=_gamma(args.gamma),
                    class_weight="balanced" if args.balanced else None,
                    target_precision=args.target_precision, seed=args.seed,
                    min_recall=args.min_recall)
    v = r["validation"]
    text = (f"{r['out']}: {r['backend']} {r['kernel']} SVM on {r['n_train']} samples in "
            f"{r['train_seconds']:.2f} s, {r['n_support']} support vectors; threshold "
            f"{v['threshold']:.3f} gives precision {v['precision']:.3f}, recall {v['recall']:.3f}"
            f" (FPR {v['false_positive_rate']:.3f}, 95% upper {v['false_positive_rate_upper95']:.3f})"
            f" on {v['n']} held-out samples")
    _emit(args, r, text)
    return 0


def cmd_compare(args) -> int:
    from learning import train

    checks.input_folder(args.data, "--data")
    if args.test is not None:
        checks.input_folder(args.test, "--test")
    kernels = [k.strip() for k in args.kernels.split(",") if k.strip()]
    if not kernels:
        raise UserError("--kernels: give at least one kernel")
    r = train.compare(args.data, kernels=kernels, test=args.test, C=args.C,
                      gamma=_gamma(args.gamma), target_precision=args.target_precision,
                      seed=args.seed, class_weight="balanced" if args.balanced else None,
                      min_recall=args.min_recall)
    from mjx_compose.app.demo import comparison_table

    _emit(args, r, comparison_table(r))
    return 0


def cmd_learn(args) -> int:
    from mjx_compose.app import learn_job

    checks.output_folder(args.out, "--out")
    controllers = _comma_list(args.controllers) or learn_job.learnable(args.model)
    settings = learn_job.LearnSettings(
        model=args.model, controllers=tuple(controllers), rounds=args.rounds, runs=args.runs,
        stunt_runs=args.stunt_runs, first_seed=args.first_seed, n=args.n, seed=args.seed,
        kernel=args.kernel, C=args.C, target_precision=args.target_precision)
    quiet = lambda *_: None  # noqa: E731
    report = learn_job.run(settings, args.out, overwrite=args.overwrite,
                           progress=not (args.json or args.no_progress),
                           say=quiet if args.json else print)
    _emit(args, report, f"{learn_job.report_table(report)}\nlearned pre-conditions: "
          f"{report['preconditions']} ({report['wall_s']:.0f} s; report in "
          f"{args.out}/report.md)")
    return 0


def cmd_evaluate(args) -> int:
    from mjx_compose.app import evaluate_job
    from mjx_compose.app.scenarios import precondition_folders

    if args.json_out is not None:
        checks.output_file(args.json_out, "--json-out")
    for folder in precondition_folders(args.preconditions):
        checks.input_folder(folder, "--preconditions")
    quiet = lambda *_: None  # noqa: E731
    result = evaluate_job.run(args.preconditions, args.runs, args.first_seed, args.chain,
                              args.mujoco_check, progress=not args.json,
                              say=quiet if args.json else print, scenario=args.scenario,
                              controllers=_comma_list(args.controllers))
    if args.json_out is not None:
        import pathlib

        pathlib.Path(args.json_out).write_text(json.dumps(result, indent=2) + "\n")
    _emit(args, result, evaluate_job.table(result))
    return 0


def cmd_view(args) -> int:
    from mjx_compose import dataset
    from viz.dataset_view import log_dataset

    checks.output_file(args.rrd, "--rrd")
    x, y, meta = dataset.load(checks.input_folder(args.data, "--data"))
    pre = None
    if args.precondition:
        from learning.precondition import load

        pre = load(args.precondition, model=meta["model"], controller=meta["controller"])
    features = [f.strip() for f in args.features.split(",") if f.strip()]
    path = log_dataset(x, y, meta, features, args.rrd, pre)
    _emit(args, {"rrd": str(path), "n": int(len(y)), "features": features},
          f"{len(y)} starts ({int((y > 0).sum())} successes) in {features[0]} vs {features[1]}"
          f"{' with the learned margin' if pre else ''} -> {path}  (open it with: "
          f"{rerun_command(path)})")
    return 0


def cmd_demo(args) -> int:
    from mjx_compose.app.demo import run_demo

    checks.output_folder(args.out, "--out")
    quiet = lambda *_: None  # noqa: E731
    summary = run_demo(args.out, args.n, args.seed, args.push_seed, progress=not args.json,
                       say=quiet if args.json else print)
    if args.json:
        print(json.dumps(summary))
    return 0


class _HelpFormatter(argparse.HelpFormatter):
    """Shows an option's default after its help, where it has one worth showing."""

    def _get_help_string(self, action):
        text = action.help or ""
        shown = action.default is not None and action.default is not False \
            and action.default is not argparse.SUPPRESS
        if shown and "%(default)" not in text and action.option_strings:
            text += " (default: %(default)s)"
        return text

    def _split_lines(self, text, width):  # never break a controller's name at its hyphens
        return textwrap.wrap(" ".join(text.split()), width, break_on_hyphens=False)

    def _fill_text(self, text, width, indent):
        return textwrap.fill(" ".join(text.split()), width, initial_indent=indent,
                             subsequent_indent=indent, break_on_hyphens=False)


def _names() -> dict:
    from controllers.registry import known_names
    from learning.kernels import KERNELS
    from mjx_compose.app.scenarios import PUSH_BANDS, SCENARIOS
    from mjx_compose.model import MODEL_NAMES

    return {"models": ", ".join(MODEL_NAMES), "kernels": ", ".join(KERNELS),
            "scenarios": ", ".join(SCENARIOS), "bands": ", ".join(
                f"{b} {lo:.0f}-{hi:.0f} N" for b, (lo, hi) in PUSH_BANDS.items()),
            "controllers": "; ".join(f"{m}: {', '.join(known_names(m))}"
                                     for m in MODEL_NAMES)}


def build_parser() -> argparse.ArgumentParser:
    from mjx_compose.app.sample_job import DEFAULT_CHUNK_TIMEOUT
    from mjx_compose.sampler import SamplerConfig

    names = _names()
    parser = _Parser(prog="mjx-compose", description=__doc__, formatter_class=_HelpFormatter)
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    add = lambda *a, **k: sub.add_parser(*a, formatter_class=_HelpFormatter, **k)  # noqa: E731
    json_help = "print one JSON object instead of the summary"

    p = add("models", help="list the models with DOF count and total mass")
    p.add_argument("--model", help=f"only this model ({names['models']})")
    p.add_argument("--json", action="store_true", help=json_help)
    p.set_defaults(func=cmd_models)

    p = add("run", help="run a scenario under the supervisor (--scenario), or one "
            "controller on one figure (--controller)",
            description="With --scenario: the supervisor drives the figure with the model's "
            f"whole repertoire; scenarios: {names['scenarios']}. Without: one controller "
            f"from its nominal state. Controllers: {names['controllers']}.")
    p.add_argument("--model", default="planar", help=f"the figure ({names['models']})")
    p.add_argument("--scenario", help=f"one of {names['scenarios']}")
    p.add_argument("--controller", default="balance",
                   help="without --scenario: run only this controller")
    p.add_argument("--seed", type=checks.seed, default=0,
                   help="scenario seed (draws the random push)")
    p.add_argument("--seconds", type=checks.positive,
                   help="simulated seconds (default: 10 for a scenario, walk: long enough "
                   "for --walk-distance at 0.5 m/s and a stop; 4 for one controller)")
    p.add_argument("--command", action="append", metavar="TIME:CONTROLLER",
                   help="a user command at TIME seconds, e.g. 1.5:walk (repeatable): the "
                   "controller's priority is raised and a bid starts; TIME:stop asks the "
                   "active controller to stop (walk does)")
    p.add_argument("--walk-distance", type=checks.positive, default=10.0,
                   help="walk: metres to walk before the scenario asks for a stop")
    p.add_argument("--seat-height", type=checks.finite,
                   help="sit-and-rise, chair, stunt: the chair's seat height, m (0.3-0.7; "
                   "default 0.42, chair and stunt: the seed draws it)")
    p.add_argument("--chair-gap", type=checks.finite,
                   help="sit-and-rise, chair, stunt: how far behind the ankles the seat's front "
                   "edge is, m (0-0.5; default 0.2, chair and stunt: the seed draws it)")
    p.add_argument("--stairs-distance", type=checks.finite,
                   help="plunge, stunt: how far ahead of the ankles the top edge of the stairs "
                   "is, m (default 0.26, stunt: the seed draws it)")
    p.add_argument("--stair-steps", type=checks.non_negative_int,
                   help="plunge, stunt: steps down from the landing (1-12; plunge: 0 for flat "
                   "ground; default 4, stunt: the seed draws it)")
    p.add_argument("--stair-rise", type=checks.finite,
                   help="plunge, stunt: each step's height, m (0.05-0.25; default 0.15, stunt: "
                   "the seed draws it)")
    p.add_argument("--preconditions", default="manual",
                   help="'manual', or a folder of learned pre-conditions (one per sub-folder, "
                   "as `mjx-compose train` writes them); several, comma-separated, combine "
                   "(the last one's wins for a controller in more than one)")
    p.add_argument("--learned-only", action="store_true",
                   help="with --preconditions: every controller but default bids on its "
                   "learned margin alone; outside its training data it is not eligible (no "
                   "manual pre-condition is consulted)")
    p.add_argument("--rrd", help="save a Rerun recording of the run to this file")
    p.add_argument("--push-band", help=f"push-recovery, walk: draw the push from one band "
                   f"({names['bands']}; default: all; walk: no push unless a band or force "
                   f"is given)")
    p.add_argument("--push-force", type=checks.non_negative,
                   help="N on the pelvis (default: a scenario draws it, one controller 0)")
    p.add_argument("--push-direction", type=checks.finite,
                   help="degrees in the ground plane, 0 = forward (+x), 90 = left "
                   "(default: a scenario draws it, one controller 0)")
    p.add_argument("--push-start", type=checks.non_negative,
                   help="s after the start (default 0.5; walk: the seed draws it, 2.5-6 s)")
    p.add_argument("--push-duration", type=checks.non_negative, default=0.2, help="s")
    p.add_argument("--json", action="store_true", help=json_help)
    p.set_defaults(func=cmd_run)

    d = SamplerConfig()
    p = add("sample", help="batch-label a pre-condition dataset",
            description="Perturb the controller's nominal state n times, run the controller "
            "from each start in batched MJX rollouts and label it success or failure; "
            f"resumable. Controllers: {names['controllers']}.")
    p.add_argument("--model", required=True, help=f"the figure ({names['models']})")
    p.add_argument("--controller", required=True, help="the controller to label")
    p.add_argument("--n", type=checks.sample_count, required=True, help="number of samples")
    p.add_argument("--seed", type=checks.seed, default=0,
                   help="sample i draws its randomness from (seed, i)")
    p.add_argument("--out", required=True, help="dataset folder")
    p.add_argument("--starts", help="a start set (.npz, as `mjx-compose learn` harvests them) "
                   "to perturb from instead of the nominal state; sample i starts from its "
                   "state i mod k")
    p.add_argument("--min-force", type=checks.non_negative, default=d.min_force,
                   help="N, push lower bound")
    p.add_argument("--max-force", type=checks.non_negative, default=d.max_force,
                   help="N, push upper bound")
    p.add_argument("--max-offset", type=checks.non_negative, default=d.max_target_offset,
                   help="rad, joint target offset bound")
    p.add_argument("--perturb-seconds", type=checks.non_negative, default=d.perturb_seconds,
                   help="s of push and offset targets before the controller takes over")
    p.add_argument("--min-perturb-seconds", type=checks.non_negative,
                   help="perturb each sample for a random time from this up to "
                   "--perturb-seconds (default: always --perturb-seconds)")
    p.add_argument("--time-limit", type=checks.positive, default=d.time_limit,
                   help="s of controller rollout before a sample counts as failed")
    p.add_argument("--settle-seconds", type=checks.positive, default=d.settle_seconds,
                   help="s the post-conditions must hold for a success (a controller may "
                   "declare its own: kneel-to-crouch 0.05)")
    p.add_argument("--chunk-size", type=checks.chunk_size, default=d.chunk_size,
                   help="samples per compiled call and per shard file")
    p.add_argument("--chunk-timeout", type=checks.positive, default=DEFAULT_CHUNK_TIMEOUT,
                   help="s; a chunk running longer ends the run with exit 3")
    p.add_argument("--overwrite", action="store_true",
                   help="replace a dataset with another config (or a damaged one) in --out")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--json", action="store_true", help=json_help)
    p.add_argument("--coordinator", help="HOST:PORT of process 0, to sample across hosts "
                   "with jax.distributed (run the same command on every host)")
    p.add_argument("--num-processes", type=checks.positive_int,
                   help="with --coordinator: hosts in all")
    p.add_argument("--process-id", type=int, help="with --coordinator: this host's rank")
    p.set_defaults(func=cmd_sample)

    for name in ("train", "compare"):
        p = add(name, help="fit and save a learned pre-condition" if name == "train"
                else "train both backends per kernel on one split and compare")
        p.add_argument("--data", required=True, help="dataset folder (`mjx-compose sample`)")
        if name == "train":
            p.add_argument("--out", required=True, help="folder for the learned pre-condition")
            p.add_argument("--kernel", default="rbf", help=f"one of {names['kernels']}")
            p.add_argument("--backend", default="jax", help="jax or sklearn")
        else:
            p.add_argument("--kernels", default="linear,poly,rbf",
                           help=f"comma-separated, of {names['kernels']}")
            p.add_argument("--test", help="score on this dataset instead of a held-out split")
        p.add_argument("--C", type=checks.positive, default=1.0, help="SVM regularization")
        p.add_argument("--gamma", default="scale",
                       help="kernel width: 'scale', 'auto' or a positive number")
        p.add_argument("--balanced", action="store_true", help="class_weight='balanced'")
        p.add_argument("--target-precision", type=checks.fraction, default=0.98,
                       help="the operating threshold is the lowest one reaching this precision "
                       "on held-out data")
        p.add_argument("--min-recall", type=checks.fraction, default=0.5,
                       help="the threshold keeps at least this share of held-out successes")
        p.add_argument("--seed", type=checks.seed, default=0, help="seed of the data split")
        p.add_argument("--json", action="store_true", help=json_help)
        p.set_defaults(func=cmd_train if name == "train" else cmd_compare)

    from mjx_compose.app.learn_job import LearnSettings

    ls = LearnSettings("planar", ())
    p = add("learn", help="a learned pre-condition for every controller, sampled where the "
            "supervisor hands over",
            description="Each round harvests the states in which a supervisor hands the "
            "figure to each controller (push-recovery runs, and stunt runs on the planar robot, "
            "chair runs on the skeleton; and the runs of each scenario that asks for an "
            "alternate it learns: supine-rise, kip; "
            "round 1 on manual pre-conditions, "
            "later rounds on the previous round's learned ones alone), samples every "
            "controller from them and its nominal state, and trains the JAX SVM on all rounds' "
            "samples. Writes OUT/preconditions/<controller>/ and OUT/report.md; resumable.")
    p.add_argument("--model", required=True, help=f"the figure ({names['models']})")
    p.add_argument("--out", required=True, help="folder for start sets, datasets, "
                   "pre-conditions and the report")
    p.add_argument("--controllers", help="comma-separated (default: every controller but "
                   "default)")
    p.add_argument("--rounds", type=checks.positive_int, default=ls.rounds,
                   help="harvest-sample-train rounds")
    p.add_argument("--runs", type=checks.positive_int, default=ls.runs,
                   help="push-recovery runs harvested per round")
    p.add_argument("--stunt-runs", type=checks.non_negative_int, default=ls.stunt_runs,
                   help="stunt runs harvested per round (the skeleton: chair runs; and as "
                   "many runs of each scenario that asks for an alternate learned: "
                   "supine-rise for supine-to-crouch, kip for the kip; 0: none)")
    p.add_argument("--first-seed", type=checks.seed, default=ls.first_seed,
                   help="round R harvests seeds first-seed + (R-1) * runs onwards (the stunt "
                   "or chair: + (R-1) * stunt-runs)")
    p.add_argument("--n", type=checks.sample_count, default=ls.n,
                   help="samples per controller per round")
    p.add_argument("--seed", type=checks.seed, default=ls.seed,
                   help="sampler seed (round R uses seed + R - 1) and split seed")
    p.add_argument("--kernel", default=ls.kernel, help=f"one of {names['kernels']}")
    p.add_argument("--C", type=checks.positive, default=ls.C,
                   help="SVM regularization, with gamma 'scale' (default: C and gamma chosen "
                   "per controller by cross-validation)")
    p.add_argument("--target-precision", type=checks.fraction, default=ls.target_precision,
                   help="each threshold reaches this precision on held-out samples")
    p.add_argument("--overwrite", action="store_true",
                   help="start over in --out (replaces only what learn wrote there)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")
    p.add_argument("--json", action="store_true", help=json_help)
    p.set_defaults(func=cmd_learn)

    p = add("evaluate", help="judge pre-conditions on the states the supervisor hands over in",
            description="Runs push recovery (or the stunt) for --runs seeds, captures the "
            "state at every "
            "hand-over and 50/100/200 ms either side, labels each by running that controller "
            "alone from it (the sampler's rule), and prints each controller's manual and "
            "learned precision and recall there. Keep these seeds apart from those `learn` "
            "harvested.")
    p.add_argument("--preconditions", required=True,
                   help="folder of learned pre-conditions (OUT/preconditions of `learn`); "
                   "several, comma-separated, combine")
    p.add_argument("--runs", type=checks.positive_int, default=300, help="scenario runs")
    p.add_argument("--first-seed", type=checks.seed, default=5000, help="first run's seed")
    p.add_argument("--scenario", default="push-recovery",
                   help="whose hand-overs: 'push-recovery' or 'stunt' (planar)")
    p.add_argument("--chain", default="manual",
                   help="whose hand-overs: 'manual' (a supervisor on manual pre-conditions) or "
                   "'learned-only' (on these learned ones alone)")
    p.add_argument("--controllers", help="comma-separated: judge only these controllers' "
                   "hand-overs (default: every controller handed the figure)")
    p.add_argument("--mujoco-check", type=checks.non_negative_int, default=100,
                   help="states per controller labelled again on MuJoCo C, for the agreement")
    p.add_argument("--json-out", help="also write the result as JSON to this file")
    p.add_argument("--json", action="store_true", help=json_help)
    p.set_defaults(func=cmd_evaluate)

    p = add("view", help="a dataset's starts in two features (and a learned "
            "pre-condition's margin over them) as a Rerun recording")
    p.add_argument("--data", required=True, help="dataset folder")
    p.add_argument("--features", default="com_offset_x,com_vel_x",
                   help="two feature names (`mjx-compose inspect --data DIR` lists them)")
    p.add_argument("--precondition", help="a learned pre-condition folder to overlay")
    p.add_argument("--rrd", required=True, help="where to save the recording")
    p.add_argument("--json", action="store_true", help=json_help)
    p.set_defaults(func=cmd_view)

    p = add("demo", help="the main job on small defaults: sample, train and compare, "
            "then push-recovery with learned pre-conditions, saved for Rerun")
    p.add_argument("--out", default="runs/demo", help="folder for datasets, "
                   "pre-conditions and recordings")
    p.add_argument("--n", type=checks.sample_count, default=1024,
                   help="samples per controller (at least 128)")
    p.add_argument("--seed", type=checks.seed, default=0, help="sampler seed")
    p.add_argument("--push-seed", type=checks.seed, default=DEMO_PUSH_SEED,
                   help="seed of the large push in the push-recovery run")
    p.add_argument("--json", action="store_true", help=json_help)
    p.set_defaults(func=cmd_demo)

    p = add("inspect", help="check a dataset folder and summarize it (with its feature names)")
    p.add_argument("--data", required=True, help="dataset folder")
    p.add_argument("--json", action="store_true", help=json_help)
    p.set_defaults(func=cmd_inspect)
    return parser


def main(argv=None) -> int:
    try:
        args = build_parser().parse_args(argv)
        return args.func(args)
    except UserError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        # Worker threads may still be inside XLA: leave without waiting for them.
        _hard_exit(_interrupted(argv), 130)
    except RuntimeError as err:
        from mjx_compose.app.sample_job import ChunkTimeout

        if isinstance(err, ChunkTimeout):
            _hard_exit(str(err), 3)
        raise


def _interrupted(argv) -> str:
    command = (sys.argv[1:] if argv is None else list(argv))[:1]
    if command == ["sample"]:
        return "interrupted; finished shards are kept: rerun the same command to resume"
    if command == ["demo"]:
        return "interrupted; finished datasets are kept: rerun the demo to resume"
    if command == ["learn"]:
        return "interrupted; finished rounds, datasets and shards are kept: rerun the same " \
            "command to resume"
    return "interrupted"


def _hard_exit(message: str, code: int):
    import os

    print(f"error: {message}", file=sys.stderr)
    sys.stderr.flush()
    sys.stdout.flush()
    os._exit(code)


if __name__ == "__main__":
    sys.exit(main())
