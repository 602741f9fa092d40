"""The back end's memory: the window's keyframes, and the frames whose poses are not final yet."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mvoformer.runtime import geometry as G


@dataclass(eq=False)
class Keyframe:
    """A frame the window optimises: its pose, the tracks it saw, and the network's motion since the
    previous keyframe (the prior between the two)."""

    frame: int
    pose: np.ndarray  # (4, 4) camera-to-world
    ids: np.ndarray  # (M,) track ids, ascending
    xy: np.ndarray  # (M, 2) pixels
    weight: np.ndarray  # (M,) observation weights (1: the configured sigma)
    network: np.ndarray  # (4, 4) the network's motion from the previous keyframe (camera convention)
    network_frames: int  # frames in between (the prior's sigma grows with them)

    def drop(self, ids: np.ndarray) -> None:
        keep = ~np.isin(self.ids, ids)
        self.ids, self.xy, self.weight = self.ids[keep], self.xy[keep], self.weight[keep]


def interpolate(a: np.ndarray, b: np.ndarray, alpha: float | np.ndarray) -> np.ndarray:
    """SE(3) interpolation between (4, 4) poses, or (N, 4, 4) batches with (N,) alphas (rotation along the
    geodesic): alpha 0 -> a, 1 -> b. A batch gives each row bit for bit what the row alone gives."""
    a3, b3 = np.asarray(a, np.float64).reshape(-1, 4, 4), np.asarray(b, np.float64).reshape(-1, 4, 4)
    alpha = np.broadcast_to(np.asarray(alpha, np.float64), (a3.shape[0],))
    rotvec = G.matrix_to_rotvec(np.transpose(a3[:, :3, :3], (0, 2, 1)) @ b3[:, :3, :3])  # (N, 3)
    out = np.tile(np.eye(4), (a3.shape[0], 1, 1))
    out[:, :3, :3] = a3[:, :3, :3] @ G.rotvec_to_matrix(alpha[:, None] * rotvec)
    out[:, :3, 3] = (1 - alpha)[:, None] * a3[:, :3, 3] + alpha[:, None] * b3[:, :3, 3]
    return out.reshape(np.shape(a))


def pending_poses(pending: list[Pending]) -> np.ndarray:
    """(N, 4, 4) `Pending.pose` of N pending frames in one batch (the same poses, bit for bit)."""
    out = np.stack([p.before.pose @ p.rel_before for p in pending])
    both = [i for i, p in enumerate(pending) if p.after is not None]
    if both:
        after = np.stack([pending[i].after.pose @ pending[i].rel_after for i in both])
        alpha = np.array([pending[i].alpha for i in both])
        out[both] = interpolate(out[both], after, alpha)
    return out


@dataclass(eq=False)
class Pending:
    """A frame whose pose can still change: held relative to the keyframe before it (and the one after it,
    once there is one), with the tracks it saw, so its pose can be solved again on the final landmarks."""

    record: object  # the stage's FrameRecord
    before: Keyframe
    rel_before: np.ndarray  # (4, 4) before.pose^-1 @ pose, when tracked
    ids: np.ndarray  # (M,) tracks seen in this frame
    xy: np.ndarray  # (M, 2)
    after: Keyframe | None = None
    rel_after: np.ndarray | None = None

    @property
    def frame(self) -> int:
        return self.record.index

    def pose(self) -> np.ndarray:
        """(4, 4) camera-to-world as the keyframes now stand: carried by both, blended by position."""
        a = self.before.pose @ self.rel_before
        if self.after is None:
            return a
        return interpolate(a, self.after.pose @ self.rel_after, self.alpha)

    @property
    def alpha(self) -> float:
        """Where the frame lies between its keyframes: 0 at the one before, 1 at the one after."""
        return (self.frame - self.before.frame) / max(self.after.frame - self.before.frame, 1)

    def solve_on(self, landmarks: dict, minimum: int) -> tuple[np.ndarray, np.ndarray]:
        """The tracks (ids, xy) to solve the final pose on: those both keyframes around it saw and that have a
        landmark, where there are ``minimum`` of them; else all it saw. Every frame between two keyframes
        then rests on the same landmarks, the ones the window adjusted from both sides, so the poses do not
        jump where tracks are born or die (replays: rotation error lower on 12 of 13 clips)."""
        if self.after is not None:
            both = np.flatnonzero(np.isin(self.ids, self.before.ids) & np.isin(self.ids, self.after.ids))
            shared = both[np.fromiter((int(i) in landmarks for i in self.ids[both]), bool, both.size)]
            if shared.size >= minimum:
                return self.ids[shared], self.xy[shared]
        return self.ids, self.xy

    def bracket(self, after: Keyframe) -> None:
        """The next keyframe exists: hold the frame relative to it too."""
        self.after = after
        self.rel_after = np.linalg.inv(after.pose) @ (self.before.pose @ self.rel_before)

    def become(self, keyframe: Keyframe) -> None:
        """This frame is the keyframe itself."""
        self.before, self.rel_before, self.after, self.rel_after = keyframe, np.eye(4), None, None
