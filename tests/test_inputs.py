"""Bad input as a user types it: every command checks it before any work starts and says
what is wrong on one line, exit 2, leaving no file behind; and the help says what each
option takes."""

import argparse
import json
import time

import pytest

from test_cli import mjx_compose


class _Result:
    def __init__(self, returncode, stdout, stderr):
        self.returncode, self.stdout, self.stderr = returncode, stdout, stderr


def in_process(*args) -> _Result:
    """`mjx-compose ARGS` in this process (seconds faster than a new one): for input that
    must be refused before any work, where a new process would mostly cost JAX's start."""
    import contextlib
    import io

    from mjx_compose.app.cli import main

    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(list(args))
        except SystemExit as exit_:  # --help
            code = exit_.code
    return _Result(code, out.getvalue(), err.getvalue())


def _refused(out, message: str) -> None:
    assert out.returncode == 2, (out.returncode, out.stderr[-2000:])
    assert "Traceback" not in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1, out.stderr
    assert message in out.stderr, out.stderr


@pytest.mark.parametrize("args", [
    ["run", "--scenario", "push-recovery", "--seed", "-1"],
    ["sample", "--model", "planar", "--controller", "balance", "--n", "8", "--seed", "-1"],
    ["sample", "--model", "planar", "--controller", "balance", "--n", "8", "--seed", str(2**32)],
    ["train", "--data", "DATA", "--out", "OUT", "--seed", "-1"],
    ["compare", "--data", "DATA", "--seed", "-1"],
    ["demo", "--push-seed", "-1"],
    ["demo", "--seed", "1.5"],
])
def test_a_seed_out_of_range_is_refused_before_any_work(args, tmp_path):
    out_dir = tmp_path / "out"
    args = [str(out_dir) if a == "OUT" else str(tmp_path) if a == "DATA" else a for a in args]
    if args[0] in ("sample", "demo"):
        args += ["--out", str(out_dir)]
    _refused(in_process(*args), "seed")
    assert not out_dir.exists()  # no meta.json for the next command to trip over


@pytest.mark.parametrize("args, message", [
    (["run", "--controller", "balance", "--push-force", "100", "--push-direction", "nan"],
     "--push-direction: expected a finite number"),
    (["run", "--controller", "balance", "--push-force", "inf"], "--push-force"),
    (["run", "--scenario", "push-recovery", "--seconds", "0"], "--seconds"),
    (["run", "--scenario", "push-recovery", "--push-start", "-0.5"], "--push-start"),
    (["run", "--scenario", "push-recovery", "--seconds", "ten"], "expected a number"),
    (["sample", "--model", "planar", "--controller", "balance", "--n", "0", "--out", "OUT"],
     "--n"),
    (["sample", "--model", "planar", "--controller", "balance", "--n", "8", "--out", "OUT",
      "--max-force", "-5"], "--max-force"),
    (["sample", "--model", "planar", "--controller", "balance", "--n", str(2**31), "--out",
      "OUT"], "at most 2147483647 samples"),
    (["sample", "--model", "planar", "--controller", "balance", "--n", "8", "--out", "OUT",
      "--chunk-size", "1000000000"], "at most 65536 samples a chunk"),
    (["sample", "--model", "planar", "--controller", "balance", "--n", "8", "--out", "OUT",
      "--min-force", "300"], "--min-force 300 exceeds --max-force 250"),
    (["sample", "--model", "planar", "--controller", "balance", "--n", "8", "--out", "OUT",
      "--chunk-size", "0"], "--chunk-size"),
    (["sample", "--model", "planar", "--controller", "balance", "--n", "8", "--out", "OUT",
      "--time-limit", "nan"], "--time-limit"),
    (["sample", "--model", "planar", "--controller", "nosuch", "--n", "8", "--out", "OUT"],
     "unknown controller 'nosuch'"),
    (["train", "--data", "DATA", "--out", "OUT", "--C", "0"], "--C"),
    (["train", "--data", "DATA", "--out", "OUT", "--target-precision", "1.5"],
     "--target-precision"),
    (["demo", "--out", "OUT", "--n", "-3"], "--n"),
])
def test_numbers_out_of_range_name_their_flag(args, message, tmp_path):
    out_dir = tmp_path / "out"
    args = [str(out_dir) if a == "OUT" else str(tmp_path) if a == "DATA" else a for a in args]
    _refused(in_process(*args), message)
    assert not out_dir.exists()


@pytest.mark.parametrize("args", [
    ["run", "--scenario", "push-recovery", "--rrd", "/etc/passwd/x.rrd"],
    ["run", "--scenario", "push-recovery", "--rrd", "FOLDER"],
    ["sample", "--model", "planar", "--controller", "balance", "--n", "8",
     "--out", "/etc/passwd/data"],
    ["train", "--data", "FOLDER", "--out", "/etc/passwd/pre"],
    ["view", "--data", "FOLDER", "--rrd", "/etc/passwd/view.rrd"],
    ["demo", "--out", "/etc/passwd/demo"],
])
def test_an_output_path_that_cannot_be_written_is_refused_before_any_work(args, tmp_path):
    args = [str(tmp_path) if a == "FOLDER" else a for a in args]
    start = time.perf_counter()
    out = in_process(*args)
    _refused(out, "")
    assert any(word in out.stderr for word in ("not a folder", "is a folder", "cannot write"))
    assert time.perf_counter() - start < 120  # refused up front, not after simulating


def test_run_options_that_need_a_scenario_are_refused_without_one(tmp_path):
    _refused(in_process("run", "--controller", "balance", "--rrd", str(tmp_path / "x.rrd")),
             "--rrd needs --scenario")
    assert not (tmp_path / "x.rrd").exists()


@pytest.mark.parametrize("args, message", [
    (("--model", "skeleton", "--scenario", "stunt", "--stair-steps", "3"), "--stair-steps"),
    (("--model", "planar", "--scenario", "supine-rise"), "needs supine-to-crouch"),
    (("--model", "skeleton", "--scenario", "stunt", "--push-force", "-5"), "--push-force"),
])
def test_the_skeletons_scenarios_refuse_what_they_cannot_run(args, message, tmp_path):
    rrd = tmp_path / "x.rrd"
    _refused(in_process("run", *args, "--rrd", str(rrd)), message)
    assert not rrd.exists()


def test_interrupting_a_run_does_not_speak_of_shards():
    from mjx_compose.app.cli import _interrupted

    assert "shard" not in _interrupted(["run", "--scenario", "push-recovery"])
    assert "rerun the same command to resume" in _interrupted(["sample", "--n", "8"])


def test_command_examples_name_controllers_that_exist():
    from controllers.registry import controller_names
    from mjx_compose.app.cli import build_parser
    from mjx_compose.errors import UserError
    from mjx_compose.supervisor import parse_command

    run = _subparsers(build_parser())["run"]
    help_text = next(a.help for a in run._actions if "--command" in a.option_strings)
    example = help_text.split("e.g. ")[1].split()[0]
    assert parse_command(example).controller in controller_names("planar")
    with pytest.raises(UserError) as err:
        parse_command("soon:fall")
    example = str(err.value).split("e.g. ")[1]
    assert parse_command(example).controller in controller_names("planar")


def _subparsers(parser) -> dict:
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return dict(action.choices)


def test_every_option_says_what_it_takes():
    from mjx_compose.app.cli import build_parser

    for name, sub in _subparsers(build_parser()).items():
        for action in sub._actions:
            if action.option_strings and action.dest != "help":
                assert action.help, f"{name} {action.option_strings[0]} has no help"


def test_help_lists_the_valid_names():
    run = " ".join(mjx_compose("run", "--help").stdout.split())
    assert all(word in run for word in ("planar", "skeleton", "push-recovery", "getup-supine",
                                        "crouch-to-stand", "large 250-450 N"))
    train = " ".join(mjx_compose("train", "--help").stdout.split())
    assert "linear, poly, rbf" in train and "(default: rbf)" in train
    sample = " ".join(mjx_compose("sample", "--help").stdout.split())
    assert "(default: 250.0)" in sample and "protective-step" in sample


def test_a_truncated_shard_is_refused_with_the_way_to_repair_it(tmp_path):
    from mjx_compose.app import sample_job
    from mjx_compose.sampler import SamplerConfig

    folder = tmp_path / "data"
    config = SamplerConfig(chunk_size=4, time_limit=0.1, settle_seconds=0.01)
    sample_job.run("planar", "balance", 8, 0, folder, config, progress=False)
    meta = json.loads((folder / "meta.json").read_text())
    meta["complete"] = False
    (folder / "meta.json").write_text(json.dumps(meta))
    shard = folder / "shard-00001.npz"
    shard.write_bytes(shard.read_bytes()[:100])
    out = mjx_compose("sample", "--model", "planar", "--controller", "balance", "--n", "8",
                      "--out", str(folder), "--chunk-size", "4", "--time-limit", "0.1",
                      "--settle-seconds", "0.01")
    _refused(out, "truncated")
    assert "--overwrite" in out.stderr and "delete that shard" in out.stderr


def test_a_second_sample_into_the_same_folder_is_refused_while_the_first_runs(tmp_path):
    from mjx_compose.app.sample_job import FolderLock

    folder = tmp_path / "data"
    with FolderLock(folder):
        out = in_process("sample", "--model", "planar", "--controller", "balance", "--n", "8",
                          "--out", str(folder))
    _refused(out, "another `sample` is writing this dataset")
    assert list(folder.iterdir()) == []
    with FolderLock(folder):  # released when the first one ends
        pass


def test_inspect_lists_the_feature_names_that_view_takes(tmp_path):
    from mjx_compose.app import sample_job
    from mjx_compose.sampler import SamplerConfig

    folder = tmp_path / "data"
    sample_job.run("planar", "balance", 4, 0, folder,
                   SamplerConfig(chunk_size=4, time_limit=0.1, settle_seconds=0.01),
                   progress=False)
    out = mjx_compose("inspect", "--data", str(folder))
    assert out.returncode == 0, out.stderr
    assert "com_offset_x" in out.stdout and "qvel:root_x" in out.stdout


def test_the_bar_says_what_it_waits_for_while_a_chunk_runs():
    import concurrent.futures

    from mjx_compose.app.sample_job import ChunkTimeout, _wait

    class Bar:
        descriptions = []

        def set_description(self, text):
            self.descriptions.append(text)

    pool = concurrent.futures.ThreadPoolExecutor(1)
    assert _wait(pool.submit(time.sleep, 2.5), Bar(), "sampling chunk 1/1", 60, "chunk 0") is None
    assert Bar.descriptions[:2] == ["sampling chunk 1/1, 1 s", "sampling chunk 1/1, 2 s"]
    with pytest.raises(ChunkTimeout, match="chunk 0 did not finish within 1 s"):
        _wait(pool.submit(time.sleep, 3), None, "sampling", 1, "chunk 0")


def test_a_long_run_keeps_a_bounded_record_and_streams_every_step_to_the_recording(tmp_path):
    """A 6 s run holding at most 2 x 1 s of its record: the chain is the unwindowed run's,
    and the recording holds every step's margins, streamed as the run went."""
    from rerun.chunk import RrdReader

    from controllers import make_controller, poses
    from controllers.registry import controller_names
    from mjx_compose.app.scenarios import pelvis_push
    from mjx_compose.model import load_model
    from mjx_compose.supervisor import Supervisor
    from viz.run_view import RunLogger

    model = load_model("planar")
    names = controller_names("planar")
    supervisor = Supervisor(model, [make_controller(model, n) for n in names])
    push = pelvis_push(model, 300.0, 0.0)
    supervisor.reset(*poses.standing_state(model))
    full = supervisor.run(6.0, push)
    full_chain, full_steps = full.chain(), len(full)

    window = int(round(1.0 / model.dt))
    supervisor.reset(*poses.standing_state(model), record_window=window)
    logger = RunLogger(model, tmp_path / "long.rrd", names, supervisor.priorities)
    held = []
    supervisor.record.on_flush = lambda arrays, first: (
        held.append(len(supervisor.record.ticks)), logger.log_steps(arrays, first))
    record = supervisor.run(6.0, push)
    assert record.chain() == full_chain and len(record) == full_steps
    assert max(held) <= 2 * window and len(record.ticks) < 2 * window
    path = logger.close(record)
    summary = RrdReader(str(path)).store().summary()
    rows = [int(line.split("rows=")[1].split()[0]) for line in summary.splitlines()
            if line.split()[:1] == ["/bids/margin/balance"] and "rows=" in line]
    assert sum(rows) == full_steps  # every step, streamed in chunks


def test_the_bar_counts_samples_as_they_end_within_a_chunk():
    import concurrent.futures

    from mjx_compose.app.sample_job import _wait

    class Bar:
        n, seen = 0, []

        def update(self, k):
            self.n += k
            self.seen.append(self.n)

        def set_description(self, text):
            pass

    ended = [0]

    def chunk():
        for _ in range(4):
            time.sleep(1.1)
            ended[0] += 10

    pool = concurrent.futures.ThreadPoolExecutor(1)
    _wait(pool.submit(chunk), Bar(), "sampling chunk 2/2", 60, "chunk 1",
          position=lambda: 100 + ended[0])
    assert len(set(Bar.seen)) >= 2  # it moved before the chunk ended
    assert Bar.seen == sorted(Bar.seen) and 100 <= Bar.seen[0] and Bar.seen[-1] <= 140
