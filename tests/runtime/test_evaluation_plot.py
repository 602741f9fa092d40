"""The OpenCV top-down plot: plane choice, equal aspect, what is drawn where."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from mvoformer.runtime.evaluation import EvaluationError
from mvoformer.runtime.evaluation.plot import EST_COLOURS, GT_COLOUR, choose_plane, nice_step, plot_trajectories


def test_choose_plane_takes_the_two_largest_extents():
    pts = np.array([[0, 0, 0], [10, 0.1, 50], [5, -0.2, 20]], dtype=float)  # a KITTI-like drive in x-z
    assert choose_plane(pts) == (0, 2)
    assert choose_plane(pts[:, [2, 0, 1]]) == (0, 1)


def test_nice_steps():
    assert [nice_step(s) for s in (600.0, 0.7, 12.0)] == [100.0, 0.2, 2.0]


def colour_mask(img, colour, tol=10):
    return np.all(np.abs(img.astype(int) - np.array(colour)) <= tol, axis=2)


def test_plot_draws_both_curves_in_equal_aspect(tmp_path):
    t = np.linspace(0, 2 * np.pi, 400)
    gt = np.stack([10 * np.cos(t), 0.01 * t, 5 * np.sin(t)], axis=1)  # an ellipse 20 x 10 m in x-z
    est = gt + np.array([0.0, 0.0, 0.3])
    path = plot_trajectories(tmp_path / "p.png", gt, [("mine", est)], title="test", size=(800, 700))
    img = cv2.imread(str(path))
    assert img.shape == (700, 800, 3)
    gt_mask, est_mask = colour_mask(img, GT_COLOUR), colour_mask(img, EST_COLOURS[0])
    assert gt_mask.sum() > 500 and est_mask.sum() > 500
    legend = np.zeros_like(est_mask)
    legend[:130, :300] = True  # the legend box holds a sample of each colour
    ys, xs = np.nonzero(est_mask & ~legend)
    # an ellipse 20 m wide and 10 m tall (+ line width) keeps its 2:1 shape: equal aspect
    assert (xs.max() - xs.min()) / (ys.max() - ys.min()) == pytest.approx(2.0, rel=0.05)
    # the vertical world axis points up: the estimate (z + 0.3) lies above the GT at the top of the ellipse
    est_top = np.nonzero(est_mask[:, 395:405].any(axis=1))[0].min()
    gt_top = np.nonzero(gt_mask[:, 395:405].any(axis=1))[0].min()
    assert est_top < gt_top


def test_plot_to_a_missing_folder_is_a_one_line_error(tmp_path):
    pts = np.random.default_rng(0).normal(size=(10, 3))
    with pytest.raises(EvaluationError, match="could not write the plot"):
        plot_trajectories(tmp_path / "nope" / "p.png", pts, [("e", pts)])
