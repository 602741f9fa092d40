"""Trajectory files: round trips, the streaming writer, conventions and one-line format errors."""

from __future__ import annotations

import numpy as np
import pytest

from mvoformer.runtime import geometry as G
from mvoformer.runtime.trajectory import (Convention, Trajectory, TrajectoryFormat, TrajectoryFormatError,
                                          TrajectoryWriter, detect_format, read_euroc, read_kitti, read_tartanair,
                                          read_trajectory, read_tum, write_kitti, write_tartanair, write_tum)


def random_poses(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    rot = G.rotvec_to_matrix(rng.normal(scale=0.8, size=(n, 3)))
    return G.se3(rot, rng.normal(scale=5.0, size=(n, 3)))


@pytest.fixture
def traj() -> Trajectory:
    return Trajectory(random_poses(20), 1305031102.160407 + 0.033 * np.arange(20), Convention.CAMERA)


def test_tum_round_trip_with_header(tmp_path, traj):
    path = tmp_path / "est.txt"
    write_tum(path, traj, header=["mvoformer test", "second line"])
    lines = path.read_text().splitlines()
    assert lines[:3] == ["# mvoformer test", "# second line", "# convention: camera"]
    back = read_tum(path)
    assert back.convention == "camera"  # read back from the header
    np.testing.assert_allclose(back.poses, traj.poses, atol=2e-9)
    np.testing.assert_allclose(back.timestamps, traj.timestamps, atol=1e-9, rtol=0)


def test_kitti_round_trip(tmp_path, traj):
    path = tmp_path / "poses.txt"
    write_kitti(path, traj)
    assert all(len(line.split()) == 12 for line in path.read_text().splitlines())
    back = read_kitti(path)
    assert back.timestamps is None and back.convention == "camera"
    np.testing.assert_allclose(back.poses, traj.poses, rtol=1e-9, atol=1e-12)


def test_tartanair_written_in_ned(tmp_path, traj):
    """pose_left.txt is NED: camera poses are converted on writing and read back as NED."""
    path = tmp_path / "pose_left.txt"
    write_tartanair(path, traj, header=["from a test"])
    assert "# convention: ned" in path.read_text()
    back = read_tartanair(path)
    assert back.convention == "ned"
    np.testing.assert_allclose(back.poses, G.camera_to_ned(traj.poses), atol=2e-9)
    np.testing.assert_allclose(back.to_convention("camera").poses, traj.poses, atol=2e-9)


def test_euroc_csv(tmp_path):
    poses = random_poses(5, seed=3)
    q = G.matrix_to_quat(poses[:, :3, :3])  # x y z w
    ns = 1403715273262142976 + 50_000_000 * np.arange(5, dtype=np.int64)
    rows = ["#timestamp, p_RS_R_x [m], p_RS_R_y [m], p_RS_R_z [m], q_RS_w [], q_RS_x [], q_RS_y [], q_RS_z [], v_x"]
    for t, p, qq in zip(ns, poses[:, :3, 3], q):
        rows.append(",".join([str(t), *(f"{v:.12f}" for v in p), *(f"{v:.12f}" for v in (qq[3], *qq[:3])), "0.1"]))
    path = tmp_path / "data.csv"
    path.write_text("\n".join(rows) + "\n")
    back = read_euroc(path)
    assert back.convention == "body"
    np.testing.assert_allclose(back.timestamps, ns * 1e-9, rtol=0, atol=1e-6)
    np.testing.assert_allclose(back.poses, poses, atol=1e-10)
    assert detect_format(path) is TrajectoryFormat.EUROC


def test_streaming_writer_leaves_a_valid_file_after_every_pose(tmp_path, traj):
    path = tmp_path / "stream.txt"
    with TrajectoryWriter(path, "tum", header=["live"]) as writer:
        for i in range(5):
            writer.write(traj.poses[i], float(traj.timestamps[i]))
            partial = read_tum(path)  # what a crash at this point would leave behind
            assert len(partial) == i + 1
            np.testing.assert_allclose(partial.poses, traj.poses[: i + 1], atol=2e-9)
    with TrajectoryWriter(tmp_path / "k.txt", "kitti", convention="ned") as writer:
        writer.write(G.camera_to_ned(traj.poses[:1])[0])
    np.testing.assert_allclose(read_kitti(tmp_path / "k.txt").poses[0], traj.poses[0], atol=1e-8)
    with pytest.raises(TrajectoryFormatError, match="TUM needs a timestamp"):
        TrajectoryWriter(tmp_path / "t.txt", "tum").write(np.eye(4))


@pytest.mark.parametrize("fmt, columns", [("tum", 8), ("kitti", 12), ("tartanair", 7)])
def test_detect_format(tmp_path, traj, fmt, columns):
    path = tmp_path / f"{fmt}.txt"
    {"tum": write_tum, "kitti": write_kitti, "tartanair": write_tartanair}[fmt](path, traj)
    assert detect_format(path).value == fmt
    assert len(read_trajectory(path)) == 20


BAD_FILES = [
    ("", "empty file"),
    ("# only a comment\n\n", "empty file"),
    ("1 2 3 4 5 6 7 1\n2 0 0 0 0 0 1\n", ":2: TUM needs 8 numbers per line, got 7"),
    ("1 2 3 4 5 6 7 1\n2 0 0 x 0 0 0 1\n", ":2: 'x' is not a number"),
    ("# c\n1 2 3 nan 0 0 0 1\n", ":2: non-finite value"),
    ("1 0 0 0 0 0 0 1\n2 0 0 0 0 0 0 0\n", ":2: quaternion [0.0, 0.0, 0.0, 0.0] cannot be normalised"),
]


@pytest.mark.parametrize("text, message", BAD_FILES)
def test_tum_errors_name_file_and_line(tmp_path, text, message):
    path = tmp_path / "bad.txt"
    path.write_text(text)
    with pytest.raises(TrajectoryFormatError) as info:
        read_tum(path)
    assert str(path) in str(info.value) and message in str(info.value)
    assert "\n" not in str(info.value)


def test_other_errors(tmp_path):
    with pytest.raises(TrajectoryFormatError, match="missing.txt: file not found"):
        read_tum(tmp_path / "missing.txt")
    bad = tmp_path / "k.txt"
    bad.write_text("2 0 0 0 0 2 0 0 0 0 2 0\n")  # a scaled matrix is not a pose
    with pytest.raises(TrajectoryFormatError, match=r"k.txt:1: the 3x3 block is not a rotation"):
        read_kitti(bad)
    odd = tmp_path / "odd.txt"
    odd.write_text("1 2 3 4 5\n")
    with pytest.raises(TrajectoryFormatError, match="odd.txt:1: cannot tell the format from 5 columns"):
        read_trajectory(odd)
    with pytest.raises(TrajectoryFormatError, match="EuRoC csv needs at least 8 numbers per line, got 4"):
        (tmp_path / "e.csv").write_text("1,2,3,4\n")
        read_euroc(tmp_path / "e.csv")


def test_trajectory_validation():
    with pytest.raises(TrajectoryFormatError, match="shape"):
        Trajectory(np.zeros((3, 3, 4)))
    with pytest.raises(TrajectoryFormatError, match="3 poses but 2 timestamps"):
        Trajectory(np.tile(np.eye(4), (3, 1, 1)), np.arange(2.0))
    with pytest.raises(TrajectoryFormatError, match="unknown convention 'enu'"):
        Trajectory(np.tile(np.eye(4), (1, 1, 1)), convention="enu")
    t = Trajectory(np.tile(np.eye(4), (4, 1, 1)), np.arange(4.0))
    assert not t.poses.flags.writeable and len(t.subset([3, 1])) == 2
    assert t.subset([3, 1]).timestamps.tolist() == [3.0, 1.0]
