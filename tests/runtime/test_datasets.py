"""Dataset readers on the shared recordings and on tiny layouts built here."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from mvoformer.runtime import geometry as G
from mvoformer.runtime.datasets import DatasetError, DatasetKind, detect_kind, read_dataset
from mvoformer.runtime.trajectory import Trajectory, read_tum, write_kitti, write_tum

T_BS = np.array([[0.0148655429818, -0.999880929698, 0.00414029679422, -0.0216401454975],
                 [0.999557249008, 0.0149672133247, 0.025715529948, -0.064676986768],
                 [-0.0257744366974, 0.00375618835797, 0.999660727178, 0.00981073058949],
                 [0.0, 0.0, 0.0, 1.0]])


def write_images(folder, names, size=(6, 8)):
    folder.mkdir(parents=True, exist_ok=True)
    for name in names:
        cv2.imwrite(str(folder / name), np.full(size, 100, np.uint8))


def poses(n, seed=0):
    rng = np.random.default_rng(seed)
    return G.se3(G.rotvec_to_matrix(rng.normal(scale=0.3, size=(n, 3))), rng.normal(size=(n, 3)))


# --------------------------------------------------------------------------------------- shared data


def test_shared_kitti_seq1(shared_data):
    seq = read_dataset(shared_data / "kitti_seq1")
    assert seq.kind is DatasetKind.KITTI and len(seq) == 51
    assert seq.intrinsics == (707.0912, 707.0912, 601.8873, 183.1104)
    assert seq.image_size == (370, 1226) and seq.distortion is None
    np.testing.assert_allclose(seq.timestamps, 0.1 * np.arange(51), atol=1e-12)
    gt = seq.ground_truth
    assert len(gt) == 51 and gt.convention == "camera"
    np.testing.assert_array_equal(gt.timestamps, seq.timestamps)
    assert gt.positions[1].tolist() == pytest.approx([-1.401751e-02, -2.820321e-02, 1.198998e00])
    assert seq.frames[0].name == "000000.png" and seq.frames[-1].name == "000050.png"


def test_shared_euroc_micro(shared_data):
    root = shared_data / "euroc_v101_micro"
    seq = read_dataset(root)
    assert seq.kind is DatasetKind.EUROC and len(seq) == 95
    assert seq.intrinsics == (458.654, 457.296, 367.215, 248.375)
    assert seq.distortion == (-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05)
    assert seq.image_size == (480, 752)
    assert seq.timestamps[0] == pytest.approx(1403715273.262142976, abs=1e-6)
    assert np.all(np.diff(seq.timestamps) > 0.04)
    assert all(f.exists() for f in seq.frames)
    body = read_tum(root / "groundtruth_body_tum.txt")
    gt = seq.ground_truth
    assert gt.convention == "camera" and len(gt) == len(body) == 105
    np.testing.assert_allclose(gt.poses, body.poses @ T_BS, atol=1e-12)  # T_WC = T_WB T_BS
    np.testing.assert_allclose(gt.timestamps, body.timestamps)


# ------------------------------------------------------------------------------------ built layouts


def test_kitti_layout_labelled_calib_and_gt_file(tmp_path):
    root = tmp_path / "05"
    write_images(root / "image_0", [f"{i:06d}.png" for i in range(4)])
    rows = [f"P{k}: " + " ".join(str(v) for v in [700 + k, 0, 600 + k, 0, 0, 710 + k, 180 + k, 0, 0, 0, 1, 0])
            for k in range(4)]
    (root / "calib.txt").write_text("\n".join(rows) + "\n")
    (root / "times.txt").write_text("0.0\n0.103\n0.207\n0.31\n")
    gt_file = tmp_path / "poses_05.txt"
    write_kitti(gt_file, Trajectory(poses(4)))
    seq = read_dataset(root, gt=gt_file)
    assert seq.intrinsics == (700.0, 710.0, 600.0, 180.0)  # image_0 -> P0
    assert seq.image_size == (6, 8) and seq.timestamps.tolist() == [0.0, 0.103, 0.207, 0.31]
    np.testing.assert_allclose(seq.ground_truth.poses, poses(4), atol=1e-8)
    np.testing.assert_array_equal(seq.ground_truth.timestamps, seq.timestamps)
    write_kitti(tmp_path / "short.txt", Trajectory(poses(3)))
    with pytest.raises(DatasetError, match=r"short.txt: 3 poses for 4 frames"):
        read_dataset(root, gt=tmp_path / "short.txt")
    write_images(root / "image_2", [f"{i:06d}.png" for i in range(4)])
    assert read_dataset(root, "kitti").intrinsics == (702.0, 712.0, 602.0, 182.0)  # image_2 -> P2
    (root / "times.txt").write_text("0.0\n0.1\n")
    with pytest.raises(DatasetError, match=r"times.txt: 2 timestamps for 4 frames"):
        read_dataset(root)
    (root / "calib.txt").unlink()
    with pytest.raises(DatasetError, match=r"calib.txt: missing \(KITTI calibration\)"):
        read_dataset(root)


def test_tum_layout_camera_by_name(tmp_path):
    root = tmp_path / "rgbd_dataset_freiburg2_desk"
    names = [f"rgb/{1311868164.3 + 0.033 * i:.6f}.png" for i in range(3)]
    write_images(root / "rgb", [n[4:] for n in names])
    (root / "rgb.txt").write_text("# color images\n# file: x\n# timestamp filename\n"
                                  + "".join(f"{n[4:-4]} {n}\n" for n in names))
    write_tum(root / "groundtruth.txt", Trajectory(poses(10), 1311868164.2 + 0.01 * np.arange(10)))
    seq = read_dataset(root)
    assert seq.kind is DatasetKind.TUM and len(seq) == 3
    assert seq.intrinsics == (520.9, 521.0, 325.1, 249.7) and len(seq.distortion) == 5
    assert seq.timestamps[1] == pytest.approx(1311868164.333)
    assert len(seq.ground_truth) == 10 and seq.ground_truth.convention == "camera"
    assert read_dataset(root, camera="fr3").distortion is None
    assert read_dataset(root, camera="fr1").intrinsics == (517.3, 516.5, 318.6, 255.3)
    (root / "rgb.txt").unlink()
    with pytest.raises(DatasetError, match=r"rgb.txt: missing \(TUM RGB-D frame list\)"):
        read_dataset(root, "tum")


def test_tartanair_layout(tmp_path):
    root = tmp_path / "P000"
    write_images(root / "image_left", [f"{i:06d}_left.png" for i in range(5)], size=(48, 64))
    gt_ned = poses(5)
    (root / "pose_left.txt").write_text("".join(" ".join(f"{v:.10f}" for v in row) + "\n"
                                                for row in G.poses_to_tum(gt_ned)))
    seq = read_dataset(root)
    assert seq.kind is DatasetKind.TARTANAIR and len(seq) == 5
    assert seq.intrinsics == (320.0, 320.0, 320.0, 240.0) and seq.image_size == (48, 64)
    assert seq.timestamps.tolist() == [0.0, 1.0, 2.0, 3.0, 4.0]
    assert seq.ground_truth.convention == "ned"
    np.testing.assert_allclose(seq.ground_truth.poses, gt_ned, atol=1e-9)
    (root / "pose_left.txt").write_text("0 0 0 0 0 0 1\n")
    with pytest.raises(DatasetError, match="pose_left.txt: 1 poses for 5 frames"):
        read_dataset(root)


def test_euroc_layout_with_state_groundtruth(tmp_path):
    root = tmp_path / "MH_01_easy"
    cam = root / "mav0" / "cam0"
    stamps = [1403636579758555392 + 50_000_000 * i for i in range(3)]
    write_images(cam / "data", [f"{s}.png" for s in stamps])
    (cam / "data.csv").write_text("#timestamp [ns],filename\n" + "".join(f"{s},{s}.png\n" for s in stamps))
    t_bs = ",\n         ".join(", ".join(repr(float(v)) for v in row) for row in T_BS)
    (cam / "sensor.yaml").write_text(
        "%YAML:1.0\nsensor_type: camera\nT_BS:\n  cols: 4\n  rows: 4\n  data: [" + t_bs + "]\n"
        "rate_hz: 20\nresolution: [8, 6]\ncamera_model: pinhole\n"
        "intrinsics: [458.654, 457.296, 367.215, 248.375] #fu, fv, cu, cv\n"
        "distortion_model: radial-tangential\ndistortion_coefficients: [-0.28, 0.07, 0.0002, 1.7e-05]\n")
    body = poses(6, seed=2)
    q = G.matrix_to_quat(body[:, :3, :3])
    gt_dir = root / "mav0" / "state_groundtruth_estimate0"
    gt_dir.mkdir()
    (gt_dir / "data.csv").write_text("#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], "
                                     "q_RS_y [], q_RS_z []\n" + "".join(
        f"{stamps[0] + 25_000_000 * i}," + ",".join(f"{v:.12f}" for v in (*body[i, :3, 3], q[i, 3], *q[i, :3])) + "\n"
        for i in range(6)))
    seq = read_dataset(root)
    assert detect_kind(root) is DatasetKind.EUROC and seq.name == "MH_01_easy" and len(seq) == 3
    assert seq.image_size == (6, 8) and seq.distortion == (-0.28, 0.07, 0.0002, 1.7e-05)
    np.testing.assert_allclose(seq.ground_truth.poses, body @ T_BS, atol=1e-10)
    assert read_dataset(root / "mav0").name == "MH_01_easy"  # mav0 itself works too
    (cam / "sensor.yaml").unlink()
    with pytest.raises(DatasetError, match=r"sensor.yaml: missing \(EuRoC camera calibration\)"):
        read_dataset(root)


def test_unknown_layouts(tmp_path):
    with pytest.raises(DatasetError, match="not a known layout"):
        read_dataset(tmp_path)
    with pytest.raises(DatasetError, match=r"nothing: missing \(dataset folder\)"):
        read_dataset(tmp_path / "nothing")
    with pytest.raises(DatasetError, match="unknown dataset kind 'kitty'"):
        read_dataset(tmp_path, "kitty")
    (tmp_path / "image_2").mkdir()
    with pytest.raises(DatasetError, match=r"image_2: no images \(KITTI frames\)"):
        read_dataset(tmp_path)
