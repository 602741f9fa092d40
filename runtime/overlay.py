"""A video of a run for sharing it (``--video-out FILE.mp4``): each frame with its flow, beside the trajectory
so far seen from above, drawn with OpenCV and written by its VideoWriter (mp4v in .mp4, MJPG in .avi).

Left: the preprocessed frame with the flow t-1 -> t as arrows on a grid (every 16 px at 320 px width,
drawn 2x longer so sub-pixel motion shows). Right: the positions so far on the ground plane of the first
camera (x right, z forward), scaled to fit as the path grows, the newest pose marked with its heading.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from mvoformer.runtime.preprocess import to_image_u8

FOURCC = {".mp4": "mp4v", ".avi": "MJPG", ".mkv": "mp4v"}
ARROW_GAIN = 2.0
PANEL_MARGIN = 0.1  # of the panel, around the path


class OverlayError(ValueError):
    """The video cannot be written; one line."""


def check_video_path(path: Path) -> None:
    if path.suffix.lower() not in FOURCC:
        raise OverlayError(f"--video-out {path}: name it .mp4, .avi or .mkv")


class OverlayVideo:
    """``add(pose)`` per final pose (a `runtime.odometry.Pose` with its record); ``close()`` at the end."""

    def __init__(self, path: str | Path, fps: float = 10.0):
        self.path = Path(path)
        check_video_path(self.path)
        self.fps = fps
        self.writer: cv2.VideoWriter | None = None  # opened at the first frame, when the size is known
        self.positions: list[np.ndarray] = []
        self.frames = 0

    def _open(self, height: int, width: int) -> None:
        fourcc = cv2.VideoWriter_fourcc(*FOURCC[self.path.suffix.lower()])
        self.writer = cv2.VideoWriter(str(self.path), fourcc, self.fps, (2 * width, height))
        if not self.writer.isOpened():
            raise OverlayError(f"--video-out {self.path}: OpenCV cannot write this video here")

    def add(self, pose) -> None:
        record = pose.record
        frame = cv2.cvtColor(to_image_u8(record.image), cv2.COLOR_RGB2BGR)  # (H, W, 3)
        h, w = frame.shape[:2]
        if self.writer is None:
            self._open(h, w)
        if record.pair is not None and record.pair.flow is not None:
            self._arrows(frame, record.pair.flow)
        self.positions.append(np.asarray(pose.matrix[:3, 3], dtype=np.float64))
        panel = self._path_panel(h, w, pose.matrix)
        cv2.putText(frame, f"{self.frames}  t {pose.timestamp:.2f} s", (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45,
                    (255, 255, 255), 1, cv2.LINE_AA)
        self.writer.write(np.hstack([frame, panel]))
        self.frames += 1

    def _arrows(self, frame: np.ndarray, flow: np.ndarray) -> None:
        h, w = frame.shape[:2]
        step = max(8, int(round(16 * w / 320)))
        f = flow.reshape(2, *flow.shape[-2:])
        for y in range(step // 2, h, step):
            for x in range(step // 2, w, step):
                dx, dy = ARROW_GAIN * f[0, y, x], ARROW_GAIN * f[1, y, x]
                cv2.arrowedLine(frame, (x, y), (int(round(x + dx)), int(round(y + dy))), (0, 255, 255), 1,
                                cv2.LINE_AA, tipLength=0.3)

    def _path_panel(self, h: int, w: int, matrix: np.ndarray) -> np.ndarray:
        panel = np.full((h, w, 3), 30, np.uint8)
        xz = np.stack(self.positions)[:, [0, 2]]  # the first camera's ground plane
        lo, hi = xz.min(axis=0), xz.max(axis=0)
        span = max(float(np.max(hi - lo)), 1e-9)
        scale = (1 - 2 * PANEL_MARGIN) * min(w, h) / span
        centre = (lo + hi) / 2

        def pixels(p: np.ndarray) -> np.ndarray:
            """(N, 2) ground-plane points -> (N, 2) int32 panel pixels; forward (z) points up."""
            uv = np.stack([w / 2 + (p[:, 0] - centre[0]) * scale, h / 2 - (p[:, 1] - centre[1]) * scale], axis=1)
            return np.round(uv).astype(np.int32)

        points = pixels(xz)  # one array expression: the panel costs O(poses) per frame in numpy, not in Python
        if len(points) > 1:
            cv2.polylines(panel, [points.reshape(-1, 1, 2)], False, (220, 140, 40), 2, cv2.LINE_AA)
        heading = matrix[:3, 2][[0, 2]]  # the camera's forward axis on the ground plane
        tip = xz[-1] + heading * 0.08 * span / max(float(np.linalg.norm(heading)), 1e-9)
        start, end = pixels(np.stack([xz[-1], tip]))
        cv2.arrowedLine(panel, tuple(map(int, start)), tuple(map(int, end)), (60, 60, 230), 2, cv2.LINE_AA,
                        tipLength=0.4)
        cv2.putText(panel, f"{len(xz)} poses, top view (x, z)", (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45,
                    (200, 200, 200), 1, cv2.LINE_AA)
        return panel

    def close(self) -> None:
        if self.writer is not None:
            self.writer.release()
