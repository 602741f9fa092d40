"""benchmarks/backend_scale.py: the true-length oracle sets exactly the steps it is asked to, all of them give
the evaluator's ATE with ground-truth-scale steps, the labels cover every step, and the drift is the slope."""

from __future__ import annotations

import numpy as np
import pytest

from mvoformer.runtime.backend.stage import BackendConfig

from benchmarks import backend_scale as bsc
from benchmarks import backend_sensitivity as bs
from benchmarks._accuracy_methods import score


def test_true_lengths_set_only_the_chosen_steps_and_keep_their_direction():
    motions = np.array([[0.0, 0.0, 2.0, 0.1, 0, 0], [3.0, 4.0, 0.0, 0, 0.2, 0], [0.0, 0.0, 0.0, 0, 0, 0.3]])
    truth = np.array([1.0, 2.0, 5.0])
    got = bsc.true_lengths(motions, truth, 0.5, np.array([True, True, True]))
    assert np.allclose(got[:, :3], [[0, 0, 0.5], [0.6, 0.8, 0], [0, 0, 0]])  # no length: no direction to keep
    assert np.array_equal(got[:, 3:], motions[:, 3:])
    only = bsc.true_lengths(motions, truth, 0.5, np.array([False, True, False]))
    assert np.array_equal(only[[0, 2]], motions[[0, 2]]) and np.allclose(only[1, :3], [0.6, 0.8, 0])


def test_drift_is_the_growth_of_the_step_ratio_over_the_run():
    truth = np.full(50, 1.2)
    truth[20] = 0.0  # a standstill step: left out
    steps = truth * np.exp(0.002 * np.arange(50))  # the ratio grows 0.2 % per step: 10 % over the run
    assert bsc.drift_percent(steps, truth) == pytest.approx(10.0, rel=1e-9)
    assert bsc.drift_percent(truth, truth) == pytest.approx(0.0, abs=1e-9)
    assert bsc.drift_percent(steps[:2], truth[:2]) is None


def test_every_step_true_is_the_evaluators_gt_scale_ate(recorded):
    seq, records = recorded
    m = bsc.measure_start(records, seq.ground_truth, 2, 0.01)
    values = score(bs.replay(records, BackendConfig(), 2), seq.ground_truth, 0.01)[0]
    assert m["ate_m"] == values["ate_sim3_m"]  # labelling the frames changes nothing the back end does
    assert m["true_all_m"] == pytest.approx(values["ate_gt_scale_m"], rel=1e-6)
    assert sum(m["frames"].values()) == len(seq) - 3  # a step per frame after the start's first
    assert m["frames"]["with_map"] > 0 and m["frames"]["before_map"] > 0
    assert m["true_all_m"] < m["ate_m"]  # the truth's lengths everywhere leave only the directions' error
    s = bsc.summarise({"2": {**m, "target_m": 0.1}})
    assert s["ate_m"] == pytest.approx(m["ate_m"]) and s["frames"] == m["frames"]
    assert "with the true step lengths" in bsc.line(seq.name, s)
