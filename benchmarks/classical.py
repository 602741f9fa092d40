"""The classical baseline beside the network: OpenCV DIS flow -> essential matrix (RANSAC) -> recoverPose.

Same frames, same outputs as `mvoformer.runtime.odometry.Odometry`: every frame goes through the same
`Preprocessor` (undistortion, resize + centre crop to the model input size, intrinsics following) and
the same grey conversion as the network's DIS path; motions are 6-vectors [t, rotvec] of frame t in
frame t-1 in the NED camera frame (x forward, y right, z down) and are chained by the same `PoseChain`
with the same scale modes, so the poses come out in the camera convention (x right, y down, z forward).

Per pair: DIS flow t-1 -> t and t -> t-1; a grid of pixels every ``grid_step`` px kept where the two
flows agree (forward-backward error below ``fb_threshold`` px); a rotation-only fit of the bearings
(robust Kabsch) tells whether there is any parallax; if there is, ``cv2.findEssentialMat`` (uniform
RANSAC sampling, prob 0.999, 1 px threshold in preprocessed pixels, preprocessed intrinsics; scored by
MSAC and polished by least squares on the inliers, or plain ``cv2.RANSAC`` with ``method=ransac``)
and ``cv2.recoverPose`` give R, t with
x_2 = R x_1 + t (camera-1 coordinates -> camera-2 coordinates), so frame t's pose in frame t-1 is
(R^T, -R^T t). The translation has unit length: the ``network`` scale mode is the ``unit`` one.
Degenerate pairs (too few consistent points, no parallax: static or pure rotation, RANSAC failure,
too few inliers) keep the rotation-only estimate with zero translation and are counted by reason.

    python benchmarks/classical.py ../shared/data/kitti_seq1 --dataset kitti --output kitti_classical.txt
    python benchmarks/classical.py video.mp4 --intrinsics 500,500,320,240 --scale unit
"""

from __future__ import annotations

import json
import sys
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from enum import Enum
from pathlib import Path
from typing import Optional

import cv2
import numpy as np
import typer

from mvoformer.cli._errors import one_line_errors
from mvoformer.runtime import geometry as G
from mvoformer.runtime.datasets import DatasetKind, DatasetSequence
from mvoformer.runtime.dis_flow import PRESETS, DISFlow, DISParams, grey_u8
from mvoformer.runtime.evaluation import EvaluationError, evaluate, format_table
from mvoformer.runtime.frames import FrameSource
from mvoformer.runtime.gt_steps import GroundTruthSteps, require_common_timestamps
from mvoformer.runtime.odometry import Pose, StageTimes
from mvoformer.runtime.pose_chain import PoseChain, ScaleMode
from mvoformer.runtime.preprocess import InputError, Intrinsics, Preprocessor, ResizePolicy
from mvoformer.runtime.run_inputs import open_input
from mvoformer.runtime.trajectory import Convention, Trajectory, TrajectoryFormat, TrajectoryWriter

try:  # imported as benchmarks.classical (tests, other benchmarks)
    from benchmarks._common import provenance
except ModuleNotFoundError:  # run as a script: benchmarks/ is sys.path[0]
    from _common import provenance

METHOD = "classical: OpenCV DIS flow -> essential matrix (RANSAC family) -> recoverPose"
MODEL_INPUT_SIZE = (480, 640)  # (height, width): the network's input, so both see identical frames


class EssentialMethod(str, Enum):
    # cv2.RANSAC: the tutorial call. It returns the best minimal 5-point model unrefined, so 0.1 px of flow
    # noise costs ~2 deg of translation direction on a short baseline.
    RANSAC = "ransac"
    # The same uniform RANSAC sampling, prob and threshold, scored by MSAC (truncated squared error) and
    # polished by least squares on the inliers (cv2.UsacParams): ~0.04 deg on the same noise.
    MSAC = "msac"


@dataclass(frozen=True)
class ClassicalConfig:
    grid_step: int = 6  # px between sampled correspondences (~8500 at 480x640)
    fb_threshold: float = 1.0  # px: forward-backward flow disagreement above this is an occlusion or a mismatch
    method: EssentialMethod = EssentialMethod.MSAC
    ransac_threshold: float = 1.0  # px in the preprocessed image
    ransac_prob: float = 0.999
    ransac_iters: int = 1000
    min_points: int = 50  # consistent correspondences needed to try the essential matrix
    # ... and this fraction of the grid: unrelated frames (a cut, noise) leave ~10 % consistent by chance,
    # enough for RANSAC to fit nonsense; KITTI keeps 59-68 %.
    min_consistent: float = 0.2
    min_inliers: int = 30  # points passing RANSAC and the chirality check
    # Median rotation-compensated flow below this (px) means the translation is not observable (static
    # camera, pure rotation): the essential matrix would fit noise.
    min_parallax: float = 0.5

    def __post_init__(self) -> None:
        object.__setattr__(self, "method", EssentialMethod(self.method))
        if self.grid_step < 1:
            raise InputError(f"grid step must be at least 1 px, got {self.grid_step}")
        for name in ("fb_threshold", "ransac_threshold", "min_parallax", "min_consistent"):
            if not getattr(self, name) >= 0:
                raise InputError(f"{name} must be 0 or more, got {getattr(self, name)}")


class Degenerate(str, Enum):
    FEW_POINTS = "few_points"  # too few forward-backward consistent correspondences
    NO_PARALLAX = "no_parallax"  # a rotation alone explains the flow (static or rotating camera)
    ESSENTIAL_FAILED = "essential_failed"  # findEssentialMat gave no matrix
    FEW_INLIERS = "few_inliers"  # RANSAC + chirality left too few points


@dataclass(frozen=True, eq=False)
class PairEstimate:
    """One pair's result. rotation, translation: recoverPose's (3, 3), (3,) (camera t-1 -> camera t
    coordinates, |t| = 1, or 0 when degenerate); motion: (6,) frame t in frame t-1, NED, for `PoseChain`."""

    motion: np.ndarray
    rotation: np.ndarray
    translation: np.ndarray
    points: int
    inliers: int
    parallax_px: float
    degenerate: Degenerate | None = None


def relative_motion_ned(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    """recoverPose's (R, t), x_2 = R x_1 + t, -> (6,) motion of camera 2 in camera 1, NED convention."""
    pose_2_in_1 = G.se3(rotation.T[None], (-rotation.T @ translation)[None])  # (1, 4, 4), camera convention
    return G.matrices_to_motions(G.camera_to_ned(pose_2_in_1))[0]


def correspondences(flow_fw: np.ndarray, flow_bw: np.ndarray, step: int,
                    fb_threshold: float) -> tuple[np.ndarray, np.ndarray]:
    """Grid pixels of frame t-1 and where the flow takes them in frame t, kept where the backward flow
    brings them back within ``fb_threshold`` px and they land inside the image.

    flow_fw, flow_bw: (H, W, 2) float32 -> p1, p2: (N, 2) float64 pixel coordinates.
    """
    h, w = flow_fw.shape[:2]
    ys, xs = np.mgrid[step // 2:h:step, step // 2:w:step]
    p1 = np.stack([xs.ravel(), ys.ravel()], axis=1).astype(np.float32)  # (N, 2)
    p2 = p1 + flow_fw[ys.ravel(), xs.ravel()]
    maps = p2.reshape(1, -1, 2)  # (1, N, 2): remap samples the backward flow at the landing points
    back = cv2.remap(flow_bw, maps[..., 0], maps[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)[0]
    inside = (p2[:, 0] >= 0) & (p2[:, 0] <= w - 1) & (p2[:, 1] >= 0) & (p2[:, 1] <= h - 1)
    keep = inside & (np.linalg.norm(p2 + back - p1, axis=1) < fb_threshold)
    return p1[keep].astype(np.float64), p2[keep].astype(np.float64)


def bearings(points: np.ndarray, k: np.ndarray) -> np.ndarray:
    """(N, 2) pixels -> (N, 3) unit rays in the camera convention."""
    rays = np.concatenate([points, np.ones((points.shape[0], 1))], axis=1) @ np.linalg.inv(k).T
    return rays / np.linalg.norm(rays, axis=1, keepdims=True)


def kabsch(b1: np.ndarray, b2: np.ndarray) -> np.ndarray:
    """The rotation R minimising sum |b2 - R b1|^2 over (N, 3) pairs."""
    u, _, vt = np.linalg.svd(b2.T @ b1)
    d = np.sign(np.linalg.det(u @ vt)) or 1.0
    return u @ np.diag([1.0, 1.0, d]) @ vt


def rotation_only(p1: np.ndarray, p2: np.ndarray, k: np.ndarray, iterations: int = 3) -> tuple[np.ndarray, float]:
    """Best pure-rotation model x_2 ~ K R K^-1 x_1 (robust Kabsch on bearings, outliers beyond 3 median
    residuals dropped) -> R (3, 3) and the median residual in pixels: the flow a rotation cannot explain."""
    if p1.shape[0] < 3:
        return np.eye(3), 0.0
    b1, b2 = bearings(p1, k), bearings(p2, k)
    keep = np.ones(p1.shape[0], dtype=bool)
    for _ in range(iterations):
        rot = kabsch(b1[keep], b2[keep])
        rotated = (b1 @ rot.T) @ k.T
        residual = np.linalg.norm(rotated[:, :2] / np.maximum(rotated[:, 2:3], 1e-9) - p2, axis=1)
        keep = residual <= max(3.0 * float(np.median(residual)), 0.5)
    return rot, float(np.median(residual))


def find_essential(p1: np.ndarray, p2: np.ndarray, k: np.ndarray,
                   config: ClassicalConfig) -> tuple[np.ndarray | None, np.ndarray | None]:
    """cv2.findEssentialMat with the configured robust estimator -> E (3, 3) or None, inlier mask (N, 1)."""
    if config.method is EssentialMethod.RANSAC:
        return cv2.findEssentialMat(p1, p2, k, method=cv2.RANSAC, prob=config.ransac_prob,
                                    threshold=config.ransac_threshold, maxIters=config.ransac_iters)
    params = cv2.UsacParams()
    params.sampler, params.score = cv2.SAMPLING_UNIFORM, cv2.SCORE_METHOD_MSAC
    params.loMethod = cv2.LOCAL_OPTIM_NULL
    params.final_polisher, params.final_polisher_iterations = cv2.LSQ_POLISHER, 10
    params.threshold, params.confidence = config.ransac_threshold, config.ransac_prob
    params.maxIterations = config.ransac_iters
    params.isParallel, params.randomGeneratorState = False, 0  # deterministic
    no_distortion = np.zeros((1, 5))
    try:
        return cv2.findEssentialMat(p1, p2, k, k, no_distortion, no_distortion, params)
    except cv2.error:  # USAC raises where RANSAC returns nothing (too few or degenerate points)
        return None, None


def estimate_pair(p1: np.ndarray, p2: np.ndarray, k: np.ndarray, config: ClassicalConfig = ClassicalConfig(),
                  candidates: int | None = None) -> PairEstimate:
    """Relative pose of one pair from correspondences p1 -> p2 (N, 2) in pixels of a camera K (3, 3);
    ``candidates``: how many grid points were tried (N of them passed the forward-backward check)."""
    rot_only, parallax = rotation_only(p1, p2, k)
    n = int(p1.shape[0])

    def fallback(reason: Degenerate, inliers: int = 0) -> PairEstimate:
        zero = np.zeros(3)
        return PairEstimate(relative_motion_ned(rot_only, zero), rot_only, zero, n, inliers, parallax, reason)

    if n < max(config.min_points, config.min_consistent * (candidates or 0)):
        return fallback(Degenerate.FEW_POINTS)
    if parallax < config.min_parallax:
        return fallback(Degenerate.NO_PARALLAX)
    e, mask = find_essential(p1, p2, k, config)
    if e is None or e.shape != (3, 3) or not np.all(np.isfinite(e)):
        # Several solutions come stacked (3k, 3); RANSAC keeps one, so anything else is a failure.
        return fallback(Degenerate.ESSENTIAL_FAILED)
    try:
        good, rot, t, mask = cv2.recoverPose(e, p1, p2, k, mask=mask)
    except cv2.error:
        return fallback(Degenerate.ESSENTIAL_FAILED)
    if good < config.min_inliers:
        return fallback(Degenerate.FEW_INLIERS, int(good))
    t = t.reshape(3) / np.linalg.norm(t)
    return PairEstimate(relative_motion_ned(rot, t), rot, t, n, int(good), parallax)


@dataclass
class ClassicalStats:
    """What a run did: frames, pairs, degenerate pairs by reason, per-pair points/inliers/parallax, times."""

    frames: int = 0
    skipped: int = 0
    seconds: float = 0.0  # wall time of the whole run, decoding included
    cpu_seconds: float = 0.0  # process CPU time of the run, all threads (steadier than wall on a shared machine)
    points: list[int] = field(default_factory=list)
    inliers: list[int] = field(default_factory=list)
    parallax_px: list[float] = field(default_factory=list)
    degenerate: list[str | None] = field(default_factory=list)  # per pair: a `Degenerate` value or None
    times: StageTimes = field(default_factory=StageTimes)

    def add(self, est: PairEstimate) -> None:
        self.points.append(est.points)
        self.inliers.append(est.inliers)
        self.parallax_px.append(est.parallax_px)
        self.degenerate.append(None if est.degenerate is None else est.degenerate.value)

    @property
    def pairs(self) -> int:
        return len(self.degenerate)

    def summary(self) -> dict:
        reasons = Counter(r for r in self.degenerate if r is not None)
        per_frame = self.seconds / self.frames if self.frames else 0.0
        stage_ms = {k: 1e3 * v / max(self.times.calls[k], 1) for k, v in self.times.seconds.items()}
        return {
            "frames": self.frames, "skipped": self.skipped, "pairs": self.pairs,
            "degenerate": int(sum(reasons.values())), "degenerate_by_reason": dict(reasons),
            "mean_points": float(np.mean(self.points)) if self.points else 0.0,
            "mean_inliers": float(np.mean(self.inliers)) if self.inliers else 0.0,
            "median_parallax_px": float(np.median(self.parallax_px)) if self.parallax_px else 0.0,
            "seconds": self.seconds, "ms_per_frame": 1e3 * per_frame,
            "cpu_ms_per_frame": 1e3 * self.cpu_seconds / self.frames if self.frames else 0.0,
            "stage_ms_per_call": stage_ms,
        }


class ClassicalVO:
    """The classical baseline with the network runtime's API (`Odometry`).

    >>> vo = ClassicalVO(intrinsics=(fx, fy, cx, cy))
    >>> for frame, t in stream:          # frame: (H, W, 3) BGR or (H, W) grey uint8 as cv2 decodes it
    ...     pose = vo.track(frame, t)    # pose.matrix: (4, 4) camera-to-world, camera convention
    """

    def __init__(self, intrinsics: tuple[float, float, float, float], distortion: tuple[float, ...] | None = None,
                 input_size: tuple[int, int] = MODEL_INPUT_SIZE, dis: DISParams = DISParams(),
                 scale: ScaleMode | str = ScaleMode.NETWORK, resize: ResizePolicy | str = ResizePolicy.COVER,
                 bgr: bool = True, config: ClassicalConfig = ClassicalConfig()):
        if intrinsics is None or len(intrinsics) != 4:
            raise InputError("intrinsics (fx, fy, cx, cy) are required")
        self.intrinsics = Intrinsics(*map(float, intrinsics))
        self.distortion = tuple(distortion) if distortion else None
        self.input_size = (int(input_size[0]), int(input_size[1]))
        self.chain = PoseChain(scale)
        self.resize = ResizePolicy(resize)
        self.bgr = bgr
        self.config = config
        self.dis = DISFlow(dis)
        self.stats = ClassicalStats()
        self.reset()

    @property
    def times(self) -> StageTimes:
        return self.stats.times

    def reset(self) -> None:
        """Start a new sequence: the next frame gets the identity pose (and may have another size)."""
        self._prev: dict[str, np.ndarray] | None = None
        self.preprocess: Preprocessor | None = None
        self.last: PairEstimate | None = None
        self.chain.reset()
        self.frames = 0

    def _timed(self, stage: str, fn: Callable, *args):
        t0 = time.perf_counter()
        out = fn(*args)
        self.times.add(stage, time.perf_counter() - t0)
        return out

    def motion(self, prev: dict, cur: dict) -> tuple[np.ndarray, np.ndarray]:
        """The raw motion (6,) of ``cur`` in ``prev`` (caches with a ``grey`` (H, W) uint8 frame) and the
        forward flow used (1, 2, H, W); the pair's details are left in ``self.last``."""
        fw = self._timed("dis_flow", self.dis, prev["grey"], cur["grey"])  # (1, 2, H, W)
        bw = self._timed("dis_flow", self.dis, cur["grey"], prev["grey"])
        hwc = lambda f: np.ascontiguousarray(f[0].transpose(1, 2, 0))  # (H, W, 2)
        step = self.config.grid_step
        p1, p2 = correspondences(hwc(fw), hwc(bw), step, self.config.fb_threshold)
        h, w = prev["grey"].shape
        grid = len(range(step // 2, h, step)) * len(range(step // 2, w, step))
        self.last = self._timed("geometry", estimate_pair, p1, p2, self.preprocess.intrinsics.matrix(), self.config,
                                grid)
        self.stats.add(self.last)
        return self.last.motion, fw

    def track(self, frame: np.ndarray, timestamp: float | None = None, step_length: float | None = None) -> Pose:
        """Add one decoded frame; returns its pose. ``step_length`` (scale mode ``gt``) is the length the
        translation of this step is rescaled to."""
        if self.preprocess is None:
            self.preprocess = Preprocessor(frame.shape[:2], self.input_size, self.intrinsics, self.distortion,
                                           self.resize)
        image = self._timed("preprocess", self.preprocess, frame, self.bgr)  # (1, 3, H, W)
        cur = {"image": image, "grey": grey_u8(image)}
        prev, self._prev = self._prev, cur
        ts = float(self.frames if timestamp is None else timestamp)
        self.frames += 1
        self.stats.frames += 1
        if prev is None:
            return Pose(ts, self.chain.pose, None)
        motion, _ = self.motion(prev, cur)
        return Pose(ts, self.chain.step(motion, step_length), motion)


def run_classical(source: DatasetSequence | FrameSource | str | Path,
                  intrinsics: tuple[float, float, float, float] | None = None,
                  distortion: tuple[float, ...] | None = None, *, scale: ScaleMode | str = ScaleMode.NETWORK,
                  ground_truth: Trajectory | None = None, input_size: tuple[int, int] = MODEL_INPUT_SIZE,
                  dis: DISParams = DISParams(), config: ClassicalConfig = ClassicalConfig(), start: int = 0,
                  stride: int = 1, max_frames: int | None = None, fps: float | None = None,
                  gt_max_diff: float = 0.01, on_pose: Callable[[Pose], None] | None = None,
                  ) -> tuple[Trajectory, np.ndarray, ClassicalStats]:
    """Track a whole sequence: a `DatasetSequence` (its intrinsics, distortion and ground truth unless
    given), a `FrameSource` (start, stride, max_frames and fps are then its own) or a video / image folder /
    glob. Scale mode ``gt`` takes each step's length from the ground truth as mvo-run does
    (`runtime.gt_steps.GroundTruthSteps`: nearest timestamp within ``gt_max_diff`` s), so the ground truth
    must carry timestamps on the frames' clock (`runtime.run_inputs.open_input` and the dataset readers
    stamp a by-index one).

    Returns the trajectory (N poses, camera convention, the frames' timestamps), the raw motions
    (N-1, 6) NED and the run's `ClassicalStats`.
    """
    if isinstance(source, DatasetSequence):
        intrinsics = intrinsics or source.intrinsics
        distortion = distortion if distortion is not None else source.distortion
        ground_truth = ground_truth if ground_truth is not None else source.ground_truth
        frames = FrameSource.from_paths(source.frames, source.timestamps, start, stride, max_frames)
    elif isinstance(source, FrameSource):
        frames = source
    else:
        frames = FrameSource(str(source), fps=fps, start=start, stride=stride, max_frames=max_frames)
    if intrinsics is None:
        raise InputError("intrinsics fx,fy,cx,cy are required for a video or an image folder")
    scale = ScaleMode(scale)
    if scale is ScaleMode.GT and ground_truth is None:
        raise InputError("scale mode 'gt' needs ground truth (--gt FILE, or a dataset folder that has it)")
    steps = GroundTruthSteps(ground_truth, gt_max_diff) if scale is ScaleMode.GT else None
    vo = ClassicalVO(intrinsics, distortion, input_size, dis, scale, config=config)
    poses, stamps, motions = [], [], []
    t0, c0 = time.perf_counter(), time.process_time()
    for frame in frames:
        step = steps.length(stamps[-1], frame.timestamp) if steps is not None and stamps else None
        pose = vo.track(frame.image, frame.timestamp, step)
        poses.append(pose.matrix)
        stamps.append(pose.timestamp)
        if pose.motion is not None:
            motions.append(pose.motion)
        if on_pose is not None:
            on_pose(pose)
    vo.stats.seconds, vo.stats.cpu_seconds = time.perf_counter() - t0, time.process_time() - c0
    vo.stats.skipped = frames.skipped
    if not poses:
        raise InputError(f"no decodable frames to track in {getattr(source, 'root', source)}")
    trajectory = Trajectory(np.stack(poses), np.array(stamps), Convention.CAMERA.value)
    return trajectory, np.array(motions).reshape(-1, 6), vo.stats


# ---------------------------------------------------------------------------------------------- CLI

app = typer.Typer(add_completion=False, pretty_exceptions_show_locals=False,
                  help="Classical monocular VO baseline (DIS flow + essential matrix) with the network's outputs.")


OutputFormat = Enum("OutputFormat", {f.name: f.value for f in TrajectoryFormat if f is not TrajectoryFormat.EUROC},
                    type=str)  # EuRoC csv is read-only
DisPreset = Enum("DisPreset", {name.upper(): name for name in PRESETS}, type=str)  # typer choices from the runtime's


def parse_size(text: str) -> tuple[int, int]:
    """'480x640' -> (480, 640) (height x width)."""
    try:
        h, w = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise InputError(f"--input-size must look like 480x640 (height x width), got '{text}'") from None
    if h < 32 or w < 32:
        raise InputError(f"--input-size must be at least 32x32, got '{text}'")
    return h, w


def header_lines(scale: ScaleMode, config: ClassicalConfig, dis: DISParams, input_size: tuple[int, int]) -> list[str]:
    unit = " (recoverPose gives unit-length steps)" if scale is not ScaleMode.GT else ""
    return [f"method: {METHOD}",
            f"scale: {scale.value}{unit}",
            f"input: {input_size[0]}x{input_size[1]}, DIS {dis.preset}, grid {config.grid_step} px, "
            f"essential matrix {config.method.value} {config.ransac_threshold:g} px / {config.ransac_prob:g}",
            "poses: camera-to-world, x right, y down, z forward"]


def motion_summary(motions: np.ndarray) -> dict:
    """Mean translation norm and rotation angle (deg) per step of (N, 6) motions."""
    if len(motions) == 0:
        return {"mean_translation": 0.0, "mean_rotation_deg": 0.0}
    return {"mean_translation": float(np.mean(np.linalg.norm(motions[:, :3], axis=1))),
            "mean_rotation_deg": float(np.degrees(np.mean(np.linalg.norm(motions[:, 3:], axis=1))))}


def evaluation_report(trajectory: Trajectory, gt: Trajectory, t_max_diff: float) -> tuple[str, dict]:
    """ATE with Sim(3) alignment, and with every step rescaled to the GT motion norm (TartanVO), RPE,
    and the orientation error without any position alignment. A part that cannot be computed (an estimate
    that never moves cannot be Sim(3)-aligned) is reported as such instead of stopping the rest."""
    parts = {
        "sim3": ("ATE, Sim(3) alignment",
                 lambda: evaluate(trajectory, gt, align="sim3", t_max_diff=t_max_diff)),
        "tartanvo_scale": ("ATE, per-frame GT scale (TartanVO protocol), Sim(3) alignment",
                           lambda: evaluate(trajectory, gt, align="sim3", t_max_diff=t_max_diff,
                                            tartanvo_scale=True)),
    }
    lines, record = [], {}
    for key, (title, run) in parts.items():
        lines += ["", f"== {title} =="]
        try:
            record[key] = run()
            lines.append(format_table(record[key], "classical", "ground truth"))
        except EvaluationError as error:
            record[key] = {"error": str(error)}
            lines.append(f"not computed: {error}")
    lines.append("")
    # Rotations need no position alignment (the orientation error aligns the orientations themselves), so
    # these exist even for an estimate that never moves.
    try:
        unaligned = evaluate(trajectory, gt, align="none", t_max_diff=t_max_diff)
        rpe = unaligned["rpe"]
        record["rotation_per_frame_deg"] = rot = rpe["rot_deg"] if rpe else None
        orientation = record["orientation_deg"] = unaligned["rotation_deg"]
        if rot is not None:
            lines.append(f"rotation error per frame (RPE rot, 1 frame, deg): mean {rot['mean']:.4f}, "
                         f"rmse {rot['rmse']:.4f}, max {rot['max']:.4f}")
        lines.append(f"orientation error (orientations aligned, deg):    mean {orientation['mean']:.4f}, "
                     f"rmse {orientation['rmse']:.4f}, max {orientation['max']:.4f}")
    except EvaluationError as error:
        lines.append(f"rotation errors not computed: {error}")
    return "\n".join(lines), record


@app.command()
@one_line_errors
def main_command(
    input: str = typer.Argument(..., help="Video, image folder or glob; a dataset folder with --dataset."),
    intrinsics: Optional[str] = typer.Option(None, "--intrinsics", help="fx,fy,cx,cy in pixels of the input frames, "
                                             "or a calibration file 'fx fy cx cy [k1 k2 p1 p2 [k3]]'."),
    distortion: Optional[str] = typer.Option(None, "--distortion", help="k1,k2,p1,p2[,k3] (OpenCV radial-tangential)."),
    dataset: Optional[DatasetKind] = typer.Option(None, "--dataset", help="Read INPUT as a dataset sequence folder."),
    gt: Optional[Path] = typer.Option(None, "--gt", help="Ground-truth trajectory (TUM, KITTI, TartanAir, EuRoC csv)."),
    scale: ScaleMode = typer.Option(ScaleMode.NETWORK, "--scale", help="Step lengths: as estimated (unit), 1, or GT."),
    output: Path = typer.Option(Path("classical_trajectory.txt"), "--output", "-o", help="Trajectory file to write."),
    fmt: OutputFormat = typer.Option("tum", "--format", help="Trajectory file format."),
    start: int = typer.Option(0, "--start", help="First frame index."),
    stride: int = typer.Option(1, "--stride", help="Use every n-th frame."),
    max_frames: Optional[int] = typer.Option(None, "--max-frames", help="Stop after this many frames."),
    fps: Optional[float] = typer.Option(None, "--fps", help="Frame rate for folders whose names are not timestamps."),
    input_size: str = typer.Option("480x640", "--input-size", help="Preprocessed size HxW (the model's input)."),
    dis_preset: DisPreset = typer.Option(DisPreset.MEDIUM, "--dis-preset", help="OpenCV DIS preset."),
    grid_step: int = typer.Option(ClassicalConfig.grid_step, "--grid-step", help="Pixels between correspondences."),
    method: EssentialMethod = typer.Option(
        ClassicalConfig.method, "--method",
        help="msac: RANSAC sampling, MSAC score, LSQ polish; ransac: plain cv2.RANSAC."),
    min_parallax: float = typer.Option(
        ClassicalConfig.min_parallax, "--min-parallax",
        help="Median rotation-compensated flow (px) below which a pair has no translation."),
    t_max_diff: float = typer.Option(0.01, "--t-max-diff", help="Max timestamp difference to match GT (s)."),
    json_out: Optional[Path] = typer.Option(None, "--json", help="Write stats, evaluation and provenance as JSON."),
) -> None:
    """Track INPUT, write the trajectory, and print ATE / RPE when ground truth is available."""
    # mvo-run's input resolution: frames, calibration, and the ground truth stamped on the frames' clock.
    src = open_input(input, dataset.value if dataset else None, intrinsics, distortion, gt, fps, start, stride,
                     max_frames)
    if src.ground_truth is not None:
        require_common_timestamps(src.ground_truth, src.planned_timestamps(), t_max_diff, src.ground_truth_source)
    size = parse_size(input_size)
    config = ClassicalConfig(grid_step=grid_step, method=method, min_parallax=min_parallax)
    dis = DISParams(preset=dis_preset.value)

    writer: list[TrajectoryWriter] = []  # opened at the first pose, once the frames and intrinsics are known good

    def write(pose: Pose) -> None:
        if not writer:
            header = header_lines(scale, config, dis, size)
            writer.append(TrajectoryWriter(output, fmt.value, header, Convention.CAMERA.value))
        writer[0].write(pose.matrix, pose.timestamp)

    try:
        trajectory, motions, stats = run_classical(
            src.frames, src.intrinsics.as_tuple(), src.distortion, scale=scale, ground_truth=src.ground_truth,
            input_size=size, dis=dis, config=config, gt_max_diff=t_max_diff, on_pose=write)
    finally:
        if writer:
            writer[0].close()
    s = stats.summary()
    reasons = ", ".join(f"{r} {n}" for r, n in s["degenerate_by_reason"].items()) or "none"
    typer.echo(f"classical VO:  {s['frames']} frames, {s['pairs']} pairs, {s['degenerate']} degenerate ({reasons}), "
               f"{s['mean_inliers']:.0f} inliers / {s['mean_points']:.0f} points per pair, "
               f"{s['ms_per_frame']:.1f} ms per frame ({s['cpu_ms_per_frame']:.1f} ms CPU)")
    m = motion_summary(motions)
    typer.echo(f"raw motions:   mean |t| {m['mean_translation']:.4f} per step (before the scale mode), "
               f"mean rotation {m['mean_rotation_deg']:.4f} deg per step")
    typer.echo(f"trajectory:    {output} ({fmt.value}, scale {scale.value})")
    record = {"method": METHOD, "input": str(input), "scale": scale.value, "config": asdict(config),
              "dis": dis.to_manifest(), "input_size": list(size), "stats": s, "motions": m,
              "provenance": provenance()}
    if src.ground_truth is not None:
        text, record["evaluation"] = evaluation_report(trajectory, src.ground_truth, t_max_diff)
        typer.echo(text)
    if json_out is not None:
        json_out.write_text(json.dumps(record, indent=2) + "\n")
        typer.echo(f"results:       {json_out}")


def main() -> None:
    app()


if __name__ == "__main__":
    sys.exit(main())
