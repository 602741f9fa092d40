"""A toy training set in the official layout, made in milliseconds: test scaffolding.

Not a model of anything: textured frames that slide sideways, a camera that moves forward with random
sideways steps and small turns, and the flow that this motion gives for a wall facing the camera 5 m
away (so flow and motion agree and a network can learn the one from the other; the frames do not follow
the motion). ``mvoformer.models.synthetic`` renders real scenes; this only has to be valid input (the
same layout and file types) at any size.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from mvoformer.models.synthetic.camera import PinholeCamera
from mvoformer.models.synthetic.flow import flow_from_depth
from mvoformer.runtime.camera import Intrinsics
from mvoformer.runtime.geometry import compose_motions, ned_to_camera, poses_to_tum

WALL_DEPTH = 5.0


def write_toy_dataset(root: str | Path, sequences: int = 2, frames: int = 6, size: tuple[int, int] = (48, 64),
                      seed: int = 0, split: str = "train", flow_dir: str = "flow_sea") -> Path:
    """Write ``sequences`` sequences of ``frames`` frames of (H, W) = ``size``; returns ``root``."""
    root = Path(root)
    rng = np.random.default_rng(seed)
    h, w = size
    for s in range(sequences):
        name = f"{s:04d}_toy"
        img_dir, flow_path = root / f"{split}_img" / name, root / f"{split}_{flow_dir}" / name
        img_dir.mkdir(parents=True, exist_ok=True)
        flow_path.mkdir(parents=True, exist_ok=True)
        (root / f"{split}_pose").mkdir(parents=True, exist_ok=True)
        texture = cv2.GaussianBlur(rng.integers(0, 256, (h, w + 4 * frames, 3)).astype(np.uint8), (5, 5), 1.5)
        for j in range(frames):
            cv2.imwrite(str(img_dir / f"{j:06d}.png"), np.ascontiguousarray(texture[:, 2 * j:2 * j + w]))
        motions = np.concatenate([rng.normal([0.5, 0.0, 0.0], [0.2, 0.1, 0.05], (frames - 1, 3)),
                                  rng.normal(0.0, 0.02, (frames - 1, 3))], axis=1)  # NED [t, rotvec]
        poses = compose_motions(motions)  # NED camera-to-world, first pose identity
        k = (0.8 * w, 0.8 * w, w / 2, h / 2)
        cam = ned_to_camera(poses)  # camera convention, camera-to-world
        wall = np.full(size, WALL_DEPTH)  # (H, W) z-depth of a wall facing the camera
        for j in range(frames - 1):
            flow = flow_from_depth(wall, PinholeCamera(Intrinsics(*k), w, h), np.linalg.inv(cam[j + 1]) @ cam[j])
            np.save(flow_path / f"{j:06d}.npy", flow.astype(np.float32))
        np.savetxt(root / f"{split}_pose" / f"{name}.txt", poses_to_tum(poses), fmt="%.9f",
                   header="toy poses, NED camera frame; tx ty tz qx qy qz qw")
        (img_dir / "intrinsics.txt").write_text(" ".join(f"{v:g}" for v in k) + "\n")
    return root
