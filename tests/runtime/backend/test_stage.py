"""The back end on sequences with known poses, rendered by our generator and tracked by the bundled default
model (DIS flow + the pose network, torch-free): one consistent scale where the raw chain has none, pure
rotation and standstill keep the scale, memory stays flat over a stream longer than the window, and
without GTSAM the run says so in one line and chains the network's motions."""

from __future__ import annotations

import subprocess
import sys
import tracemalloc
from pathlib import Path

import cv2
import numpy as np
import pytest

from mvoformer.models.synthetic.camera import MotionKind
from mvoformer.models.synthetic.render import render
from mvoformer.models.synthetic.sequence import SequenceSpec, plan_sequence
from mvoformer.runtime import geometry as G
from mvoformer.runtime.camera import Intrinsics
from mvoformer.runtime.backend.keyframes import Keyframe, interpolate
from mvoformer.runtime.backend.stage import BackendConfig, BundleAdjustment
from mvoformer.runtime.backend.tracks import TrackConfig, Tracks
from mvoformer.runtime.backend.window import WindowConfig
from mvoformer.runtime.frames import FrameSource
from mvoformer.runtime.odometry import Odometry
from mvoformer.runtime.pose_chain import PoseChain
from mvoformer.runtime.stage import view_size

ROOT = Path(__file__).resolve().parents[3]
SAMPLE = ROOT / "benchmarks" / "sample"


def pan(degrees: float) -> np.ndarray:
    """(3, 3) rotation about the camera's y axis (down): turning right."""
    return G.rotvec_to_matrix(np.array([[0.0, np.radians(degrees), 0.0]]))[0]


def track(plan, poses: np.ndarray, backend: str | BundleAdjustment = "ba") -> tuple[np.ndarray, np.ndarray]:
    """Render the plan's scene at ``poses`` and track it -> (N, 4, 4) poses, and the raw motions chained."""
    k = plan.camera.intrinsics
    vo = Odometry(intrinsics=(k.fx, k.fy, k.cx, k.cy), backend=backend)
    out = []
    for i, pose in enumerate(poses):
        rgb = render(plan.scene, plan.camera, pose, min(i, len(plan.poses) - 1), 1)[0]
        out += vo.track(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR), i / 10.0)
    out += vo.finish()
    assert [p.timestamp for p in out] == [i / 10.0 for i in range(len(poses))]  # every frame, in order
    chain = PoseChain()
    raw = [chain.pose] + [chain.step(p.motion) for p in out[1:]]
    return np.stack([p.matrix for p in out]), np.stack(raw)


def steps(poses: np.ndarray) -> np.ndarray:
    return np.linalg.norm(np.diff(poses[:, :3, 3], axis=0), axis=1)


def rotation_errors(est: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """(N - 1,) degrees between estimated and true frame-to-frame rotations."""
    e, g = G.relative_motions(est), G.relative_motions(gt)
    return np.degrees(np.linalg.norm(G.matrix_to_rotvec(np.transpose(g[:, :3, :3], (0, 2, 1)) @ e[:, :3, :3]), axis=1))


def scale_spread(est: np.ndarray, gt: np.ndarray, window: int = 5) -> float:
    """Spread (std / median) of the estimated-to-true length ratio of 5-frame stretches: 0 for one scale."""
    kernel = np.ones(window)
    ratio = np.convolve(steps(est), kernel, "valid") / np.convolve(steps(gt), kernel, "valid")
    return float(np.std(ratio) / np.median(ratio))


@pytest.mark.parametrize("kind, seed", [(MotionKind.AERIAL, 9002), (MotionKind.HANDHELD, 9001)])
def test_one_consistent_scale_where_the_raw_chain_has_none(kind, seed):
    plan = plan_sequence(SequenceSpec(kind, 40, 240, 320, seed, fps=10.0))
    est, raw = track(plan, plan.poses)
    ba, chained = scale_spread(est, plan.poses), scale_spread(raw, plan.poses)
    assert ba < 0.05, ba  # measured 0.009 (aerial) and 0.011 (hand-held)
    assert chained > 3 * ba, (chained, ba)  # the network's lengths: 0.15 and 0.26


@pytest.fixture(scope="module")
def road():
    return plan_sequence(SequenceSpec(MotionKind.DRIVING, 60, 240, 320, 9003, fps=10.0))


def test_standstill_keeps_the_scale(road):
    p = road.poses
    poses = np.concatenate([p[:15], np.repeat(p[14:15], 15, axis=0), p[15:30]])  # drive, stop 1.5 s, drive on
    est, raw = track(road, poses)
    s = steps(est)
    before, still, after = np.median(s[:14]), s[14:29], np.median(s[29:])
    assert still.max() < 0.05 * before, (still.max(), before)  # measured 0.016; the network says 0.03-0.2
    assert steps(raw)[14:29].min() > still.max()
    assert abs(after / before - 1) < 0.2, (before, after)


def test_pure_rotation_keeps_the_scale_and_follows_the_rotation(road):
    p = road.poses
    turn = [p[14].copy() for _ in range(20)]
    for k in range(20):  # pan 20 deg right and back, standing
        turn[k][:3, :3] = (turn[k - 1] if k else p[14])[:3, :3] @ pan(2.0 if k < 10 else -2.0)
    poses = np.concatenate([p[:15], np.stack(turn), p[15:25]])
    est, raw = track(road, poses)
    s = steps(est)
    before, turning, after = np.median(s[:14]), s[14:34], np.median(s[34:])
    assert np.median(turning) < 0.15 * before, (np.median(turning), before)  # measured 0.05
    err, err_raw = rotation_errors(est, poses)[14:34].mean(), rotation_errors(raw, poses)[14:34].mean()
    assert err < 0.3 * err_raw, (err, err_raw)  # measured 0.04 against the network's 0.51 deg per frame
    assert abs(after / before - 1) < 0.25, (before, after)


def test_a_camera_that_brakes_is_followed_not_held_at_its_speed(road):
    """The speed prior (`WindowConfig.speed_sigma`) keeps the scale where landmarks do not link two steps;
    where they do, a real change of speed wins: driving on at half the speed from frame 20, the back end's
    steps halve, as they do without the prior."""
    p = road.poses
    slow = np.stack([interpolate(p[20 + k // 2], p[21 + k // 2], 0.5 * (k % 2)) for k in range(30)])
    poses = np.concatenate([p[:20], slow])
    truth = steps(poses)
    ratios = {}
    for sigma in (0.03, 0.0):
        stage = BundleAdjustment(BackendConfig(adjustment=WindowConfig(speed_sigma=sigma)))
        s = steps(track(road, poses, stage)[0])
        ratios[sigma] = (np.median(s[22:]) / np.median(s[:19])) / (np.median(truth[22:]) / np.median(truth[:19]))
    # measured 1.030 and 1.031 without the prior; a prior that holds the speed (sigma 0.001) gives 1.90
    assert abs(ratios[0.03] - 1) < 0.1, ratios
    assert abs(ratios[0.03] - ratios[0.0]) < 0.05, ratios


@pytest.mark.slow  # 240 frames, the later ones under tracemalloc: ~20 s on 2 cores
def test_memory_stays_flat_over_a_stream_longer_than_the_window():
    """The sample clip forwards, backwards and forwards (240 frames): what the stage holds is bounded, and
    the memory traced from frame 60 on does not grow from frame 100 to the end."""
    frames = [f.image for f in FrameSource(str(SAMPLE / "clip.mp4"))]
    stream = frames + frames[::-1] + frames  # (240 frames)
    k = tuple(float(v) for v in (SAMPLE / "intrinsics.txt").read_text().split())
    stage = BundleAdjustment()
    vo = Odometry(intrinsics=k, backend=stage)
    config, held, out = BackendConfig(), {}, 0
    for i, frame in enumerate(stream):
        if i == 60:
            tracemalloc.start()
        out += len(vo.track(frame, i / 10.0))
        assert len(stage.keyframes) <= config.window and len(stage.pending) <= config.max_latency + 1
        assert len(stage.points) <= config.window * stage.tracks.capacity
        assert set(stage.point_priors) <= set(stage.points)  # a prior lives no longer than its landmark
        if i in (100, len(stream) - 1):
            held[i] = tracemalloc.get_traced_memory()[0]
    tracemalloc.stop()
    out += len(vo.finish())
    assert out == len(stream)
    assert held[len(stream) - 1] - held[100] < 1_000_000, held  # bytes, over 139 more frames


def test_without_gtsam_the_run_says_so_and_chains_the_network(tmp_path):
    """gtsam made unimportable: one warning line, the header says none, the poses are --backend none's."""
    code = ("import sys; sys.modules['gtsam'] = None\n"
            "from mvoformer.cli.run import main; main()")
    args = [str(SAMPLE / "clip.mp4"), "--intrinsics", str(SAMPLE / "intrinsics.txt"), "--max-frames", "12"]
    done = subprocess.run([sys.executable, "-c", code, *args, "-o", str(tmp_path / "a.txt")],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    warnings = [line for line in done.stderr.splitlines() if line.strip()]
    assert len(warnings) == 1 and warnings[0].startswith("warning: --backend ba needs GTSAM, which does not import here")
    reference = subprocess.run([sys.executable, "-m", "mvoformer.cli.run", *args, "-o", str(tmp_path / "b.txt"),
                                "--backend", "none"], capture_output=True, text=True)
    assert reference.returncode == 0, reference.stderr
    assert (tmp_path / "a.txt").read_text() == (tmp_path / "b.txt").read_text()
    assert "# backend: none:" in (tmp_path / "a.txt").read_text()


def test_the_window_holds_poses_back_and_finish_hands_them_out():
    """Mid-stream the back end holds the newest poses; `finish` (the end of a stream, a Ctrl-C) gives every
    one of them, in order, so a stopped run's file has a pose for every frame tracked."""
    cap = cv2.VideoCapture(str(SAMPLE / "clip.mp4"))
    k = tuple(float(v) for v in (SAMPLE / "intrinsics.txt").read_text().split())
    vo = Odometry(intrinsics=k)
    out = []
    for i in range(30):
        ok, frame = cap.read()
        out += vo.track(frame, i / 10.0)
    held = vo.finish()
    assert 0 < len(out) < 30 and len(held) == 30 - len(out)  # the window held the newest frames
    assert [p.timestamp for p in out + held] == [i / 10.0 for i in range(30)]
    assert vo.finish() == []


def test_the_newest_pose_is_there_at_once_and_asking_for_it_changes_nothing():
    """Behind the window `latest` gives each frame's pose as soon as it is tracked (the window's estimate,
    near where the frame ends up) and asking for it leaves the final poses exactly as they were."""
    cap = cv2.VideoCapture(str(SAMPLE / "clip.mp4"))
    frames = [cap.read()[1] for _ in range(30)]
    k = tuple(float(v) for v in (SAMPLE / "intrinsics.txt").read_text().split())
    plain, asked = Odometry(intrinsics=k), Odometry(intrinsics=k)
    reference = [p for i, f in enumerate(frames) for p in plain.track(f, i / 10.0)] + plain.finish()
    final, newest, held = [], [], []
    for i, frame in enumerate(frames):
        final += asked.track(frame, i / 10.0)
        newest.append(asked.latest())
        held.append(i + 1 - len(final))
        assert newest[-1].timestamp == i / 10.0
    final += asked.finish()
    assert len(final) == 30 and all(np.array_equal(a.matrix, b.matrix) for a, b in zip(final, reference))
    assert max(held) >= 10  # the frames the window held while their newest pose was already there
    path = np.linalg.norm(np.diff([p.matrix[:3, 3] for p in final], axis=0), axis=1)
    apart = np.linalg.norm([p.matrix[:3, 3] - f.matrix[:3, 3] for p, f in zip(newest, final)], axis=1)
    assert np.median(apart) < 0.3 * np.median(path), (np.median(apart), np.median(path))  # measured 0.064


def test_the_back_end_works_in_the_pixel_convention_of_the_resized_frames():
    """A frame larger than the network's input is resized: the back end's camera is the preprocessor's
    pixel_intrinsics (OpenCV's pixel centres on the resized image), not the network's official transform."""
    seen = []

    class Probe(BundleAdjustment):
        def push(self, record):
            out = super().push(record)
            seen.append((record, self.k.copy()))
            return out

    k = (500.0, 500.0, 319.5, 239.5)
    vo = Odometry(intrinsics=k, backend=Probe())
    frame = cv2.GaussianBlur(np.random.default_rng(0).integers(0, 255, (480, 640, 3), dtype=np.uint8), (0, 0), 2)
    vo.track(frame, 0.0)
    vo.track(np.roll(frame, 2, axis=1), 0.1)
    record, got = seen[-1]
    pre = vo.preprocess
    assert record.pixel_intrinsics == pre.pixel_intrinsics and record.intrinsics == pre.intrinsics
    assert np.array_equal(got, pre.pixel_intrinsics.matrix())
    assert pre.pixel_intrinsics.cx == pytest.approx(pre.intrinsics.cx - 0.25)  # 0.5 (s - 1) at s = 0.5


def _two_views(rotation_deg: float, translation: np.ndarray, seed: int = 0):
    """Tracks (N, 2) of a near scene in two 320x240 views, b moved by a pan and ``translation`` (in a's
    frame), with 0.2 px noise -> (k, xa, xb, true rotation of b in a)."""
    rng = np.random.default_rng(seed)
    k = np.array([[250.0, 0, 159.5], [0, 250.0, 119.5], [0, 0, 1]])
    points = rng.uniform([-4, -3, 3], [4, 3, 9], (300, 3))  # (N, 3) in a's camera, 3-9 m away
    rot = pan(rotation_deg)

    def view(p):
        uv = p @ k.T
        return uv[:, :2] / uv[:, 2:]

    xa = view(points) + rng.normal(0, 0.2, (300, 2))
    xb = view((points - translation) @ rot) + rng.normal(0, 0.2, (300, 2))  # b's coordinates: R^T (X - t)
    return k, xa, xb, rot


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(np.linalg.norm(G.matrix_to_rotvec((a.T @ b)[None])[0])))


def _frame_motion(config: BackendConfig, k: np.ndarray, xa: np.ndarray, xb: np.ndarray):
    stage = BundleAdjustment(config)
    stage.k, stage.px = k, 1.0
    return stage._frame_motion(xa, xb)


def test_a_translating_frame_takes_the_essential_matrix_not_the_rotation_only_fit():
    # a sideways step past near points: a rotation-only fit reads its flow as turning
    t = np.array([0.3, 0.0, 0.1])
    k, xa, xb, truth = _two_views(0.5, t)
    rot, direction = _frame_motion(BackendConfig(), k, xa, xb)
    assert _angle(rot, truth) < 0.1
    assert np.degrees(np.arccos(direction @ t / np.linalg.norm(t))) < 2.0
    old, none = _frame_motion(BackendConfig(frame_essential_px=0), k, xa, xb)  # the previous model
    assert none is None and _angle(old, truth) > 1.5  # 2.5 deg here


def test_a_turning_frame_keeps_the_rotation_only_fit():
    k, xa, xb, truth = _two_views(2.0, np.zeros(3))  # no baseline: E has nothing to stand on
    rot, direction = _frame_motion(BackendConfig(), k, xa, xb)
    assert direction is None and _angle(rot, truth) < 0.05


def _departing_stage(factor: float) -> tuple[BundleAdjustment, Keyframe]:
    """A stage whose window is one keyframe 2 m to the right of the departing one at the origin, both
    looking down +z; landmarks 0-2 at 10 m straight ahead, 1 only seen by the departing keyframe."""
    stage = BundleAdjustment(BackendConfig(landmark_prior=factor))
    stage.k, stage.px = np.array([[250.0, 0, 160], [0, 250.0, 120], [0, 0, 1]]), 1.0
    stage.tracks = Tracks((240, 320), TrackConfig())  # none alive
    old = Keyframe(0, np.eye(4), np.array([0, 1, 2]), np.zeros((3, 2)), np.ones(3), np.eye(4), 1)
    right = np.eye(4)
    right[0, 3] = 2.0
    stage.keyframes = [Keyframe(1, right, np.array([0, 2]), np.zeros((2, 2)), np.ones(2), np.eye(4), 1)]
    stage.points = {i: np.array([0.0, 0.0, 10.0]) for i in range(3)}
    return stage, old


def test_a_departing_keyframe_leaves_each_landmark_a_prior_long_along_its_ray():
    stage, old = _departing_stage(3.0)
    stage.point_priors[2] = (np.array([0.0, 0.0, 9.0]), np.eye(3))  # an older prior stays as it was
    stage._keep_departing(old)
    assert set(stage.point_priors) == {0, 2}  # 1: no window keyframe sees it any more
    where, cov = stage.point_priors[0]
    assert np.array_equal(where, [0.0, 0.0, 10.0]) and stage.point_priors[2][0][2] == 9.0
    across = 10.0 * 0.5 / 250.0  # depth x the reprojection sigma in radians: 2 cm
    sine = 2.0 / np.hypot(2.0, 10.0)  # the rays from the two keyframes
    assert np.allclose(cov, np.diag([across ** 2, across ** 2, (3.0 * across / sine) ** 2]))  # along z: 0.31 m
    stage._kill(np.array([0]))  # a track proved wrong: its landmark and prior go
    assert 0 not in stage.point_priors and 2 in stage.point_priors
    stage.keyframes = []
    stage._forget_landmarks()  # nothing sees 2 any more
    assert stage.point_priors == {} and stage.points == {}


def test_without_landmark_priors_nothing_is_kept():
    stage, old = _departing_stage(0.0)
    stage._keep_departing(old)
    assert stage.point_priors == {}


def test_the_tracking_view_is_the_network_crop_at_the_sources_own_pixels():
    """`view_size`: the network's crop at up to ``scale`` times its size, never finer than the source."""
    assert view_size((240, 320), 2.0, 240 / 376) == (376, 501)  # KITTI: its own 1.57x
    assert view_size((240, 320), 2.0, 0.5) == (480, 640)  # TUM, TartanAir: the frame itself
    assert view_size((240, 320), 2.0, 240 / 1080) == (480, 640)  # capped at 2x
    assert view_size((240, 320), 1.5, 0.5) == (360, 480)
    assert view_size((240, 320), 2.0, 1.0) is None  # nothing finer to see
    assert view_size((240, 320), 1.0, 240 / 1080) is None  # not asked for


def test_a_stage_that_asks_for_a_finer_view_gets_the_source_pixels_and_their_camera():
    """A 480x640 source and the network's 240x320 input: a stage of ``view=2`` tracks on the source's own
    grey pixels, with the source's camera (crop scale 1), and the records' network input is unchanged."""
    seen = []

    class Probe(BundleAdjustment):
        def push(self, record):
            out = super().push(record)
            seen.append((record, self.k.copy(), self.tracks.height))
            return out

    k = (500.0, 500.0, 319.5, 239.5)
    frame = cv2.GaussianBlur(np.random.default_rng(0).integers(0, 255, (480, 640, 3), dtype=np.uint8), (0, 0), 2)
    vo = Odometry(intrinsics=k, backend=Probe(BackendConfig(view=2.0)))
    plain = Odometry(intrinsics=k, backend="none")
    for i, f in enumerate((frame, np.roll(frame, 2, axis=1))):
        vo.track(f, i / 10)
        plain.track(f, i / 10)
    record, got, height = seen[-1]
    grey = cv2.cvtColor(np.roll(frame, 2, axis=1), cv2.COLOR_BGR2GRAY)
    assert record.view.grey.shape == (480, 640) and height == 480
    assert np.abs(record.view.grey.astype(int) - grey).max() <= 1  # the source itself (rounding apart)
    assert record.view.intrinsics == Intrinsics(*k)
    np.testing.assert_array_equal(got, Intrinsics(*k).matrix())
    assert np.array_equal(record.image, plain.preprocess(np.roll(frame, 2, axis=1)))
    assert "tracks on the source's pixels, up to 2x" in vo.stage.describe()


def test_tracks_on_the_finer_view_keep_one_consistent_scale():
    """A hand-held sequence rendered at 480x640: with the tracks on those pixels (``view=2``) the back end
    keeps one scale as on the network's 240x320 input."""
    plan = plan_sequence(SequenceSpec(MotionKind.HANDHELD, 30, 480, 640, 9001, fps=10.0))
    spreads = {}
    for view in (1.0, 2.0):
        est, raw = track(plan, plan.poses, BundleAdjustment(BackendConfig(view=view)))
        spreads[view] = scale_spread(est, plan.poses)
        assert np.median(rotation_errors(est, plan.poses)) < 0.2, view  # measured 0.014 deg (0.018 at 1x)
    assert spreads[2.0] < 0.05, spreads  # measured 0.0069 (0.0049 at 1x)
    assert scale_spread(raw, plan.poses) > 3 * spreads[2.0]  # the network's lengths: 0.15
