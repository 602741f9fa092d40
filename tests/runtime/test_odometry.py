"""Odometry as composed (preprocessing -> motion source -> trajectory stage -> pose chain), torch-free: the
bundled default model on the first frames of the bundled sample clip."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from mvoformer.runtime.camera import parse_intrinsics
from mvoformer.runtime.motion.classical import ClassicalMotion
from mvoformer.runtime.odometry import Odometry
from mvoformer.runtime.stage import FrameRecord, PassThrough

SAMPLE = Path(__file__).resolve().parents[2] / "benchmarks" / "sample"
FRAMES = 6


@pytest.fixture(scope="module")
def clip() -> tuple[list[np.ndarray], tuple[float, ...]]:
    cap = cv2.VideoCapture(str(SAMPLE / "clip.mp4"))
    frames = [cap.read()[1] for _ in range(FRAMES)]  # (240, 320, 3) BGR uint8
    cap.release()
    k, _ = parse_intrinsics(str(SAMPLE / "intrinsics.txt"))
    return frames, k.as_tuple()


class Delay(PassThrough):
    """A stage that holds the last ``n`` frames back, as a back end with a latency does."""

    def __init__(self, n: int) -> None:
        self.n, self.held = n, []
        self.records: list[FrameRecord] = []

    def push(self, record: FrameRecord):
        self.records.append(record)
        self.held += super().push(record)
        final, self.held = self.held[:-self.n], self.held[-self.n:]
        return final

    def flush(self):
        final, self.held = self.held, []
        return final

    def reset(self) -> None:
        self.held = []


def test_each_frame_gives_its_pose_at_once(clip):
    frames, k = clip
    vo = Odometry(intrinsics=k, backend="none")
    poses = [vo.track(frame, 0.1 * i) for i, frame in enumerate(frames)]
    assert all(len(p) == 1 for p in poses) and vo.finish() == []
    first, *rest = (p[0] for p in poses)
    assert first.motion is None and np.array_equal(first.matrix, np.eye(4))
    assert [p.timestamp for p in rest] == pytest.approx([0.1 * i for i in range(1, FRAMES)])
    assert all(p.motion.shape == (6,) and p.motion.dtype == np.float64 for p in rest)
    assert vo.providers[-1] == "CPUExecutionProvider" and vo.times.calls["preprocess"] == FRAMES


def test_a_stage_that_holds_frames_back_changes_when_not_what(clip):
    frames, k = clip
    plain = Odometry(intrinsics=k, backend="none")
    reference = [p for frame in frames for p in plain.track(frame)]
    stage = Delay(2)
    vo = Odometry(intrinsics=k, backend=stage)
    returned = [vo.track(frame) for frame in frames]
    assert [len(r) for r in returned] == [0, 0, 1, 1, 1, 1]
    delayed = [p for r in returned for p in r] + vo.finish()
    assert len(delayed) == FRAMES
    for a, b in zip(delayed, reference):
        assert a.timestamp == b.timestamp and np.array_equal(a.matrix, b.matrix)
        assert (a.motion is None) == (b.motion is None) and (a.motion is None or np.array_equal(a.motion, b.motion))
    pair = stage.records[1].pair
    assert pair.flow.shape == (1, 2, 240, 320) and pair.flow_back is None and pair.uncertainty is None  # DIS, flow-only
    assert stage.records[1].image.shape == (1, 3, 240, 320) and stage.records[1].index == 1


def test_reset_starts_a_new_sequence(clip):
    frames, k = clip
    vo = Odometry(intrinsics=k, backend="none")
    for frame in frames[:3]:
        vo.track(frame)
    vo.reset()
    (pose,) = vo.track(frames[3])
    assert pose.motion is None and np.array_equal(pose.matrix, np.eye(4)) and pose.timestamp == 0.0


def test_a_motion_source_replaces_the_model(clip):
    frames, k = clip
    with pytest.raises(ValueError, match="not both"):
        Odometry("some_model_dir", intrinsics=k, motion=ClassicalMotion((240, 320)))
    vo = Odometry(intrinsics=k, motion=ClassicalMotion((240, 320)), backend="none")
    poses = [p for frame in frames[:3] for p in vo.track(frame)]
    assert len(poses) == 3 and vo.times.calls["geometry"] == 2  # the baseline's stages in the same table
    with pytest.raises(AttributeError):
        vo.providers  # noqa: B018 - onnxruntime's providers exist for the network source only


def test_the_latest_pose_is_the_newest_final_one_where_nothing_is_held(clip):
    """Without a back end every frame is final at once, so `latest` is the pose `track` just returned; a
    stage with no estimate of its own for what it holds (``peek`` empty) gives its newest final pose."""
    frames, k = clip
    vo = Odometry(intrinsics=k, backend="none")
    assert vo.latest() is None
    for i, frame in enumerate(frames):
        (pose,) = vo.track(frame, 0.1 * i)
        assert vo.latest() is pose
    delayed = Odometry(intrinsics=k, backend=Delay(2))
    released = [p for frame in frames[:4] for p in delayed.track(frame)]
    assert delayed.latest() is released[-1] and released[-1].record.index == 1
    delayed.reset()
    assert delayed.latest() is None
