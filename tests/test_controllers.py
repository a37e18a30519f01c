"""Balance and default controllers on both figures."""

import jax
import numpy as np
import pytest

import mjx_compose
from controllers import controller_names, make_controller
from mjx_compose.rollout import simulate
from tests.conftest import LARGE, PUSH_STOP, SIDEWAYS, SMALL, UNPUSHED, balance_runs


def upright_at_end(trace, i):
    return trace.up[i, -1, 2] > 0.95 and trace.com_pos[i, -1, 2] > 0.95


@pytest.mark.parametrize("name", ["planar", pytest.param("skeleton", marks=pytest.mark.slow)])
def test_balance_stands_ten_seconds_unperturbed(name):
    trace = balance_runs(name)
    assert np.all(trace.finite[UNPUSHED])
    assert np.all(trace.up[UNPUSHED, :, 2] > 0.99)
    assert np.all(trace.expected[UNPUSHED])
    assert np.ptp(trace.com_pos[UNPUSHED, :, 0]) < 0.05  # settles, no drift away
    last_second = trace.com_vel[UNPUSHED, -500:, :2]
    assert np.max(np.linalg.norm(last_second, axis=-1)) < 0.01
    assert trace.post[UNPUSHED, -1]


@pytest.mark.parametrize("name", ["planar", pytest.param("skeleton", marks=pytest.mark.slow)])
def test_balance_recovers_from_a_small_push(name):
    trace = balance_runs(name)
    after = trace.time[SMALL] > PUSH_STOP
    assert np.ptp(trace.com_pos[SMALL, :, 0]) > 0.01  # the push did move the figure
    assert upright_at_end(trace, SMALL)
    assert np.all(trace.expected[SMALL])
    assert trace.post[SMALL, -1] and np.any(~trace.post[SMALL][after])


@pytest.mark.parametrize("name", ["planar", pytest.param("skeleton", marks=pytest.mark.slow)])
def test_large_push_makes_expected_performance_report_failure(name):
    trace = balance_runs(name)
    pushed = trace.time[LARGE] >= PUSH_STOP
    assert not np.all(trace.expected[LARGE][pushed])
    assert not upright_at_end(trace, LARGE)


@pytest.mark.slow
def test_skeleton_recovers_from_a_small_sideways_push():
    trace = balance_runs("skeleton")
    assert np.ptp(trace.com_pos[SIDEWAYS, :, 1]) > 0.01  # the push did move the figure
    assert upright_at_end(trace, SIDEWAYS)
    assert abs(trace.com_pos[SIDEWAYS, -1, 1]) < 0.05


@pytest.mark.slow
def test_default_controller_relaxes_a_lying_figure(planar):
    ctrl = make_controller("planar", "default")
    qpos, qvel = ctrl.nominal_state(planar)
    lying = qpos.copy()
    lying[2] = np.pi / 2  # pitched face down
    lying[1] = 0.15 - 1.034  # pelvis 15 cm above the floor
    trace = jax.device_get(simulate(planar, ctrl, lying, qvel, 1000))
    speed = np.linalg.norm(trace.com_vel[-100:], axis=-1)
    assert np.all(trace.finite)
    assert trace.up[-1, 2] < 0.5  # stays lying
    assert np.max(speed) < 0.05  # and comes to rest
    assert trace.com_pos[-1, 2] < 0.3


def test_registry_names_controllers_and_rejects_unknown_ones():
    assert {"balance", "default"} <= set(controller_names("planar"))
    assert make_controller("planar", "balance") is make_controller("planar", "balance")
    with pytest.raises(mjx_compose.UserError, match="known: .*balance"):
        make_controller("planar", "nosuch")
