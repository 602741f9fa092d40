"""A small sample clip with ground truth: a video (or PNG folder) a user can run the odometry on.

Files written into ``out_dir``::

    clip.mp4 | frames/000000.png ...   the frames (mp4v video, or lossless PNGs with video=False)
    intrinsics.txt                     one line "fx fy cx cy" (pixel (u, v) looks along ((u + 0.5 - cx)/fx, ...))
    groundtruth_tum.txt                TUM rows "timestamp tx ty tz qx qy qz qw", timestamp = index / fps,
                                       camera-to-world, camera convention (x right, y down, z forward)
    groundtruth_ned.txt                TartanAir rows "tx ty tz qx qy qz qw", NED camera frame
                                       (x forward, y right, z down), what MVOFormer's motions are in
    clip.json                          kind, seed, fps, size, frame count, file names
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from .camera import MotionKind
from .sequence import SequenceSpec, iter_frames, plan_sequence
from .writer import NED_HEADER, write_intrinsics, write_pose_file

TUM_HEADER = ("timestamp tx ty tz qx qy qz qw; camera-to-world, camera convention (x right, y down, z forward), "
              "world y down; timestamp = frame index / fps\nconvention: camera")


def count_video_frames(path: Path) -> int:
    """Frames cv2.VideoCapture decodes from a video file (by reading them all, not from the header)."""
    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise OSError(f"cv2.VideoCapture cannot open {path}")
    n = 0
    while cap.read()[0]:
        n += 1
    cap.release()
    return n


def render_clip(out_dir: Path, seed: int = 0, kind: MotionKind | str = MotionKind.DRIVING, n_frames: int = 80,
                size: tuple[int, int] = (240, 320), fps: float = 10.0, video: bool = True,
                supersample: int = 1) -> dict:
    """Render a clip and its ground truth into out_dir (created). size is (height, width).
    Returns the clip.json record; raises OSError if the video cannot be written or read back whole."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    height, width = size
    plan = plan_sequence(SequenceSpec(MotionKind(kind), n_frames, height, width, seed, supersample, fps))
    if video:
        media = out / "clip.mp4"
        writer = cv2.VideoWriter(str(media), cv2.VideoWriter_fourcc(*"mp4v"), fps, (width, height))
        if not writer.isOpened():
            raise OSError(f"cv2.VideoWriter cannot write mp4v to {media}")
        for frame in iter_frames(plan):
            writer.write(cv2.cvtColor(frame.image, cv2.COLOR_RGB2BGR))
        writer.release()
        decoded = count_video_frames(media)
        if decoded != n_frames:
            raise OSError(f"{media}: wrote {n_frames} frames but cv2.VideoCapture reads back {decoded}")
    else:
        media = out / "frames"
        media.mkdir(exist_ok=True)
        for frame in iter_frames(plan):
            cv2.imwrite(str(media / f"{frame.index:06d}.png"), cv2.cvtColor(frame.image, cv2.COLOR_RGB2BGR))
    write_intrinsics(out / "intrinsics.txt", plan.camera.intrinsics)
    write_pose_file(out / "groundtruth_tum.txt", plan.poses, TUM_HEADER, np.arange(n_frames) / fps)
    write_pose_file(out / "groundtruth_ned.txt", plan.poses_ned, NED_HEADER)
    k = plan.camera.intrinsics
    record = {"kind": MotionKind(kind).value, "seed": seed, "fps": fps, "frames": n_frames, "height": height,
              "width": width, "media": media.name, "intrinsics": [k.fx, k.fy, k.cx, k.cy],
              "groundtruth_tum": "groundtruth_tum.txt", "groundtruth_ned": "groundtruth_ned.txt"}
    (out / "clip.json").write_text(json.dumps(record, indent=1))
    return record
