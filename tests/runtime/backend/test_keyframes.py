"""A pending frame's final pose rests on the landmarks both keyframes around it saw, where there are enough;
and its pose between them is the SE(3) blend of what each keyframe carries."""

import numpy as np

from mvoformer.runtime import geometry as G
from mvoformer.runtime.backend.keyframes import Keyframe, Pending, interpolate, pending_poses


def keyframe(frame: int, ids, pose=None) -> Keyframe:
    ids = np.asarray(ids, np.int64)
    return Keyframe(frame, np.eye(4) if pose is None else pose, ids, np.zeros((ids.size, 2)), np.ones(ids.size),
                    np.eye(4), 1)


def test_solved_on_the_tracks_both_keyframes_saw_with_landmarks():
    before, after = keyframe(0, range(0, 30)), keyframe(4, range(10, 40))
    ids = np.arange(5, 35)
    p = Pending(None, before, np.eye(4), ids, np.c_[ids, ids].astype(float))
    landmarks = {i: np.zeros(3) for i in range(0, 40) if i != 12}  # track 12 has no landmark
    assert p.solve_on(landmarks, 15)[0] is ids  # no keyframe after it yet: every track it saw
    p.bracket(after)
    got, xy = p.solve_on(landmarks, 15)
    expected = np.array([i for i in range(10, 30) if i != 12])  # in both keyframes, with a landmark
    np.testing.assert_array_equal(got, expected)
    np.testing.assert_array_equal(xy[:, 0], expected)
    got, _ = p.solve_on(landmarks, 20)  # 19 shared: too few, so all it saw
    np.testing.assert_array_equal(got, ids)


def test_the_blend_follows_the_geodesic_between_the_two_keyframes():
    a = np.eye(4)
    b = G.se3(G.rotvec_to_matrix(np.array([[0.0, 0.2, 0.0]])), np.array([[1.0, 0.0, 2.0]]))[0]
    mid = interpolate(a, b, 0.5)
    np.testing.assert_allclose(G.matrix_to_rotvec(mid[None, :3, :3])[0], [0.0, 0.1, 0.0], atol=1e-12)
    np.testing.assert_allclose(mid[:3, 3], [0.5, 0.0, 1.0])
    np.testing.assert_allclose(interpolate(a, b, 1.0), b, atol=1e-12)


def test_a_batch_of_pending_frames_gets_each_frame_s_own_pose_bit_for_bit():
    """`pending_poses` (the stage's ``peek``, one batch) gives every frame what `Pending.pose` gives it."""
    rng = np.random.default_rng(0)
    pose = lambda: G.motions_to_matrices(rng.normal(size=(1, 6)))[0]  # noqa: E731
    before, after = keyframe(0, range(5), pose()), keyframe(6, range(5), pose())
    pending = []
    for frame in range(1, 9):
        p = Pending(type("R", (), {"index": frame})(), before if frame < 6 else after, pose(), np.arange(5),
                    np.zeros((5, 2)))
        if frame < 6:
            p.bracket(after)  # the frames between the two keyframes blend both
        pending.append(p)
    assert np.array_equal(pending_poses(pending), np.stack([p.pose() for p in pending]))
    a, b = pending_poses(pending[:3]), pending_poses(pending[3:6])
    assert np.array_equal(interpolate(a, b, np.array([0.1, 0.5, 0.9]))[1], interpolate(a[1], b[1], 0.5))
