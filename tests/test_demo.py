"""`mjx-compose demo` end to end on tiny defaults, and its rerun after the code changed."""

import json

import pytest

from test_cli import mjx_compose

pytestmark = pytest.mark.slow  # sampling and training in subprocesses


def test_demo_runs_end_to_end_and_replaces_its_own_stale_datasets(tmp_path):
    out = tmp_path / "demo"
    first = mjx_compose("demo", "--out", str(out), "--n", "128")
    assert first.returncode == 0, first.stderr[-2000:]
    assert "rerun " in first.stdout and (out / "demo.rrd").stat().st_size > 10_000
    for controller in ("balance", "crouch-to-stand"):
        assert (out / "preconditions" / controller / "precondition.json").exists()
        assert (out / f"{controller}-dataset.rrd").exists()

    from rerun.chunk import RrdReader

    entities = set(RrdReader(str(out / "demo.rrd")).store().schema().entity_paths())
    assert any(e.startswith("/bids/margin/") for e in map(str, entities))

    meta_path = out / "data" / "balance" / "meta.json"
    meta = json.loads(meta_path.read_text())
    meta["controller_code"]["source_sha256"] = "0" * 64  # sampled by older code
    meta_path.write_text(json.dumps(meta))
    again = mjx_compose("demo", "--out", str(out), "--n", "128")
    assert again.returncode == 0, again.stderr[-2000:]
    assert "replacing it" in again.stdout and "different controller_code" in again.stdout
    refreshed = json.loads(meta_path.read_text())["controller_code"]
    assert refreshed["source_sha256"] != "0" * 64
