"""Latency semantics (paper Section 3): an action acts only ``latency`` of simulated time after its
observation; until then the previous command holds; zero latency applies at once."""

import numpy as np
import pytest

from lerobot_ahead.sim.latency import ActionLatencyQueue


def test_queue_holds_until_effect_time():
    queue = ActionLatencyQueue(0.1)
    queue.reset(np.zeros(5))
    queue.push(0.0, np.ones(5))
    assert np.all(queue.command_at(0.05) == 0)
    assert np.all(queue.command_at(0.1) == 1)
    assert queue.switch_times_within(0.0, 0.2) == []  # already consumed


def test_queue_reports_switch_inside_a_step_and_keeps_order():
    queue = ActionLatencyQueue(0.05)
    queue.reset(np.zeros(5))
    queue.push(0.0, np.full(5, 1.0))
    queue.push(1 / 30, np.full(5, 2.0))
    assert queue.switch_times_within(1 / 30, 2 / 30) == [pytest.approx(0.05)]
    assert queue.command_at(0.06)[0] == 1.0
    assert queue.command_at(1 / 30 + 0.05)[0] == 2.0


def test_zero_latency_applies_immediately():
    queue = ActionLatencyQueue(0.0)
    queue.reset(np.zeros(5))
    queue.push(0.5, np.ones(5))
    assert queue.switch_times_within(0.5, 0.6) == []
    assert np.all(queue.command_at(0.5) == 1)


@pytest.mark.parametrize("bad", [-0.01, float("nan"), float("inf")])
def test_bad_latency_is_refused(bad):
    with pytest.raises(ValueError, match="latency"):
        ActionLatencyQueue(bad)


def test_use_before_reset_is_an_error():
    with pytest.raises(RuntimeError, match="reset"):
        ActionLatencyQueue(0.1).command_at(0.0)
