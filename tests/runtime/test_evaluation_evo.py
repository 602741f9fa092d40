"""evo 1.38.1's own figures on its test trajectories (../shared/data/evo/README.md), to 1e-6."""

from __future__ import annotations

import pytest

from mvoformer.runtime.evaluation import evaluate
from mvoformer.runtime.trajectory import read_trajectory

TOL = 1e-6  # the README prints 6 decimals


@pytest.fixture(scope="module")
def evo_dir(shared_data):
    return shared_data / "evo"


@pytest.fixture(scope="module")
def kitti(evo_dir):
    return read_trajectory(evo_dir / "KITTI_00_ORB.txt"), read_trajectory(evo_dir / "KITTI_00_gt.txt")


@pytest.fixture(scope="module")
def fr1(evo_dir):
    gt = read_trajectory(evo_dir / "freiburg1_xyz-groundtruth.txt")
    return {name: (read_trajectory(evo_dir / f"freiburg1_xyz-{name}.txt"), gt) for name in ("rgbdslam", "ORB_kf_mono")}


@pytest.mark.parametrize("align, rmse, mean, max_, scale", [
    ("se3", 1.303450, 1.156997, 3.587949, 1.0),          # evo_ape kitti gt est -a
    ("sim3", 0.937709, 0.872693, 2.693500, 1.004698),    # evo_ape kitti gt est -as
])
def test_kitti_00_ape(kitti, align, rmse, mean, max_, scale):
    est, gt = kitti
    r = evaluate(est, gt, align=align)
    assert r["matched"] == 4541 and r["association"] == "index"
    assert r["ate"]["rmse"] == pytest.approx(rmse, abs=TOL)
    assert r["ate"]["mean"] == pytest.approx(mean, abs=TOL)
    assert r["ate"]["max"] == pytest.approx(max_, abs=TOL)
    assert r["alignment"]["scale"] == pytest.approx(scale, abs=TOL)


@pytest.mark.parametrize("name, matched, est_poses, rmse, mean, max_, scale", [
    ("rgbdslam", 785, 788, 0.013389, 0.011987, 0.034846, 1.008001),
    ("ORB_kf_mono", 32, 32, 0.009755, 0.008219, 0.027924, 1.105622),
])
def test_fr1_xyz_ape_sim3(fr1, name, matched, est_poses, rmse, mean, max_, scale):
    est, gt = fr1[name]
    r = evaluate(est, gt, align="sim3")
    assert (r["matched"], r["est_poses"], r["association"]) == (matched, est_poses, "timestamps")
    assert r["ate"]["rmse"] == pytest.approx(rmse, abs=TOL)
    assert r["ate"]["mean"] == pytest.approx(mean, abs=TOL)
    assert r["ate"]["max"] == pytest.approx(max_, abs=TOL)
    assert r["alignment"]["scale"] == pytest.approx(scale, abs=TOL)


def test_fr1_xyz_rpe_delta_one_frame(fr1):
    """evo_rpe tum gt est: no alignment, consecutive pairs, translation part."""
    est, gt = fr1["rgbdslam"]
    r = evaluate(est, gt, align="none", delta=1, delta_unit="frames")
    assert r["rpe"]["pairs"] == 784
    assert r["rpe"]["trans"]["rmse"] == pytest.approx(0.005764, abs=TOL)


@pytest.mark.parametrize("align", ["none", "se3"])  # a rigid alignment leaves relative poses unchanged
def test_kitti_00_rpe_100_m(kitti, align):
    """evo_rpe kitti gt est --delta 100 --delta_unit m."""
    est, gt = kitti
    r = evaluate(est, gt, align=align, delta=100, delta_unit="m")
    assert r["rpe"]["trans"]["rmse"] == pytest.approx(1.193976, abs=TOL)


def test_kitti_00_devkit_figures(kitti):
    """t_rel / r_rel with a rigid alignment (= the devkit on raw poses). Reference: the devkit's Python port
    in TartanVO / MVOFormer (``evaluate_kitti.py``) agreed segment by segment to 0 on the first 1500 frames
    (run by hand, not a dependency); the sequence figures below are ours, over all 3283 segments."""
    est, gt = kitti
    k = evaluate(est, gt, align="se3")["kitti"]
    assert k["segments"] == 3283
    assert k["t_rel_percent"] == pytest.approx(0.699729, abs=TOL)
    assert k["r_rel_deg_per_100m"] == pytest.approx(0.253330, abs=TOL)
