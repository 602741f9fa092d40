"""A live 3-D view of a run in the Rerun viewer (``rerun-sdk``, the ``viz`` extra), or a recording of it.

Per frame (as the odometry hands out final poses): the camera as a frustum at its pose (``world/camera``:
Transform3D + Pinhole of the preprocessed camera), the trajectory so far (``world/trajectory``), the frame
itself (``world/camera/image``) and its flow as a colour wheel image (``flow``). Behind the back end final
poses come a few keyframes late, so each tracked frame's provisional pose (`Odometry.latest`) is shown at
once too, as an orange frustum (``world/live``). The ground truth, when
given, is logged once as a line (``world/ground_truth``), aligned onto the estimate's first pose. Time
lines: ``frame`` (index) and ``time`` (the frames' timestamps, seconds). Poses are in the camera
convention (x right, y down, z forward), the world that of the first camera: the view coordinates say so.

``save`` writes an ``.rrd`` recording (headless machines, CI); ``spawn`` opens a viewer. rerun is imported
here only, so the runtime runs without it.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from mvoformer.runtime.preprocess import to_image_u8

TRAIL = 2000  # trajectory points logged at most (a long run keeps the most recent)
LIVE_COLOUR = [255, 140, 0]  # the provisional frustum
JPEG_QUALITY = 85  # frames and flow are logged as JPEG: a tenth of the raw size in a recording


class VizError(ValueError):
    """The viewer cannot be used: the package is missing, or the recording cannot be written; one line."""


def import_rerun():
    try:
        import rerun
    except ImportError:
        raise VizError("--viz / --rrd need the Rerun SDK: pip install 'mvoformer[viz]' (rerun-sdk)") from None
    return rerun


def flow_image(flow: np.ndarray) -> np.ndarray:
    """(1, 2, H, W) flow -> (H, W, 3) uint8 RGB colour wheel (hue: direction, value: length up to the 95th
    percentile), the usual way flow is shown."""
    fx, fy = flow.reshape(2, *flow.shape[-2:])
    magnitude, angle = cv2.cartToPolar(fx.astype(np.float32), fy.astype(np.float32), angleInDegrees=True)
    top = float(np.percentile(magnitude, 95)) or 1.0
    hsv = np.stack([(angle / 2).astype(np.uint8), np.full(fx.shape, 255, np.uint8),
                    np.clip(255 * magnitude / top, 0, 255).astype(np.uint8)], axis=2)
    return cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)


class RunView:
    """Log a run to Rerun. ``rrd``: a recording file to write; ``spawn``: open a viewer (both may be set)."""

    def __init__(self, name: str, rrd: Path | None = None, spawn: bool = False):
        rr = self.rr = import_rerun()
        self.stream = rr.RecordingStream("mvoformer", recording_id=name)
        if rrd is not None:
            try:
                self.stream.save(str(rrd))
            except Exception as error:  # noqa: BLE001 - rerun's own I/O errors, reported in one line
                raise VizError(f"--rrd {rrd}: cannot write the recording ({error})") from None
        if spawn:
            self.stream.spawn(connect=True)
        self.stream.log("world", rr.ViewCoordinates.RDF, static=True)  # camera convention: right, down, forward
        self.positions: list[np.ndarray] = []

    def ground_truth(self, positions: np.ndarray) -> None:
        """(N, 3) reference positions in the estimate's world (already aligned by the caller)."""
        self.stream.log("world/ground_truth", self.rr.LineStrips3D([positions], colors=[[120, 120, 120]]),
                        static=True)

    def pose(self, index: int, timestamp: float, matrix: np.ndarray, k: np.ndarray, size: tuple[int, int],
             image: np.ndarray | None = None, flow: np.ndarray | None = None) -> None:
        """One final pose: matrix (4, 4) camera-to-world; k (3, 3) and size (H, W) of the preprocessed
        camera; image (1, 3, H, W) float RGB [0, 255] and flow (1, 2, H, W), where there are."""
        rr = self.rr
        self._frustum("world/camera", index, timestamp, matrix, k, size)
        self.positions.append(np.asarray(matrix[:3, 3], dtype=np.float64))
        del self.positions[:-TRAIL]
        self.stream.log("world/trajectory", rr.LineStrips3D([np.stack(self.positions)], colors=[[30, 110, 220]]))
        if image is not None:
            self.stream.log("world/camera/image", rr.Image(to_image_u8(image)).compress(jpeg_quality=JPEG_QUALITY))
        if flow is not None:
            self.stream.log("flow", rr.Image(flow_image(flow)).compress(jpeg_quality=JPEG_QUALITY))

    def live(self, pose) -> None:
        """The newest frame's provisional `runtime.odometry.Pose` (its pose now, which the back end may
        still move) at that frame's time: an orange frustum ahead of the final ones."""
        record = pose.record
        self._frustum("world/live", record.index, pose.timestamp, pose.matrix, record.intrinsics.matrix(),
                      record.image.shape[-2:], LIVE_COLOUR)

    def _frustum(self, entity: str, index: int, timestamp: float, matrix: np.ndarray, k: np.ndarray,
                 size: tuple[int, int], colour: list[int] | None = None) -> None:
        """A camera at ``matrix`` (4, 4) camera-to-world as a frustum of k (3, 3) and size (H, W), on the
        time lines at frame ``index``."""
        rr = self.rr
        self.stream.set_time("frame", sequence=int(index))
        self.stream.set_time("time", duration=float(timestamp))
        self.stream.log(entity, rr.Transform3D(translation=matrix[:3, 3], mat3x3=matrix[:3, :3]))
        self.stream.log(entity, rr.Pinhole(image_from_camera=k, resolution=[size[1], size[0]],
                                           image_plane_distance=0.5, color=colour))

    def add(self, index: int, pose) -> None:
        """A final `runtime.odometry.Pose`, with the frame, camera and flow of its record."""
        record = pose.record
        flow = record.pair.flow if record.pair is not None else None
        self.pose(index, pose.timestamp, pose.matrix, record.intrinsics.matrix(), record.image.shape[-2:],
                  record.image, flow)

    def reference(self, comparison) -> None:
        """The ground truth of a `runtime.evaluation.Comparison`, brought into the estimate's world (the
        inverse of the Sim(3) that aligned the estimate onto it)."""
        a = comparison.alignment
        self.ground_truth((comparison.gt.positions - a.translation) @ a.rotation / a.scale)

    def close(self) -> None:
        self.stream.flush()
        self.stream.disconnect()
