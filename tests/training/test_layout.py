"""Dataset index: the official layout, targets as the official get_pose_data, every error before training."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from mvoformer.models.training.config import DataConfig, DatasetSpec, TrainingFlow
from mvoformer.models.training.layout import TrainingDataError, get_pose_targets, index_datasets

POSE_STD = np.array([0.13, 0.13, 0.13, 0.013, 0.013, 0.013])


def data(root, **kw) -> DataConfig:
    spec = kw.pop("spec", {})
    return DataConfig(datasets=(DatasetSpec(path=str(root), **spec),), **kw)


def official_get_pose_data(rows: np.ndarray) -> np.ndarray:
    """VODataest.get_pose_data, rewritten with scipy for the comparison (float32 read, float64 maths)."""
    from scipy.spatial.transform import Rotation

    rows = rows.astype(np.float32)
    mats = []
    for r in rows:
        m = np.eye(4)
        m[:3, :3] = Rotation.from_quat(r[3:7]).as_matrix()
        m[:3, 3] = r[:3]
        mats.append(m)
    motions = []
    for a, b in zip(mats[:-1], mats[1:]):
        m = np.linalg.inv(a) @ b
        motions.append(np.concatenate([m[:3, 3], Rotation.from_matrix(m[:3, :3]).as_rotvec()]))
    motions = np.asarray(motions).astype(np.float32) / POSE_STD
    motions[:, :3] /= np.linalg.norm(motions[:, :3], axis=1).reshape(-1, 1) + 1e-15
    return motions


def test_targets_are_the_official_ones():
    rng = np.random.default_rng(0)
    q = rng.normal(size=(20, 4))
    unit = q / np.linalg.norm(q, axis=1, keepdims=True)
    rows = np.concatenate([np.cumsum(rng.normal(size=(20, 3)), axis=0), unit], 1)
    motions, targets = get_pose_targets(rows)
    assert motions.dtype == np.float32 and targets.dtype == np.float64
    assert np.allclose(targets, official_get_pose_data(rows), atol=2e-6)
    assert np.allclose(np.linalg.norm(targets[:, :3], axis=1), 1.0)


def test_index_of_a_toy_dataset(toy):
    index = index_datasets(data(toy))
    assert [s.name for s in index.sequences] == ["0000_toy", "0001_toy"]
    seq = index.sequences[0]
    assert seq.size == (48, 64) and seq.pairs == 5 and seq.intrinsics == (51.2, 51.2, 32.0, 24.0)
    assert len(seq.flows) == 5 and seq.targets.shape == (5, 6)
    assert index.pairs == 10 and len(index.items()) == 10


def test_repeat_type_and_explicit_intrinsics(toy):
    index = index_datasets(data(toy, spec={"type": "tartanair", "repeat": 3}))
    assert len(index.items()) == 30 and index.sequences[0].intrinsics == (320.0, 320.0, 320.0, 240.0)
    index = index_datasets(data(toy, spec={"intrinsics": (10.0, 11.0, 5.0, 6.0)}))
    assert index.sequences[1].intrinsics == (10.0, 11.0, 5.0, 6.0)


def test_glob_of_roots(tmp_path):
    from tests.support.toy_dataset import write_toy_dataset

    for name in ("a", "b"):
        write_toy_dataset(tmp_path / "many" / name, sequences=1, frames=3)
    assert len(index_datasets(data(tmp_path / "many" / "*")).sequences) == 2


def test_synthetic_writer_layout_is_read(tmp_path):
    writer = pytest.importorskip("mvoformer.models.synthetic.writer")
    root = tmp_path / "syn"
    writer.write_dataset(root, 1, 4, sizes=((32, 48),), seed=3, depth=False, masks=False)
    index = index_datasets(data(root))
    stored = writer.read_sequence(root, index.sequences[0].name)
    seq = index.sequences[0]
    assert seq.size == (32, 48) and len(seq.flows) == 3
    assert np.allclose(seq.intrinsics, stored.intrinsics)
    ned = stored.poses_ned
    motion = np.linalg.inv(ned[0]) @ ned[1]
    assert np.allclose(seq.motions[0, :3], motion[:3, 3], atol=1e-5)


def expect(config: DataConfig, *words: str) -> None:
    with pytest.raises(TrainingDataError) as info:
        index_datasets(config)
    message = str(info.value)
    assert "\n" not in message and all(w in message for w in words), message


def test_missing_folders(toy, tmp_path):
    expect(data(tmp_path / "nowhere"), "no such folder", "nowhere")
    expect(data(toy, split="test"), "test_img", "missing folder")
    expect(data(toy, flow_dir="flow_gt"), "train_flow_gt", "missing folder")
    expect(DataConfig(), "data.datasets is empty")
    # Without stored flow the flow folder is not needed.
    assert index_datasets(data(toy, flow_dir="flow_gt", flow=TrainingFlow.DIS)).pairs == 10


def test_mismatched_counts(toy):
    (toy / "train_pose" / "0001_toy.txt").unlink()
    expect(data(toy), "2 sequence folders", "1 pose files")


def test_missing_flow_file(toy):
    (toy / "train_flow_sea" / "0000_toy" / "000004.npy").unlink()
    expect(data(toy), "0000_toy", "4 flows for 6 frames")


def test_missing_frame_vs_poses(toy):
    (toy / "train_img" / "0001_toy" / "000005.png").unlink()
    expect(data(toy, flow=TrainingFlow.DIS), "0001_toy.txt", "6 poses for 5 frames")


def test_non_finite_and_bad_poses(toy):
    path = toy / "train_pose" / "0000_toy.txt"
    rows = np.loadtxt(path)
    rows[3, 1] = np.nan
    np.savetxt(path, rows)
    expect(data(toy), "0000_toy.txt", "pose row 4 is not finite")
    rows[3, 1] = 0
    rows[2, 3:] = 0
    np.savetxt(path, rows)
    expect(data(toy), "pose row 3 has a zero quaternion")
    np.savetxt(path, rows[:, :6])
    expect(data(toy), "expected 7 columns")


def test_bad_flow_and_frame_sizes(toy):
    np.save(toy / "train_flow_sea" / "0000_toy" / "000002.npy", np.zeros((48, 60, 2), np.float32))
    expect(data(toy), "000002.npy", "48 x 64 x 2")
    cv2.imwrite(str(toy / "train_img" / "0001_toy" / "000003.png"), np.zeros((40, 64, 3), np.uint8))
    expect(data(toy, flow=TrainingFlow.DIS), "000003.png", "64x40 differs")


def test_missing_intrinsics(toy):
    (toy / "train_img" / "0001_toy" / "intrinsics.txt").unlink()
    expect(data(toy), "intrinsics.txt: missing", "type")
    (toy / "train_img" / "0001_toy" / "intrinsics.txt").write_text("1 2 3\n")
    expect(data(toy), "4 numbers")


def test_too_short_sequence(toy):
    for p in sorted((toy / "train_img" / "0000_toy").glob("*.png"))[1:]:
        p.unlink()
    expect(data(toy), "0000_toy", "1 frames")


def test_fingerprint_changes_with_the_data(toy):
    a = index_datasets(data(toy)).fingerprint()
    assert a == index_datasets(data(toy)).fingerprint()
    assert a != index_datasets(data(toy, spec={"repeat": 2})).fingerprint()
