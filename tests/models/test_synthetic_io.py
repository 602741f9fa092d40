"""Synthetic trajectories and their files: SE(3) validity, the NED convention, the training layout, the clip."""

from __future__ import annotations

from glob import glob
from pathlib import Path

import numpy as np
import pytest

from mvoformer.models.synthetic.__main__ import main
from mvoformer.models.synthetic.camera import MotionKind
from mvoformer.models.synthetic.clip import count_video_frames, render_clip
from mvoformer.models.synthetic.sequence import SequenceSpec, plan_sequence, render_sequence
from mvoformer.models.synthetic.writer import read_pose_file, read_sequence
from mvoformer.runtime.geometry import (camera_to_ned, compose_motions, matrices_to_motions, relative_motions,
                                        tum_to_poses)


@pytest.fixture(scope="module")
def plans() -> dict:
    """60-frame plans (no rendering) of every kind."""
    return {k: plan_sequence(SequenceSpec(k, 60, 120, 160, seed=4)) for k in MotionKind}


def test_poses_are_se3(plans):
    for kind, plan in plans.items():
        for poses in (plan.poses, plan.poses_ned):
            rot = poses[:, :3, :3]
            np.testing.assert_allclose(rot @ rot.transpose(0, 2, 1), np.broadcast_to(np.eye(3), rot.shape), atol=1e-12)
            np.testing.assert_allclose(np.linalg.det(rot), 1.0, atol=1e-12)
            np.testing.assert_array_equal(poses[:, 3], np.broadcast_to([0, 0, 0, 1], (poses.shape[0], 4)))


def test_relative_motions_compose_to_the_poses(plans):
    """[t, rotvec] motions inv(P_i) P_{i+1} (the official pose_quats2motion_ses), chained by right
    multiplication from the first pose (motion_ses2pose_quats), give back every pose."""
    for plan in plans.values():
        ned = plan.poses_ned
        motions = matrices_to_motions(relative_motions(ned))
        np.testing.assert_allclose(compose_motions(motions, start=ned[0]), ned, atol=1e-9)


def test_ned_motions_point_the_right_way(plans):
    drive = matrices_to_motions(relative_motions(plans[MotionKind.DRIVING].poses_ned))
    speed = np.linalg.norm(drive[:, :3], axis=1)
    # NED camera frame: x forward, so a car's motion is almost all +x, with little y (right) or z (down).
    assert np.all(drive[:, 0] > 0.98 * speed) and speed.min() > 0.2
    ned = plans[MotionKind.DRIVING].poses_ned
    assert np.all(ned[:, 2, 3] < -1.0)  # world z is down: the camera rides above the ground
    aerial = plans[MotionKind.AERIAL].poses_ned
    assert np.all(aerial[:, 2, 0] > 0.3)  # the aerial camera's forward axis points down
    assert np.all(aerial[:, 2, 3] < -15.0)


def test_handheld_moves_slowly_in_six_dof(plans):
    m = matrices_to_motions(relative_motions(plans[MotionKind.HANDHELD].poses))
    assert np.linalg.norm(m[:, :3], axis=1).max() < 0.15  # metres per frame
    assert np.rad2deg(np.linalg.norm(m[:, 3:], axis=1)).max() < 5.0  # degrees per frame
    assert np.all(np.abs(m).max(0) > 1e-4)  # every degree of freedom moves


def test_bad_specs_are_rejected():
    with pytest.raises(ValueError, match="n_frames"):
        plan_sequence(SequenceSpec(MotionKind.DRIVING, 1))
    with pytest.raises(ValueError, match="image size"):
        plan_sequence(SequenceSpec(MotionKind.DRIVING, 4, 8, 8))
    with pytest.raises(SystemExit):
        main(["--out", "unused", "--size", "240by320"])


def test_written_layout_reads_back(tmp_path: Path):
    root = tmp_path / "synthetic"
    assert main(["--out", str(root), "--sequences", "2", "--frames", "4", "--size", "48x64,40x56", "--seed", "5",
                 "--kinds", "driving,aerial"]) == 0
    # As Path_set_multi lists it: sorted sequence folders and pose files, paired by position.
    imgs, flows, poses = (sorted(glob(f"{root}/train_{d}/*")) for d in ("img", "flow_sea", "pose"))
    assert [Path(p).name for p in imgs] == ["0000_driving", "0001_aerial"]
    assert [Path(p).name for p in flows] == [Path(p).name for p in imgs]
    assert [Path(p).stem for p in poses] == [Path(p).name for p in imgs]
    for i, (img_dir, name, (h, w)) in enumerate(zip(imgs, ("driving", "aerial"), ((48, 64), (40, 56)))):
        frames = sorted(f for f in Path(img_dir).iterdir() if f.suffix in (".png", ".jpg"))
        flow_files = sorted(Path(flows[i]).glob("*.npy"))
        assert len(frames) == 4 and len(flow_files) == 3
        flow = np.load(flow_files[0])
        assert flow.dtype == np.float32 and flow.shape == (h, w, 2)
        assert np.loadtxt(poses[i]).shape == (4, 7)
        stored = read_sequence(root, Path(img_dir).name)
        ref = render_sequence(SequenceSpec(MotionKind(name), 4, h, w, seed=5 * 100003 + i))
        np.testing.assert_array_equal(stored.images, ref.images)
        np.testing.assert_array_equal(stored.flows, ref.flows)
        np.testing.assert_array_equal(stored.valid, ref.valid)
        np.testing.assert_array_equal(stored.depths, ref.depths)
        np.testing.assert_array_equal(stored.dynamic, ref.dynamic)
        np.testing.assert_allclose(stored.poses_ned, ref.plan.poses_ned, atol=1e-8)
        np.testing.assert_allclose(stored.intrinsics, ref.plan.camera.intrinsics.as_tuple(), rtol=1e-9)
    assert (root / "synthetic_train.json").is_file()


def test_clip_video_and_ground_truth(tmp_path: Path):
    record = render_clip(tmp_path, seed=2, kind="handheld", n_frames=12, size=(96, 128), fps=15.0)
    assert count_video_frames(tmp_path / "clip.mp4") == 12
    tum = np.loadtxt(tmp_path / "groundtruth_tum.txt")
    assert tum.shape == (12, 8)
    np.testing.assert_allclose(tum[:, 0], np.arange(12) / 15.0, atol=1e-9)
    tum_poses = tum_to_poses(tum[:, 1:])
    ned = read_pose_file(tmp_path / "groundtruth_ned.txt")
    np.testing.assert_allclose(camera_to_ned(tum_poses), ned, atol=1e-7)
    plan = plan_sequence(SequenceSpec(MotionKind.HANDHELD, 12, 96, 128, seed=2, fps=15.0))
    np.testing.assert_allclose(ned, plan.poses_ned, atol=1e-8)
    np.testing.assert_allclose(np.loadtxt(tmp_path / "intrinsics.txt"), plan.camera.intrinsics.as_tuple(), rtol=1e-9)
    assert record["frames"] == 12 and (tmp_path / "clip.mp4").stat().st_size < 2_000_000
