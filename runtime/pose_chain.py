"""Relative motions -> camera poses, the same for every motion source (the network, the classical baseline).

Motions are composed as the official ``motion_ses2pose_quats`` does (P_t = P_{t-1} @ M_t in the NED
camera frame, first pose identity) after the scale mode sets each step's length; poses come out in the
camera convention users expect (x right, y down, z forward). Only the current pose is kept.
"""

from __future__ import annotations

from enum import Enum

import numpy as np

from mvoformer.runtime.geometry import motions_to_matrices, ned_to_camera


class ScaleMode(str, Enum):
    NETWORK = "network"  # translation as predicted (the official no-ground-truth path)
    UNIT = "unit"  # every step has length 1
    GT = "gt"  # every step rescaled to a given length (the ground-truth motion norm, TartanVO protocol)


def scale_step(motion: np.ndarray, mode: ScaleMode, step_length: float | None = None) -> np.ndarray:
    """(6,) motion -> (6,) with its translation set to the length the scale mode asks for."""
    step = np.asarray(motion, dtype=np.float64).copy()
    if mode is ScaleMode.NETWORK:
        return step
    if mode is ScaleMode.GT and step_length is None:
        raise ValueError("scale mode 'gt' needs the ground-truth step length of every pair")
    length = 1.0 if mode is ScaleMode.UNIT else float(step_length)
    norm = np.linalg.norm(step[:3])
    step[:3] = step[:3] * (length / norm) if norm > 0 else 0.0
    return step


class PoseChain:
    def __init__(self, scale: ScaleMode | str = ScaleMode.NETWORK):
        self.scale = ScaleMode(scale)
        self.reset()

    def reset(self) -> None:
        self._pose = np.eye(4)  # NED

    def step(self, motion: np.ndarray, step_length: float | None = None) -> np.ndarray:
        """Append one raw motion (6,) of the new frame in the previous one; returns the new camera pose."""
        self._pose = self._pose @ motions_to_matrices(scale_step(motion, self.scale, step_length)[None])[0]
        return self.pose

    def after(self, motions: np.ndarray, step_lengths: list[float | None]) -> np.ndarray:
        """The camera pose (4, 4) that stepping through motions (N, 6) would give, without stepping: the
        chain stays where it is. In one batch, the same pose as N `step` calls."""
        scaled = np.stack([scale_step(m, self.scale, n) for m, n in zip(motions, step_lengths)])
        pose = self._pose
        for m in motions_to_matrices(scaled):
            pose = pose @ m
        return ned_to_camera(pose[None])[0]

    @property
    def pose(self) -> np.ndarray:
        """(4, 4) camera-to-world of the latest frame, camera convention."""
        return ned_to_camera(self._pose[None])[0]
