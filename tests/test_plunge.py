"""Plunge-and-roll and the stunt: a dive and roll down the stairs, the get-up after it,
the whole Fig. 1 sequence, and the props' bad input."""

import json

import pytest

from test_cli import mjx_compose


def _chain(result):
    return [link["controller"] for link in result["chain"]]


@pytest.mark.parametrize("stairs", [[], ["--stair-steps", "0"]], ids=["stairs", "flat"])
def test_the_plunge_rolls_onto_the_back_and_the_repertoire_gets_up(stairs):
    out = mjx_compose("run", "--scenario", "plunge", *stairs, "--json")
    assert out.returncode == 0, out.stderr[-2000:]
    result = json.loads(out.stdout)
    chain = _chain(result)
    assert chain[:3] == ["balance", "plunge-and-roll", "supine-to-kneel"]  # landed face up
    assert chain[-1] == "balance" and result["ended_balanced"]
    plunge = result["chain"][1]
    assert plunge["end"] - plunge["start"] < 3.0
    assert bool(result["scene"]) == (not stairs)


@pytest.mark.slow
def test_the_stunt_sits_rises_walks_plunges_and_gets_up(tmp_path):
    import rerun.chunk

    rrd = tmp_path / "stunt.rrd"
    out = mjx_compose("run", "--scenario", "stunt", "--seed", "1", "--rrd", str(rrd), "--json")
    assert out.returncode == 0, out.stderr[-2000:]
    result = json.loads(out.stdout)
    assert result["stunt_completed"], _chain(result)
    assert 0.0 < result["stunt"]["stopped_m_before_edge"] < 1.5
    layout = result["layout"]
    assert 3 <= layout["stair_steps"] <= 5 and 2.0 <= layout["stairs_distance"] <= 3.0
    names = {box["name"] for box in result["scene"]}
    assert {"chair_seat", "stairs_landing"} <= names
    entities = set(rerun.chunk.RrdReader(rrd).store().schema().entity_paths())
    assert {"/world/props/chair_seat", "/world/props/stairs_step1",
            "/bids/margin/plunge-and-roll"} <= entities


@pytest.mark.parametrize("args, message", [
    (["--scenario", "plunge", "--stair-rise", "-0.1"], "stair height must be 0.05-0.25 m"),
    (["--scenario", "plunge", "--stairs-distance", "0.1"], "--stairs-distance must be at least"),
    (["--scenario", "stunt", "--stair-steps", "0"], "the stunt needs stairs"),
    (["--scenario", "walk", "--stair-steps", "3"], "--stair-steps is for the scenarios"),
    (["--scenario", "push-recovery", "--seat-height", "0.4"], "--seat-height is for the"),
    (["--scenario", "stunt", "--chair-gap", "-1"], "--chair-gap must be 0-0.5 m"),
])
def test_bad_prop_input_exits_2_with_one_line(args, message):
    out = mjx_compose("run", *args)
    assert out.returncode == 2, out.stderr
    assert message in out.stderr and len(out.stderr.strip().splitlines()) == 1
