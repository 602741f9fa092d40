"""The evo-style figure page (matplotlib): files by suffix, what each panel holds, the angles it plots."""

import numpy as np
import pytest

from mvoformer.runtime import geometry as G
from mvoformer.runtime.evaluation import EvaluationConfig, compare
from mvoformer.runtime.evaluation.figures import comparison_figure, euler_deg, figure, view_plane
from mvoformer.runtime.trajectory import Trajectory

pytest.importorskip("matplotlib")


def drive(n: int = 60, noise: float = 0.0) -> Trajectory:
    """A camera driving forward (+z) on a gentle left curve, level (camera y down = world y)."""
    k = np.arange(n, dtype=np.float64)
    yaw = -0.01 * k
    rot = G.rotvec_to_matrix(np.stack([np.zeros(n), yaw, np.zeros(n)], axis=1))
    pos = np.stack([np.cumsum(np.sin(yaw)), np.zeros(n), np.cumsum(np.cos(yaw))], axis=1)
    pos += np.random.default_rng(0).normal(0, noise, pos.shape)
    return Trajectory(G.se3(rot, pos), k / 10.0, "camera")


def test_zyx_angles_rebuild_their_rotation_and_unwrap():
    r = G.rotvec_to_matrix(np.array([[0.1, -0.2, 0.3]]))
    roll, pitch, yaw = np.radians(euler_deg(r)[0])
    about = lambda axis, a: G.rotvec_to_matrix(np.array([np.eye(3)[axis] * a]))[0]  # noqa: E731
    np.testing.assert_allclose(about(2, yaw) @ about(1, pitch) @ about(0, roll), r[0], atol=1e-12)
    turning = G.rotvec_to_matrix(np.stack([np.zeros(50), np.zeros(50), np.linspace(0, 2 * np.pi, 50)], axis=1))
    assert np.all(np.diff(euler_deg(turning)[:, 2]) > 0)  # a full turn about z: yaw grows past 180, no jump


def test_the_view_of_a_level_drive_is_the_ground_plane():
    assert view_plane(drive()) == (0, 2)  # x and z: the cameras' y (down) is the world's y


@pytest.mark.parametrize("suffix, magic", [(".png", b"\x89PNG"), (".pdf", b"%PDF"), (".svg", b"<?xml")])
def test_a_comparison_page_in_every_format(tmp_path, suffix, magic):
    gt = drive()
    est = drive(noise=0.05)
    c = compare(est, gt, EvaluationConfig())
    out = comparison_figure(tmp_path / f"ate{suffix}", c, "a drive")
    data = out.read_bytes()
    assert data.startswith(magic) and len(data) > 20_000
    if suffix == ".svg":
        text = data.decode()
        for words in ("coloured by ATE", "rmse", "median", "mean", "std", "roll, pitch, yaw", "ATE (m)"):
            assert words in text, words


def test_without_ground_truth_the_units_are_arbitrary(tmp_path):
    text = figure(tmp_path / "t.svg", drive(), title="no reference").read_text()
    assert "arbitrary units" in text and "no ground truth" in text and "ATE (" not in text


def test_png_size(tmp_path):
    import cv2

    image = cv2.imread(str(figure(tmp_path / "t.png", drive())))
    assert image.shape[:2] == (1045, 1430)  # 13 x 9.5 inches at 110 dpi
