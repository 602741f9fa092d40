"""The Rerun view: a run written to an .rrd recording holds the camera, the trajectory, the frames and
their flow, one row per pose, as Rerun's own reader (the `rerun rrd` command) finds them."""

import os
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from mvoformer.runtime.viz import RunView, flow_image

K = np.array([[300.0, 0.0, 160.0], [0.0, 300.0, 120.0], [0.0, 0.0, 1.0]])


def rerun_cli(*args: str) -> subprocess.CompletedProcess:
    cli = Path(sys.executable).parent / "rerun"
    env = {**os.environ, "CI": "1"}  # the CLI's usage analytics stay off on CI machines
    return subprocess.run([str(cli), *args], capture_output=True, text=True, env=env, timeout=120)


def test_flow_image_encodes_direction_and_length():
    flow = np.zeros((1, 2, 4, 4), np.float32)
    flow[0, 0, :, :2] = 3.0  # left half moves right
    rgb = flow_image(flow)
    assert rgb.shape == (4, 4, 3) and rgb.dtype == np.uint8
    assert rgb[:, 2:].max() == 0 and rgb[:, :2].max() == 255  # still: black; moving: full value


def test_a_recording_holds_every_pose(tmp_path):
    pytest.importorskip("rerun")
    rrd = tmp_path / "run.rrd"
    view = RunView("test", rrd=rrd)
    rng = np.random.default_rng(0)
    view.ground_truth(np.c_[np.zeros(10), np.zeros(10), np.arange(10.0)])
    for i in range(10):
        pose = np.eye(4)
        pose[2, 3] = float(i)
        image = rng.uniform(0, 255, (1, 3, 24, 32)).astype(np.float32)
        flow = rng.normal(0, 1, (1, 2, 24, 32)).astype(np.float32)
        view.pose(i, 0.1 * i, pose, K, (24, 32), image, flow if i else None)
        if i % 2:  # the provisional pose of a newer frame (`Odometry.latest`)
            record = SimpleNamespace(index=i + 3, intrinsics=SimpleNamespace(matrix=lambda: K), image=image)
            view.live(SimpleNamespace(matrix=pose, timestamp=0.1 * i + 0.3, record=record))
    view.close()
    assert rerun_cli("rrd", "verify", str(rrd)).returncode == 0
    listing = rerun_cli("rrd", "print", str(rrd)).stdout
    chunks = [line for line in listing.splitlines() if line.startswith("Chunk(")]

    def rows(entity: str, column: str) -> int:
        return sum(int(line.split(" with ")[1].split()[0]) for line in chunks
                   if f" - {entity} - " in line and column in line)

    assert rows("/world/camera", "Transform3D:translation") == 10
    assert rows("/world/camera", "Pinhole:image_from_camera") == 10
    assert rows("/world/trajectory", "LineStrips3D:strips") == 10
    assert rows("/world/camera/image", "EncodedImage:blob") == 10
    assert rows("/flow", "EncodedImage:blob") == 9
    assert rows("/world/ground_truth", "LineStrips3D:strips") == 1
    assert rows("/world/live", "Transform3D:translation") == 5 and rows("/world/live", "Pinhole:color") == 5
