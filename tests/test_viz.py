"""The dataset view: labelled starts and a learned margin over two features, read back."""

import numpy as np
import pytest
import rerun.chunk

from learning.kernels import KernelParams
from learning.precondition import LearnedPrecondition
from mjx_compose.errors import UserError
from viz.dataset_view import log_dataset, margin_slice

NAMES = ["com_offset_x", "com_vel_x", "up_z"]


def linear_precondition():
    """margin = -(com_offset_x) - 0.5 com_vel_x: success when the COM is behind and slow."""
    return LearnedPrecondition("planar", "sha", "balance", NAMES,
                               KernelParams("linear", 1.0, 3, 0.0),
                               np.array([[-1.0, -0.5, 0.0]], np.float32), np.ones(1, np.float32),
                               0.0, 0.0, np.zeros(3, np.float32), np.ones(3, np.float32), {})


def test_margin_slice_follows_the_learned_boundary():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(400, 3)).astype(np.float32)
    a, b, margin = margin_slice(linear_precondition(), x, [0, 1], resolution=20)
    np.testing.assert_allclose(margin, -a - 0.5 * b, atol=1e-5)


def test_dataset_view_reads_back_with_both_classes_and_the_margin(tmp_path):
    rng = np.random.default_rng(1)
    x = rng.normal(size=(300, 3)).astype(np.float32)
    y = np.where(x[:, 0] < 0, 1, -1)
    meta = {"model": "planar", "controller": "balance", "feature_names": NAMES}
    path = log_dataset(x, y, meta, ["com_offset_x", "com_vel_x"], tmp_path / "d.rrd",
                       linear_precondition())
    entities = set(rerun.chunk.RrdReader(path).store().schema().entity_paths())
    assert {"/dataset/success", "/dataset/failure", "/precondition/margin",
            "/precondition/boundary"} <= entities
    with pytest.raises(UserError, match="unknown feature 'nope'"):
        log_dataset(x, y, meta, ["com_offset_x", "nope"], tmp_path / "e.rrd")
    assert not (tmp_path / "e.rrd").exists()
