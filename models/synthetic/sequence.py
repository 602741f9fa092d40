"""One synthetic sequence from a seed: intrinsics, trajectory, scene, then frames with exact ground truth.

``plan_sequence`` draws everything random (deterministic in the spec); ``iter_frames`` renders frame by
frame so that long sequences never sit in memory; ``render_sequence`` stacks a short one.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from mvoformer.runtime.geometry import camera_to_ned

from .camera import MotionKind, PinholeCamera, make_trajectory, random_camera
from .flow import exact_flow
from .render import render
from .scene import Scene, make_scene


@dataclass(frozen=True)
class SequenceSpec:
    """Everything a sequence depends on. The trajectory's random shape spans all n_frames, so the same
    seed with another n_frames gives another sequence (not a prefix of it)."""

    kind: MotionKind
    n_frames: int
    height: int = 240
    width: int = 320
    seed: int = 0
    supersample: int = 1  # s x s samples per pixel for the image; geometry stays at pixel centres
    fps: float = 10.0  # only for timestamps in the outputs


@dataclass(frozen=True)
class SequencePlan:
    spec: SequenceSpec
    camera: PinholeCamera
    poses: np.ndarray  # (N, 4, 4) camera-to-world, camera convention (x right, y down, z forward)
    scene: Scene

    @property
    def poses_ned(self) -> np.ndarray:
        """(N, 4, 4) camera-to-world in TartanAir's NED camera frame (x forward, y right, z down)."""
        return camera_to_ned(self.poses)


@dataclass(frozen=True)
class Frame:
    index: int
    image: np.ndarray  # (H, W, 3) uint8 RGB
    depth: np.ndarray  # (H, W) float32 z-depth, metres
    dynamic: np.ndarray  # (H, W) bool: pixel shows an independently moving box
    flow: np.ndarray | None  # (H, W, 2) float32 flow to the next frame, pixels (dx, dy); None for the last
    valid: np.ndarray | None  # (H, W) bool: flow target visible in the next frame; None for the last


@dataclass(frozen=True)
class Sequence:
    plan: SequencePlan
    images: np.ndarray  # (N, H, W, 3) uint8 RGB
    depths: np.ndarray  # (N, H, W) float32
    dynamic: np.ndarray  # (N, H, W) bool
    flows: np.ndarray  # (N - 1, H, W, 2) float32
    valid: np.ndarray  # (N - 1, H, W) bool


def plan_sequence(spec: SequenceSpec) -> SequencePlan:
    if spec.n_frames < 2:
        raise ValueError(f"a sequence needs at least 2 frames, got n_frames={spec.n_frames}")
    if spec.height < 16 or spec.width < 16:
        raise ValueError(f"image size must be at least 16x16, got {spec.height}x{spec.width}")
    kind = MotionKind(spec.kind)
    # The kind is part of the seed, so that one seed gives unrelated scenes of different kinds.
    rng = np.random.default_rng([int(spec.seed), list(MotionKind).index(kind), 20260713])
    camera = random_camera(rng, spec.height, spec.width)
    poses = make_trajectory(rng, kind, spec.n_frames)
    scene = make_scene(rng, kind, poses)
    return SequencePlan(spec, camera, poses, scene)


def iter_frames(plan: SequencePlan) -> Iterator[Frame]:
    """Render every frame and its flow to the next one, in order."""
    n = plan.spec.n_frames
    for i in range(n):
        image, surf = render(plan.scene, plan.camera, plan.poses[i], i, plan.spec.supersample)
        flow = valid = None
        if i + 1 < n:
            flow, valid = exact_flow(plan.scene, plan.camera, surf, plan.poses[i + 1], i)
        yield Frame(i, image, surf.depth.astype(np.float32), plan.scene.is_moving(surf.obj), flow, valid)


def render_sequence(spec: SequenceSpec) -> Sequence:
    """Render a whole (short) sequence into memory."""
    plan = plan_sequence(spec)
    frames = list(iter_frames(plan))
    return Sequence(
        plan=plan,
        images=np.stack([f.image for f in frames]),
        depths=np.stack([f.depth for f in frames]),
        dynamic=np.stack([f.dynamic for f in frames]),
        flows=np.stack([f.flow for f in frames[:-1]]),
        valid=np.stack([f.valid for f in frames[:-1]]),
    )
