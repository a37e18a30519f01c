"""The results tables, generated from benchmarks/results/*.json so that no number in the
README or docs/results.md is copied by hand.

    python benchmarks/report.py            # rewrites docs/results.md and the README's block
    python benchmarks/report.py --check    # exit 1 if either is out of date (a test runs it)

The README's block sits between `<!-- results:begin -->` and `<!-- results:end -->`.
"""

from __future__ import annotations

import argparse
import collections
import json
import pathlib
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
BEGIN, END = "<!-- results:begin -->", "<!-- results:end -->"


def _read(name: str) -> dict | None:
    path = RESULTS / f"{name}.json"
    if not path.exists():
        return None
    payload = json.loads(path.read_text())
    return payload if payload.get("format", "").startswith("mjx-compose-benchmark/") \
        else {"results": payload}


def _machine(envelope: dict) -> str:
    m = envelope.get("machine")
    if not m:
        return "machine not recorded"
    return f"{m['cores']} cores, {m['cpu']}; commit {str(envelope.get('commit'))[:7]}, " \
           f"{envelope.get('date', '')[:10]}"


def _pct(value: float) -> str:
    return f"{100 * value:.0f}"


def supervisor_rows(name: str) -> tuple[list[str], dict | None]:
    env = _read(name)
    if env is None:
        return [], None
    r = env["results"]
    rows = []
    for label in ("manual", "learned", "learned-only"):
        if label not in r:
            continue
        bands = r[label]["bands"]
        seeds = next(iter(bands.values()))["seeds"]
        counts = " / ".join(_pct(b["recovered_fraction"]) for b in bands.values())
        rtf = " / ".join(f"{b['real_time_factor']:.1f}" for b in bands.values())
        learned = r[label]["learned"]
        named = f" ({len(learned)} learned)" if len(learned) > 3 else (
            f" ({', '.join(learned)})" if learned else "")
        if learned and r.get("learn"):
            named = named[:-1] + f"; {r['learn']['rounds']}-round learn)"
        run = r[label].get("run")
        if run and run.get("commit") != env.get("commit"):  # an earlier commit's controllers
            named = (named[:-1] + "; " if named else " (") + f"run at commit {run['commit'][:7]})"
        rows.append(f"| {label}{named} "
                    f"| {seeds[0]}-{seeds[1]} | {counts} | {rtf} "
                    f"| {r[label]['supervisor_over_mujoco_c']:.3f} |")
    return rows, env


WALK_HEAD = ["| push while walking | seeds | walked 10 m without a fall % | then stopped balanced % "
             "| ended balanced % | speed m/s (min-max) |", "| --- | --- | --- | --- | --- | --- |"]


def walk_rows() -> tuple[list[str], dict | None]:
    env = _read("walk")
    if env is None:
        return [], None
    r = env["results"]
    rows = []
    for label, b in [("none", r["flat"]), *r["pushed"].items()]:
        pushed = label if b["push_range_n"] is None else (
            f"{label} ({b['push_range_n'][0]:.0f}-{b['push_range_n'][1]:.0f} N)")
        speed = b["speed_mps"]
        rows.append(f"| {pushed} | {b['seeds'][0]}-{b['seeds'][1]} "
                    f"| {_pct(b['walked_without_fall_fraction'])} "
                    f"| {_pct(b['walked_and_stopped_balanced_fraction'])} "
                    f"| {_pct(b['ended_balanced_fraction'])} "
                    f"| {speed['mean']:.2f} ({speed['min']:.2f}-{speed['max']:.2f}) |")
    return rows, env


STUNT_HEAD = ["| pre-conditions | seeds | stunts completed % | plunged this far before the edge, m (min-max of the completed) |",
              "| --- | --- | --- | --- |"]


def stunt_rows() -> tuple[list[str], dict | None]:
    env = _read("stunt")
    if env is None:
        return [], None
    r, rows = env["results"], []
    for label, key in (("manual", "manual"), ("learned-only", "learned_only")):
        b = r.get(key)
        if not b:
            continue
        failed = {f["seed"] for f in b["failures"]}
        stops = [v for seed, v in zip(range(r["seeds"][0], r["seeds"][1] + 1),
                                      b["stopped_m_before_edge"]) if seed not in failed]
        stopped = f"{min(stops):.2f}-{max(stops):.2f}" if stops else "-"
        rows.append(f"| {label} | {r['seeds'][0]}-{r['seeds'][1]} | {_pct(b['completed_share'])} "
                    f"| {stopped} |")
    return rows, env


# Where a stunt that was not completed stopped: the first of these that its chain lacks.
STUNT_STAGES = (
    ("sit-to-crouch", "sit-to-crouch's learned pre-condition refused the seated figure (it "
                      "never rose)"),
    ("sit-to-crouch > crouch-to-stand", "no learned pre-condition took the squat "
                                        "sit-to-crouch held (it gave up, and the figure sat "
                                        "or fell back)"),
    ("sit-to-crouch > crouch-to-stand > balance", "crouch-to-stand failed on the way up "
                                                  "(the figure fell and did not get up)"),
    ("walk", "walk's learned pre-condition refused the standing figure"),
    ("walk > balance", "the figure fell while walking or stopping"),
    ("plunge-and-roll", "plunge-and-roll's learned pre-condition refused the figure on the "
                        "landing"),
)


def _stunt_learned_note(env: dict) -> list[str]:
    learned = env["results"].get("learned_only")
    if not learned or learned["completed_share"] >= 0.95:
        return []
    failures, counts = learned["failures"], collections.Counter()
    for f in failures:
        stage = next((text for link, text in STUNT_STAGES if link not in f["chain"]),
                     "it plunged but did not end up balanced (the get-up after the roll)")
        counts[stage] += 1
    parts = [f"in {n} {text}" for text, n in counts.most_common()]
    return [f"Learned-only{_learn_note(env)}: {len(failures)} of {learned['runs']} not "
            "completed (the number of `learn` rounds was chosen after seeing an earlier "
            "learn's result on these seeds, docs/tuning.md): "
            + "; ".join(parts) + " (the failures are listed in docs/results.md).", ""]


def _learn_note(env: dict) -> str:
    """' (a 3-round `learn`, 80 minutes)': which learn the learned rows came from."""
    learn = env["results"].get("learn")
    if not learn:
        return ""
    return f" (a {learn['rounds']}-round `learn`, {learn['total_s'] / 60:.0f} minutes)"


def _stunt_caption(env: dict) -> str:
    runs = env["results"]["manual"]["runs"]
    return (f"The stunt (planar robot, `mjx-compose run --scenario stunt`, the paper's Fig. 1: "
            f"sit on a chair on a landing, rise, walk to the stairs and stop, plunge and roll "
            f"down them, get up), {runs} seeds, each drawing the start's sway, the seat height "
            "(0.40-0.43 m), the chair's gap (0.15-0.25 m), the distance to the stairs "
            "(2-3 m), their steps (3-5) and rise (0.12-0.18 m); completed = the four voluntary "
            "controllers took the figure in turn, the plunge started on the landing, and it "
            "ended upright and balanced; on seeds no tuning looked at:")


def repertoire_lines(readme: bool) -> list[str]:
    env = _read("repertoire")
    if env is None:
        return []
    r = env["results"]
    s = r["scenarios"]
    pushes = sum(b["runs"] for b in s["push-recovery"].values())
    sit = s["sit-and-rise"]
    sat = sum(x["ended_balanced"] for x in sit)
    picture = r["picture"] if readme else "repertoire.png"
    lines = [f"The repertoire as the supervisor used it: every hand-over in {r['graph']['runs']} "
             f"runs (push recovery {pushes}, walk {s['walk']['runs']} with a small push, "
             f"sit-and-rise on {len(sit)} chairs, both get-ups; manual pre-conditions), "
             "with how many there were and the share after which the receiving controller did "
             f"not fail (`python benchmarks/repertoire.py`). Sit-and-rise ended balanced on "
             f"{sat} of {len(sit)} chairs (seats "
             f"{min(x['seat_height_m'] for x in sit):.2f}-{max(x['seat_height_m'] for x in sit):.2f}"
             f" m high, 0.1-0.3 m behind the ankles).", "",
             f"![hand-overs]({picture})", ""]
    if not readme:
        heights = sorted({x["seat_height_m"] for x in sit})
        gaps = sorted({x["chair_gap_m"] for x in sit})
        lines += ["Sit-and-rise by chair (seat height down, front edge behind the ankles "
                  "across; yes: ended balanced):", "",
                  "| seat m | " + " | ".join(f"{g:.2f} m" for g in gaps) + " |",
                  "| --- |" + " --- |" * len(gaps)]
        for h in heights:
            cells = [next(("yes" if x["ended_balanced"] else "no") for x in sit
                          if x["seat_height_m"] == h and x["chair_gap_m"] == g) for g in gaps]
            lines.append(f"| {h:.2f} | " + " | ".join(cells) + " |")
        lines += ["", "Failures: " + "; ".join(
            f"{x['seat_height_m']:.2f} m / {x['chair_gap_m']:.2f} m: {x['chain']}"
            for x in sit if not x["ended_balanced"]) if sat < len(sit) else "", ""]
    return lines


def skeleton_repertoire_lines(readme: bool) -> list[str]:
    """The skeleton's hand-over graph (`benchmarks/repertoire.py --model skeleton`)."""
    env = _read("repertoire_skeleton")
    if env is None:
        return []
    r = env["results"]
    s = r["scenarios"]
    pushes = s["push-recovery"]
    runs = ", ".join([f"push recovery {sum(b['runs'] for b in pushes.values())}"]
                     + [f"{name} {s[name]['runs']}" for name in s if name != "push-recovery"])
    balanced = "; ".join(
        [f"push {band} {b['ended_balanced']}/{b['runs']}" for band, b in pushes.items()]
        + [f"{name} {s[name]['ended_balanced']}/{s[name]['runs']}" for name in s
           if name != "push-recovery"])
    picture = r["picture"] if readme else pathlib.Path(r["picture"]).name
    seeds = f"{r.get('first_seed', 9200)}"
    return [f"The skeleton's repertoire as the supervisor used it: every hand-over in "
            f"{r['graph']['runs']} runs ({runs}; seeds from {seeds}, no tuning looked at; "
            f"manual pre-conditions; `python benchmarks/repertoire.py --model skeleton`). "
            f"Ended balanced: {balanced}.", "", f"![the skeleton's hand-overs]({picture})", ""]


def skeleton_summary_lines() -> list[str]:
    """The skeleton in the README: one table and its hand-over graph (the paragraphs, chains
    and failures are in docs/results.md)."""
    push, unseen = _read("supervisor_skeleton"), _read("supervisor_skeleton_9100")
    chair, getup = _read("chair_skeleton"), _read("getup_skeleton")
    if push is None:
        return []

    def bands(variant: dict | None) -> str:
        if not variant:
            return "-"
        return " / ".join(f"{_pct(b['recovered_fraction'])}%" for b in variant["bands"].values())

    def seeds(env: dict, variant: str) -> str:
        first, last = next(iter(env["results"][variant]["bands"].values()))["seeds"]
        return f"seeds {first}-{last}"

    r = push["results"]
    rows = [f"| push recovery small / medium / large, {seeds(push, 'manual')} | "
            f"{bands(r['manual'])} | {bands(r.get('learned-only'))} |"]
    if unseen and "learned-only" in unseen["results"]:
        rows.append(f"| the same, {seeds(unseen, 'learned-only')} | - | "
                    f"{bands(unseen['results']['learned-only'])} |")
    def shares_row(label: str, manual: dict, learned: dict | None, key: str) -> str:
        return (f"| {label} | {_pct(manual[key])}% | "
                + (f"{_pct(learned[key])}% |" if learned else "- |"))

    if chair:
        c = chair["results"]
        rows.append(shares_row(f"`chair`: sit and rise on a random chair, "
                               f"{c['manual']['runs']} seeds", c["manual"],
                               c.get("learned_only"), "sat_and_balanced_share"))
    if getup:
        g = getup["results"]
        got = {k: b for k, b in g.items() if k.startswith("getup-")}
        runs = next(iter(got.values()))["runs"]
        names = " / ".join(k.removeprefix("getup-") for k in got)
        shares = " / ".join(f"{_pct(b['balanced_fraction'])}%" for b in got.values())
        rows.append(f"| get-up {names}, {runs} seeds each | {shares} | - |")
        if "supine-rise" in g:
            learned = g.get("learned_only", {}).get("supine-rise")
            learn = (learned or {}).get("learn") or {}
            which = (f" (learned-only: a {learn['rounds']}-round learn of all "
                     f"{len(learn['controllers'])}, supine-to-crouch among them)"
                     if learn.get("rounds") else "")
            rows.append(shares_row(
                f"`supine-rise`: up from the back without rolling over, "
                f"{g['supine-rise']['runs']} seeds{which}", g["supine-rise"], learned,
                "balanced_fraction"))
    stunt = _read("stunt_skeleton")
    if stunt:
        t = stunt["results"]
        rows.append(shares_row(f"`stunt`: sit, rise, pushed over, fall, get up, "
                               f"{t['manual']['runs']} seeds", t["manual"],
                               t.get("learned_only"), "completed_share"))
    kip = _read("kip_skeleton")
    if kip:
        k = kip["results"]
        landed = ", ".join(f"{label}{_pct(v['kip_landed_share'])}%" for label, v in
                           (("", k["manual"]), ("learned-only ", k.get("learned_only"))) if v)
        rows.append(shares_row(f"`kip`: on command, up from the back through the air, "
                               f"{k['manual']['runs']} seeds (the kip itself landed on its "
                               f"feet in {landed})", k["manual"], k.get("learned_only"),
                               "ended_balanced_share"))
    learn = r.get("learn")
    lines = ["The 3D skeleton, ended upright and balanced (seeds 9000-9099 were used to choose "
             "some mends, docs/tuning.md; 9100-9199 nothing looked at); learned-only: "
             + (f"`{_learn_command(learn)}`, then `run ... --learned-only`. " if learn else "")
             + "Every run's chain and failure: [docs/results.md](docs/results.md).", "",
             "| the skeleton | manual | learned-only |", "| --- | ---: | ---: |", *rows, ""]
    if kip and KIP_PICTURE.exists():
        lines += [f"![the kip, seed 1](docs/{KIP_PICTURE.name})", ""]
    graph = _read("repertoire_skeleton")
    if graph is not None:
        lines += [f"Its hand-overs in {graph['results']['graph']['runs']} runs (manual; "
                  f"`python benchmarks/repertoire.py --model skeleton`):", "",
                  f"![the skeleton's hand-overs]({graph['results']['picture']})", ""]
    return lines


def _walk_caption(env: dict) -> str:
    runs = env["results"]["flat"]["runs"]
    return (f"Walk (planar robot, `mjx-compose run --scenario walk`: {runs} seeds, each a "
            "start swaying up to 0.1 rad/s; walk asked for at 0.5 s, a stop once 10 m on; "
            "pushed: one 0.2 s push at 2.5-6 s, forward or backward), on seeds no tuning "
            "looked at:")


def sampler_rows() -> tuple[list[str], dict | None]:
    env = _read("sampler")
    if env is None:
        return [], None
    r = env["results"]
    models = r.get("models", r.get("results", []))
    rows = []
    for m in models:
        one, all_, c = m["mjx_1_device"], m["mjx_all_devices"], m["mujoco_c_rollout"]
        every = m.get("ratio_mjx_all_every_contact_over_c_steps")
        rows.append(f"| {m['model']} | {one['steps_per_s'] / 1e3:.1f}k | {all_['steps_per_s'] / 1e3:.1f}k "
                    f"({all_['devices']} devices) | {c['steps_per_s'] / 1e3:.1f}k ({c['threads']} threads) "
                    f"| {m['ratio_mjx_all_over_c_steps']:.2f} "
                    f"| {'-' if every is None else f'{every:.2f}'} | {all_['samples_per_s']:.0f} "
                    f"| {c['label_agreement_with_mjx_all_devices']:.3f} |")
    return rows, env


def _sampler_work(env: dict | None) -> str:
    """How many starts the sampler benchmark labelled, and in what chunks."""
    if env is None:
        return ""
    counts = sorted({m["n"] for m in env["results"]["models"]})
    chunk = env["results"]["sampler_config"]["chunk_size"]
    return f", {' / '.join(f'{n:,}' for n in counts)} per model in chunks of {chunk:,}"


def svm_rows() -> tuple[list[str], dict | None]:
    env = _read("svm")
    if env is None:
        return [], None
    rows = []
    for row in env["results"]["rows"]:
        svc = f"{row['svc_s']:.2f}" if "svc_s" in row else "-"
        ratio = f"{row['ratio_jax_over_svc']:.2f}" if "ratio_jax_over_svc" in row else "-"
        kernel = row["kernel"] + (" (Nystrom)" if row.get("jax_solver") == "nystrom" else "")
        agree = f"{row['agreement']:.3f}" if "agreement" in row else "-"
        svc_acc = f"{row['svc_accuracy']:.3f}" if "svc_accuracy" in row else "-"
        rows.append(f"| {row['n']:,} | {kernel} | {row['jax_s']:.2f} | {svc} | {ratio} "
                    f"| {row['jax_accuracy']:.3f} / {svc_acc} | {agree} | {row['jax_query_us']:.0f} |")
    return rows, env


def _pr(scores: dict | None) -> str:
    if not scores:
        return "-"
    p = "-" if scores["precision"] is None else f"{scores['precision']:.2f}"
    r = "-" if scores["recall"] is None else f"{scores['recall']:.2f}"
    return f"{p} / {r}"


def handover_rows(chain: str = "manual") -> tuple[list[str], dict | None]:
    env = _read("handover")
    if env is None or chain not in env["results"]:
        return [], env
    rows = []
    for row in env["results"][chain]["rows"]:
        auc = row.get("learned_auc")
        rows.append(f"| {row['controller']} | {row['states']} ({row['successes']}) "
                    f"| {_pr(row['manual'])} | {_pr(row.get('learned'))} "
                    f"| {'-' if auc is None else f'{auc:.2f}'} |")
    return rows, env


def learn_rows(env: dict) -> list[str]:
    def hyper(r):
        return "-" if "C" not in r else f"{r['C']:g}, {r['gamma']:.3g}"

    return [f"| {r['controller']} | {r['samples']} | {r['base_rate']:.2f} | {r['precision']:.3f}"
            f" / {r['recall']:.3f} | {hyper(r)} | {r['support_vectors']} | {r['sample_s']:.0f} "
            f"| {r['train_s']:.1f} |" for r in env["results"]["learn"]["controllers"]]


def label_noise_lines() -> list[str]:
    env = _read("label_noise")
    if env is None:
        return []
    r = env["results"]
    shares = ", ".join(f"{name} {row['flip_share'] * 100:.1f}%"
                       for name, row in sorted(r["controllers"].items()))
    samples = max(row["samples"] for row in r["controllers"].values())
    return [f"How often a label is a coin toss (`python benchmarks/label_noise.py`): of "
            f"{samples} samples of each controller sampled on the floor, the share whose "
            f"label changes when the start moves {r['shift_m']:g} m along the floor, a move "
            f"that changes only rounding: {shares}. Where a few percent flip, no threshold "
            f"reaches 0.98 precision at a high recall.", ""]


FIGURES = {"skeleton": "The skeleton", "planar": "The planar robot"}


def getup_lines(model: str) -> list[str]:
    env = _read(f"getup_{model}")
    if env is None:
        return []
    r = env["results"]
    parts = []
    for scenario, lying in (("getup-prone", "lying face down"), ("getup-supine", "lying face up"),
                            ("getup-prone-rolled", "lying face down rolled 1-5 degrees"),
                            ("getup-supine-rolled", "lying face up rolled 1-5 degrees"),
                            ("getup-random", "lying where a fall left it"),
                            ("supine-rise", "lying face up in a random pose, rising without "
                             "rolling over (`supine-rise`)")):
        if scenario not in r:
            continue
        b = r[scenario]
        took = b["seconds_to_balance"]
        parts.append(f"{lying}, {_pct(b['balanced_fraction'])}% of {b['runs']} "
                     f"(seeds {b['seeds'][0]}-{b['seeds'][1]}) within "
                     f"{b.get('seconds', r.get('seconds')):g} s"
                     + (f", balanced after {took['median']:g} s (median; at most "
                        f"{took['max']:g} s)" if took else ""))
    run = f"mjx-compose run --model {model} --scenario"
    scenarios = (f"`{run} getup-prone` or `getup-supine`, the seed turning the lying figure "
                 f"to face any way; `getup-random`" if model == "skeleton"
                 else f"`{run} getup-random`")
    learned = r.get("learned_only", {}).get("supine-rise")
    return [f"{FIGURES[model]}'s get-up ({scenarios}, the seed drawing the push's direction; "
            f"seeds no tuning looked at) ended upright and balanced: "
            + "; ".join(parts) + "." + _getup_speed(r, model)
            + (f" `supine-rise` on learned pre-conditions alone: "
               f"{_pct(learned['balanced_fraction'])}% of {learned['runs']}"
               + (f" (failed: {', '.join(learned['failures'])})" if learned["failures"] else "")
               + "." if learned else ""), ""]


def skeleton_stunt_lines() -> list[str]:
    """The skeleton's stunt (`benchmarks/stunt.py --model skeleton`), where it was run."""
    env = _read("stunt_skeleton")
    if env is None:
        return []
    r = env["results"]
    parts = [f"{label} {s['completed']} of {s['runs']}" for label, s in
             (("with manual pre-conditions", r["manual"]),
              ("with learned ones alone", r.get("learned_only"))) if s]
    failed = "; ".join(f"{f['seed']}: {f['chain']}" for f in r["manual"]["failures"][:6])
    learned = r.get("learned_only", {}).get("failures", [])
    not_risen = sum("sit-to-crouch" not in f["chain"].split(" > ") for f in learned)
    not_fallen = sum("sit-to-crouch" in f["chain"].split(" > ")
                     and "fall" not in f["chain"].split(" > ") for f in learned)
    learned_note = (f" Of the {len(learned)} learned-only runs not completed, {not_risen} never "
                    f"rose from the chair (sit-to-crouch did not take it), {not_fallen} rose "
                    f"but fall never took the figure, the rest fell and did not end balanced."
                    if learned else "")
    return [f"The skeleton's stunt (`mjx-compose run --model skeleton --scenario stunt --seed "
            f"S`; seeds {r['seeds'][0]}-{r['seeds'][1]}, each drawing a chair as `chair` does "
            f"and a 500-650 N push from behind, within 45 degrees of straight ahead, once it "
            f"has balanced 1 s after rising; completed = stand-to-sit, sit-to-crouch, balance "
            f"and fall took it in turn and it ended upright and balanced): "
            + "; ".join(parts) + "." + (f" Manual failures: {failed}." if failed else "")
            + learned_note, ""]


KIP_PICTURE = ROOT / "docs" / "kip.png"  # benchmarks/kip.py draws it


def kip_lines() -> list[str]:
    """The skeleton's kip (`benchmarks/kip.py`), where it was run."""
    env = _read("kip_skeleton")
    if env is None:
        return []
    r = env["results"]
    parts = [f"{label}: the kip landed on its feet in {s['kip_landed']} of {s['runs']} and "
             f"the run ended upright and balanced in {s['ended_balanced']}" for label, s in
             (("manual pre-conditions", r["manual"]),
              ("learned ones alone", r.get("learned_only"))) if s]
    misses = [f"- {m['seed']}: {m['chain']}" + ("" if m["ended_balanced"] else
                                                 " (did not end balanced)")
              for m in r["manual"]["misses"]]
    learned = r.get("learned_only")
    if learned:
        refused = sum(any(t.startswith("kip:") for t in m["refused"]) for m in learned["misses"])
        learns = [one for one in (r.get("learn") or {}).get("combined_with") or [] if one]
        kip = next((row for one in learns for row in one["controllers"]
                    if row["controller"] == "kip"), None)
        parts[-1] += (f" (the kip's learned pre-condition refused the command in {refused}"
                      + (f"; sampled, the kip succeeded from {_pct(kip['base_rate'])}% of its "
                         f"perturbed starts" if kip else "") + ")")
    return [f"The kip (`mjx-compose run --model skeleton --scenario kip --seed S`; seeds "
            f"{r['seeds'][0]}-{r['seeds'][1]}, each lying face up at rest in a pose it draws "
            f"as `supine-rise` does; asked for the kip as the run starts; 20 s): "
            + "; ".join(parts) + ". Where it did not land on its feet the automatic "
            "repertoire took over. Manual runs where the kip did not land on its feet or "
            "the run did not end balanced:", "", *misses, "",
            *([f"![the kip, seed 1]({KIP_PICTURE.name})", ""] if KIP_PICTURE.exists() else [])]


def skeleton_push_lines() -> list[str]:
    env = _read("supervisor_skeleton")
    if env is None:
        return []
    r = env["results"]
    bands = r["manual"]["bands"]
    b = next(iter(bands.values()))
    ranges = ", ".join(f"{name} {lo:g}-{hi:g} N" for name, (lo, hi) in
                       ((n, v["force_range_n"]) for n, v in bands.items()))
    recovered = " / ".join(f"{_pct(v['recovered_fraction'])}%" for v in bands.values())
    return [f"Pushed from a direction drawn uniformly on the circle ({b['runs']} 0.2 s pushes "
            f"per band, seeds {b['seeds'][0]}-{b['seeds'][1]}, some mends chosen on them, "
            f"docs/tuning.md: {ranges}; "
            f"`mjx-compose run --model skeleton --scenario push-recovery`), the skeleton ended "
            f"upright and balanced within {r['seconds']:g} s in {recovered} "
            f"({' / '.join(bands)})" + _ways(bands) + "." + _skeleton_learned_only(env), ""]


def chair_lines(model: str) -> list[str]:
    """Sit-and-rise over random chairs (`benchmarks/chair.py`), where it was run."""
    env = _read(f"chair_{model}")
    if env is None:
        return []
    r = env["results"]
    (lo_h, hi_h), (lo_g, hi_g) = r["ranges"]["seat_height"], r["ranges"]["chair_gap"]
    parts = []
    for label, name in (("manual", "with manual pre-conditions"),
                        ("learned_only", "with learned pre-conditions alone")):
        s = r.get(label)
        if s:
            parts.append(f"{name} {_pct(s['sat_and_balanced_share'])}% of {s['runs']} "
                         f"({s['as_planned']} straight through stand-to-sit > sit-to-crouch > "
                         f"crouch-to-stand > balance)")
    failed = r["manual"]["failures"]
    rose = sum("crouch-to-stand" in f["chain"].split(" > ") for f in failed)
    refused = [f for f in r.get("learned_only", {}).get("failures", []) if f["refused"]]
    learn = r.get("learn")
    return [f"The {model}'s sit-and-rise (`mjx-compose run --model {model} --scenario "
            f"chair --seed S`: asked to sit at 0.5 s and to rise at "
            f"4.5 s, 10 s in all), each of seeds {r['seeds'][0]}-{r['seeds'][1]} drawing the "
            f"seat's height ({lo_h:.2f}-{hi_h:.2f} m) and its front edge's gap behind the "
            f"ankles ({lo_g:.2f}-{hi_g:.2f} m; balance's mend chosen on them, docs/tuning.md): "
            f"sat, rose and ended "
            f"upright and balanced " + "; ".join(parts) + "."
            + (f" With manual ones, of the {len(failed)} that did not, {rose} rose and then "
               f"lost balance and stepped or fell." if failed else "")
            + (f" The learned ones: `{_learn_command(learn)}`, whose harvest ran "
               f"{learn['stunt_runs']} chair runs a round (seeds 0-"
               f"{learn['rounds'] * learn['stunt_runs'] - 1})."
               if "learned_only" in r and learn else "")
            + (f" With learned ones alone, {len(refused)} runs sat but were refused the rise: "
               f"sit-to-crouch's learned pre-condition did not hold within 3 s of the command."
               if refused else ""), ""]


def _skeleton_learned_only(env: dict) -> str:
    r = env["results"]
    learned, learn = r.get("learned-only"), r.get("learn")
    if not learned or not learn:
        return ""
    bands = learned["bands"]
    recovered = " / ".join(f"{_pct(v['recovered_fraction'])}%" for v in bands.values())
    held_out = ", ".join(
        f"{c['controller']} {c['precision']:.2f} / {c['recall']:.2f}"
        + (" (constant)" if not c["support_vectors"] else "") for c in learn["controllers"])
    return (f" With learned pre-conditions alone (`{_learn_command(learn)}`, "
            f"{learn['total_s'] / 60:.0f} minutes; then `run ... --preconditions DIR "
            f"--learned-only`), on the same pushes (lie-flat's and roll-over's expected "
            f"performance were mended after seeing its failing chains on these seeds, "
            f"docs/tuning.md): {recovered}" + _ways(bands)
            + "." + _skeleton_unseen() + f" Their held-out precision / recall: {held_out}."
            + _failed_chains(bands))


def _learn_command(learn: dict) -> str:
    """The skeleton's `learn` command a learn summary (`envelope.learn_summary`) ran."""
    stunt = f" --stunt-runs {learn['stunt_runs']}" if learn.get("stunt_runs") else ""
    return (f"mjx-compose learn --model skeleton --rounds {learn['rounds']} --runs "
            f"{learn['runs']}{stunt} --n {learn['n']}")


def _skeleton_unseen() -> str:
    """The same learned-only benchmark on seeds nothing looked at, where it was run."""
    env = _read("supervisor_skeleton_9100")
    if env is None or "learned-only" not in env["results"]:
        return ""
    bands = env["results"]["learned-only"]["bands"]
    seeds = next(iter(bands.values()))["seeds"]
    recovered = " / ".join(f"{_pct(v['recovered_fraction'])}%" for v in bands.values())
    return f" On seeds {seeds[0]}-{seeds[1]}, which nothing looked at: {recovered}."


def _failed_chains(bands: dict) -> str:
    """The most frequent chain of the runs that did not end balanced, per band."""
    parts = []
    for name, b in bands.items():
        failed = [(n, chain) for chain, n in b["top_chains"].items()
                  if chain.startswith("FAILED: ")]
        if failed:
            n, chain = failed[0]
            parts.append(f"{name} {n} x {chain.removeprefix('FAILED: ')}")
    return (" The most frequent chain among the runs that did not end balanced: "
            + "; ".join(parts) if parts else "")


def _ways(bands: dict) -> str:
    """How the runs ended, per band, where the benchmark counted it."""
    if not all("ways" in v for v in bands.values()):
        return ""
    parts = [f"{name} {v['ways']['balance held']} / {v['ways']['stepped']} / "
             f"{v['ways']['fell and got up']}" for name, v in bands.items()]
    return (": balance alone held / a protective step caught it / it fell (turning toward "
            "the fall, reaching with the arms) and got up, in " + ", ".join(parts) + " runs")


def _getup_speed(r: dict, model: str) -> str:
    peer = r.get("physics_peer")
    if peer is None:
        return ""
    figure = "the skeleton" if model == "skeleton" else "the planar robot"
    return (f" The supervisor ran {figure} at {peer['supervisor_real_time_factor']:g} "
            f"times real time, {peer['supervisor_over_mujoco_c']:g} of MuJoCo C stepping the "
            f"same controls alone ({peer['mujoco_c_real_time_factor']:g} times real time"
            + ("; the paper: 5-9 times slower than real time)." if model == "skeleton"
               else ")."))


HANDOVER_HEAD = ["| controller | states (successes) | manual precision / recall "
                 "| learned precision / recall | learned AUC |",
                 "| --- | --- | --- | --- | --- |"]
LEARN_HEAD = ["| controller | samples | base rate | held-out precision / recall "
              "| C, gamma | support vectors | sampling s | training s |",
              "| --- | --- | --- | --- | --- | --- | --- | --- |"]


def boundary_rows() -> tuple[list[str], dict | None]:
    env = _read("boundary")
    if env is None:
        return [], None
    rows = []
    for row in env["results"]["curve"]:
        u, b = row["uniform"], row["boundary"]
        rows.append(f"| {row['labelled']} | {u['held_out']['accuracy']:.3f} | "
                    f"{b['held_out']['accuracy']:.3f} | {u['on_chain']['recall']:.3f} | "
                    f"{b['on_chain']['recall']:.3f} | {u['on_chain']['accuracy']:.3f} | "
                    f"{b['on_chain']['accuracy']:.3f} |")
    return rows, env


BOUNDARY_HEAD = ["| labelled samples | held-out accuracy, uniform | boundary-focused "
                 "| on-chain recall, uniform | boundary-focused | on-chain accuracy, uniform "
                 "| boundary-focused |", "| --- | --- | --- | --- | --- | --- | --- |"]


def _handover_caption(env: dict, chain: str) -> str:
    r = env["results"][chain]
    scenario = r.get("scenario", "push-recovery")
    unseen = ("no harvest or training used them; one of `learn`'s settings was chosen after "
              "seeing them, docs/tuning.md" if scenario == "push-recovery" else
              "no harvest or training used them; the number of `learn` rounds was chosen "
              "after seeing stunts on them, docs/tuning.md")
    return (f"{r['runs']} {scenario} runs on seeds {r['seeds'][0]}-{r['seeds'][1]} ({unseen}), "
            f"a supervisor on {chain.split(':')[-1]} pre-conditions; the "
            f"states at every hand-over and 50/100/200 ms either side, each labelled by "
            f"running that controller alone:")


MANY_PUSHES = "supervisor_20000"  # manual pre-conditions, 1,000 pushes per band
SUPERVISOR_HEAD = ["| pre-conditions | push seeds | recovered % (small / medium / large) "
                   "| real-time factor | supervisor / MuJoCo C |", "| --- | --- | --- | --- | --- |"]
SAMPLER_HEAD = ["| model | MJX, 1 device | MJX, all devices | MuJoCo C | MJX / C (steps) "
                "| MJX / C, every contact pair | labelled samples/s | labels agree with C |",
                "| --- | --- | --- | --- | --- | --- | --- | --- |"]
SVM_HEAD = ["| n | kernel | JAX fit s | SVC fit s | JAX / SVC | accuracy JAX / SVC "
            "| prediction agreement | JAX query us |",
            "| --- | --- | --- | --- | --- | --- | --- | --- |"]


def _learn_seconds(env: dict) -> float:
    """The whole learn's work: a resumed learn's own wall time covers only its last run."""
    learn = env["results"]["learn"]
    return learn.get("total_s", learn["wall_s"])


REGENERATE = (
    "`python benchmarks/supervisor.py --runs 300 --first-seed 2000 --out "
    "benchmarks/results/supervisor_2000.json --preconditions "
    "runs/planar-learned/preconditions`, `python benchmarks/supervisor.py --runs 1000 "
    "--first-seed 20000 --variants manual --out benchmarks/results/supervisor_20000.json`, "
    "`python benchmarks/handover.py --learned "
    "runs/planar-learned`, `python benchmarks/label_noise.py --learned "
    "runs/planar-learned`, `python benchmarks/walk.py`, `python benchmarks/stunt.py`, "
    "`python benchmarks/repertoire.py`, `python benchmarks/getup.py --model planar` "
    "and `--model skeleton`, `mjx-compose learn --model skeleton --out "
    "runs/skeleton-learned --rounds 3 --runs 50 --stunt-runs 40 --n 1024` then "
    "`python benchmarks/supervisor.py --model skeleton --first-seed 9000 --variants "
    "manual,learned-only --preconditions runs/skeleton-learned/preconditions` (and "
    "`--first-seed 9100 --variants learned-only --out "
    "benchmarks/results/supervisor_skeleton_9100.json`), `python benchmarks/chair.py "
    "--model skeleton --preconditions runs/skeleton-learned/preconditions`, "
    "`python benchmarks/stunt.py --model skeleton --first-seed 9000` (then "
    "`--preconditions runs/skeleton-learned/preconditions --learned-only`), "
    "`mjx-compose learn --model skeleton --out runs/skeleton-all --rounds 2 --runs 50 "
    "--stunt-runs 40 --n 1024` then `python benchmarks/getup.py --model skeleton "
    "--scenarios supine-rise --learned-only runs/skeleton-all/preconditions`, `python "
    "benchmarks/kip.py`, `mjx-compose learn --model skeleton --controllers kip --out "
    "runs/skeleton-kip --rounds 1 --runs 1 --stunt-runs 40 --n 1024` then `python "
    "benchmarks/kip.py --preconditions "
    "runs/skeleton-all/preconditions,runs/skeleton-kip/preconditions --learned-only`, "
    "`python benchmarks/sampler.py`, `python benchmarks/svm.py --data DIR`, then "
    "`python benchmarks/report.py`."
)


def readme_block() -> str:
    sup = supervisor_rows("supervisor_2000")[0] + supervisor_rows(MANY_PUSHES)[0]
    samp, samp_env = sampler_rows()
    svm, svm_env = svm_rows()
    hand, hand_env = handover_rows("manual")
    walk_table, walk_env = walk_rows()
    walk = [_walk_caption(walk_env), "", *WALK_HEAD, *walk_table, ""] if walk_table else []
    stunt_table, stunt_env = stunt_rows()
    stunt = ([_stunt_caption(stunt_env), "", *STUNT_HEAD, *stunt_table, "",
              f"![the stunt]({stunt_env['results']['picture']})", ""] if stunt_table else [])
    learned = []
    if hand:
        rounds = hand_env["results"]["learn"].get("settings", {}).get("rounds")
        learned = ["Learned pre-conditions (`mjx-compose learn --model planar`"
                   + (f" with {rounds} rounds" if rounds else "") + ", "
                   f"{_learn_seconds(hand_env) / 60:.0f} minutes on "
                   f"{hand_env['machine']['cores']} cores) on "
                   + _handover_caption(hand_env, "manual")[0].lower()
                   + _handover_caption(hand_env, "manual")[1:], "", *HANDOVER_HEAD, *hand, ""]
        if handover_rows("stunt:manual")[0]:
            learned += ["The same pre-conditions on the states of stunt runs: "
                        "[docs/results.md](docs/results.md).", ""]
        learned += label_noise_lines()
    lines = [BEGIN, "", *learned, "Push recovery (planar robot, random 0.2 s pushes, as many per band as the "
             "seeds column counts: small "
             "40-120 N, medium 120-250 N, large 250-450 N; recovered = balance active with its "
             "manual pre-conditions holding for 0.5 s within 10 s), on pushes no tuning, "
             "harvest or training looked at:",
             "", *SUPERVISOR_HEAD, *sup, "",
             *walk, *stunt, *repertoire_lines(readme=True), *getup_lines("planar"),
             *skeleton_summary_lines(),
             f"Sampler throughput (steps/s), balance on identical perturbed starts"
             f"{_sampler_work(samp_env)}. MJX "
             "simulates only the contact pairs of the geoms a controller may touch the ground "
             "with while it is sampled (balance: its feet); the column \"every contact pair\" "
             "is the same sampling with all of them:", "",
             *SAMPLER_HEAD, *samp, "",
             "JAX kernel SVM against scikit-learn's SVC on the same planar balance data "
             "(largest size per kernel):", "", *SVM_HEAD,
             *_largest_per_kernel(svm), "",
             "Every table, the machines and the commands that regenerate them: "
             "[docs/results.md](docs/results.md).", "", END]
    return "\n".join(lines)


def _getup_section(model: str) -> list[str]:
    env = _read(f"getup_{model}")
    if env is None:
        return []
    out = [f"## {FIGURES[model]}'s get-up", "", f"`{env.get('command')}` ({_machine(env)})", "",
           *getup_lines(model)]
    failures = [f"- {scenario}, seed {seed}: {chain}"
                for scenario in ("getup-prone", "getup-supine", "getup-random")
                if scenario in env["results"]
                for seed, chain in env["results"][scenario]["failures"].items()]
    if failures:
        shown = "" if len(failures) <= 12 else f" (the first 12 of {len(failures)})"
        out += [f"Runs that did not end balanced{shown}:", "", *failures[:12], ""]
    return out


def _largest_per_kernel(rows: list[str]) -> list[str]:
    kept: dict[str, str] = {}
    for row in rows:
        kept[row.split("|")[2].strip()] = row
    return list(kept.values())


def results_page() -> str:
    out = ["# Results", "",
           "Generated by `python benchmarks/report.py` from `benchmarks/results/*.json`; each "
           "section names the command that produced its file and the machine it ran on. Read "
           "speeds as ratios against the peer run in the same script on the same machine.", "",
           "Regenerate all of them: " + REGENERATE, ""]
    for name, title in (("supervisor", "Push recovery, the benchmark's pushes (seeds 0-99)"),
                        ("supervisor_2000", "Push recovery, pushes no tuning, harvest or "
                                            "training looked at"),
                        (MANY_PUSHES, "Push recovery, 1,000 pushes per band no tuning looked at"),
                        ("supervisor_skeleton", "The skeleton's push recovery, directions "
                                                "uniform")):
        rows, env = supervisor_rows(name)
        if env is None:
            continue
        out += [f"## {title}", "", f"`{env.get('command', 'python benchmarks/supervisor.py')}`"
                f" ({_machine(env)})", "", *SUPERVISOR_HEAD, *rows, ""]
        for label in ("manual", "learned", "learned-only"):
            r = env["results"].get(label)
            if r:
                out.append(f"- {label}: one tick {r['tick_us']} us, one bid {r['bid_us']} us; "
                           f"MuJoCo C alone on the same run, real-time factor "
                           f"{r['mujoco_c_real_time_factor']}"
                           + (f" (run on its own: `{r['run']['command']}`, commit "
                              f"{r['run']['commit'][:7]}, {r['run']['date'][:10]})"
                              if "run" in r else ""))
        if name == "supervisor_skeleton":
            bands = env["results"]["manual"]["bands"]
            out += ["", *skeleton_push_lines()[:-1]]
            out += ["", "Its most frequent chains, per band:", ""]
            out += [f"- {band}: " + "; ".join(f"{count} x {chain}" for chain, count in
                                            b["top_chains"].items())
                    for band, b in bands.items()]
        out.append("")
    rows, env = walk_rows()
    if env is not None:
        out += ["## Walk", "", f"`{env.get('command', 'python benchmarks/walk.py')}` "
                f"({_machine(env)})", "", _walk_caption(env), "", *WALK_HEAD, *rows, ""]
        bands = [("no push", env["results"]["flat"]), *env["results"]["pushed"].items()]
        failures = [f"- {label}, seed {seed}: {chain}" for label, b in bands
                    for seed, chain in b["failures"].items()]
        if failures:
            out += ["Runs that did not end balanced:", "", *failures[:12], ""]
    rows, env = stunt_rows()
    if env is not None:
        out += ["## The stunt", "", f"`{env.get('command', 'python benchmarks/stunt.py')}` "
                f"({_machine(env)})", "", _stunt_caption(env), "", *STUNT_HEAD, *rows, "",
                *_stunt_learned_note(env), "![the stunt](stunt.png)", ""]
        failures = [f"- {label}, seed {f['seed']} ({f['layout']['stair_steps']} x "
                    f"{f['layout']['stair_rise']:.2f} m stairs, {f['layout']['stairs_distance']:.2f}"
                    f" m ahead): {f['chain']}"
                    for label in ("manual", "learned_only") if env["results"].get(label)
                    for f in env["results"][label]["failures"]]
        if failures:
            out += ["Stunts not completed:", "", *failures[:12], ""]
    for model in ("planar", "skeleton"):
        out += _getup_section(model)
    lines = chair_lines("skeleton")
    if lines:
        env = _read("chair_skeleton")
        fails = [f"- {label}, seed {f['seed']} (seat {f['seat_height_m']:.3f} m, gap "
                 f"{f['chair_gap_m']:.3f} m): {f['chain']}"
                 for label in ("manual", "learned_only") if env["results"].get(label)
                 for f in env["results"][label]["failures"]]
        out += ["## The skeleton on a chair", "", f"`{env.get('command')}` ({_machine(env)})", "",
                *lines, *(["Runs that did not sit, rise and end balanced:", "", *fails[:12], ""]
                          if fails else [])]
    lines = skeleton_stunt_lines()
    if lines:
        env = _read("stunt_skeleton")
        out += ["## The skeleton's stunt", "", f"`{env.get('command')}` ({_machine(env)})", "",
                *lines]
    lines = kip_lines()
    if lines:
        env = _read("kip_skeleton")
        out += ["## The skeleton's kip", "", f"`{env.get('command')}` ({_machine(env)})", "",
                *lines]
    lines = repertoire_lines(readme=False)
    if lines:
        env = _read("repertoire")
        out += ["## The repertoire's hand-overs", "", f"`{env.get('command')}` "
                f"({_machine(env)})", "", *lines]
    lines = skeleton_repertoire_lines(readme=False)
    if lines:
        env = _read("repertoire_skeleton")
        out += ["## The skeleton's hand-overs", "", f"`{env.get('command')}` "
                f"({_machine(env)})", "", *lines]
        failed = [f"- {name}, seed {seed}: {chain}" for name, runs in
                  env["results"]["scenarios"].items() if name != "push-recovery"
                  for seed, chain in runs["failures"].items()]
        out += (["Runs that did not end balanced:", "", *failed, ""] if failed else [])
    env = _read("handover")
    if env is not None:
        out += ["## Learned pre-conditions on the states the chain hands over in", "",
                f"`{env.get('command', 'python benchmarks/handover.py')}` ({_machine(env)})", "",
                "What `learn` wrote (held-out: a quarter of its own samples):", "",
                *LEARN_HEAD, *learn_rows(env), "",
                f"`learn` took {_learn_seconds(env) / 60:.1f} minutes in all (harvest, sampling "
                "and training, summed over the runs that did the work).", ""]
        for chain in ("manual", "learned-only", "stunt:manual", "stunt:learned-only"):
            rows, _ = handover_rows(chain)
            if rows:
                out += [_handover_caption(env, chain), "", *HANDOVER_HEAD, *rows, ""]
        out += label_noise_lines()
    rows, env = boundary_rows()
    if env is not None:
        r = env["results"]
        out += ["## Boundary-focused sampling against uniform perturbation", "",
                f"`{env.get('command', 'python benchmarks/boundary.py')}` ({_machine(env)})", "",
                f"{r['controller']}, from `learn`'s start set; held-out: {r['test_samples']} "
                f"uniform samples (base rate {r['test_base_rate']:.2f}); on-chain: "
                f"{r['on_chain_states']} hand-over states of seeds {r['eval_seeds'][0]}-"
                f"{r['eval_seeds'][1]} (base rate {r['on_chain_base_rate']:.2f}); the SVM's "
                f"margin at 0. Boundary-focused: 256 uniform samples, then rounds of 256 "
                f"chosen from 2,048 screened candidates ({r['screened']:,} screened in all; "
                f"uniform {r['uniform_s']:.0f} s, boundary-focused {r['boundary_s']:.0f} s).", "",
                *BOUNDARY_HEAD, *rows, ""]
    rows, env = sampler_rows()
    if env is not None:
        out += ["## Sampler: MJX against MuJoCo C", "",
                f"`{env.get('command', 'python benchmarks/sampler.py')}` ({_machine(env)})", "",
                *SAMPLER_HEAD, *rows, ""]
        models = env["results"].get("models", env["results"].get("results", []))
        for m in models:
            if "cold_start_s" in m:
                out.append(f"- {m['model']}: start-up {m['cold_start_s']} s cold, "
                           f"{m['warm_start_s']} s warm (both caches)")
        out.append("")
    rows, env = svm_rows()
    if env is not None:
        out += ["## JAX kernel SVM against scikit-learn's SVC", "",
                f"`{env.get('command', 'python benchmarks/svm.py')}` ({_machine(env)}); "
                f"scored on {env['results'].get('n_test', '?')} held-out samples", "",
                *SVM_HEAD, *rows, ""]
    env = _read("push_scan")
    if env is not None:
        out += ["## Balance: the largest 0.2 s push it recovers from", "",
                f"`{env.get('command', 'python benchmarks/push_scan.py')}` ({_machine(env)})", "",
                "| model | axis | backward / left N | forward / right N |", "| --- | --- | --- | --- |"]
        for r in env["results"]["rows"]:
            out.append(f"| {r['model']} | {'x' if r['axis'] == 0 else 'y'} "
                       f"| {-r['max_negative_n']:.0f} | {r['max_positive_n']:.0f} |")
        out.append("")
    return "\n".join(out)


def render() -> dict[pathlib.Path, str]:
    readme = (ROOT / "README.md").read_text()
    if BEGIN not in readme or END not in readme:
        raise SystemExit(f"README.md has no {BEGIN} ... {END} block")
    head, rest = readme.split(BEGIN, 1)
    tail = rest.split(END, 1)[1]
    return {ROOT / "README.md": head + readme_block() + tail,
            ROOT / "docs" / "results.md": results_page()}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only check, write nothing")
    args = parser.parse_args()
    stale = [path for path, text in render().items()
             if not path.exists() or path.read_text() != text]
    if args.check:
        for path in stale:
            print(f"{path.relative_to(ROOT)} is out of date: run python benchmarks/report.py")
        return 1 if stale else 0
    for path, text in render().items():
        path.write_text(text)
        print(f"wrote {path.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
