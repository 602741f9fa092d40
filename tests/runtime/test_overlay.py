"""The overlay video: one frame per pose, the frame with its flow arrows beside the path so far."""

from pathlib import Path

import cv2
import numpy as np
import pytest

from mvoformer.runtime.odometry import Odometry
from mvoformer.runtime.overlay import OverlayError, OverlayVideo

SAMPLE = Path(__file__).resolve().parents[2] / "benchmarks" / "sample"


def test_one_video_frame_per_pose_with_flow_and_path(tmp_path):
    k = tuple(float(v) for v in (SAMPLE / "intrinsics.txt").read_text().split())
    vo = Odometry(intrinsics=k, backend="none")
    out = OverlayVideo(tmp_path / "run.mp4", fps=10)
    cap = cv2.VideoCapture(str(SAMPLE / "clip.mp4"))
    for i in range(12):
        ok, frame = cap.read()
        for pose in vo.track(frame, i / 10.0):
            out.add(pose)
    out.close()
    video = cv2.VideoCapture(str(tmp_path / "run.mp4"))
    assert int(video.get(cv2.CAP_PROP_FRAME_COUNT)) == 12
    frames = [video.read()[1] for _ in range(12)]
    assert frames[-1].shape == (240, 640, 3)  # the 320x240 frame and the 320x240 path panel
    arrows = lambda f: np.sum((f[..., 2] > 200) & (f[..., 1] > 200) & (f[..., 0] < 90))  # noqa: E731 (yellow)
    assert arrows(frames[0][:, :320]) < arrows(frames[-1][:, :320])  # the first frame has no flow yet
    path = frames[-1][:, 320:]
    assert np.sum((path[..., 0] > 150) & (path[..., 2] < 120)) > 30  # the blue path


def test_only_video_suffixes():
    with pytest.raises(OverlayError, match="name it .mp4"):
        OverlayVideo(Path("run.gif"))
