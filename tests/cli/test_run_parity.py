"""mvo-run end to end: the motions it writes are TorchPipeline's (export tolerance), for a video and for the
same frames as an image folder, flow_only + DIS and full + Sea-RAFT; two runs give byte-identical files."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from mvoformer.runtime.camera import Intrinsics
from mvoformer.runtime.preprocess import intrinsics_layer
from mvoformer.runtime.run.outputs import read_motions

torch = pytest.importorskip("torch")

from mvoformer.export.parity import parity  # noqa: E402
from mvoformer.export.registry import PIPELINE_MOTION_TOLERANCE  # noqa: E402
from mvoformer.models.pipeline import TorchPipeline  # noqa: E402

from tests.support.tiny_models import TINY_SIZE, tiny_model_dir, tiny_models  # noqa: E402

FRAMES = 6
FPS = 10.0


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    """A synthetic video at the tiny model's input size (so preprocessing only reorders channels), its
    intrinsics, and its frames as decoded (BGR uint8) written to a PNG folder."""
    from mvoformer.models.synthetic.clip import render_clip

    out = tmp_path_factory.mktemp("clip")
    record = render_clip(out, seed=7, n_frames=FRAMES, size=TINY_SIZE, fps=FPS, video=True)
    cap = cv2.VideoCapture(str(out / record["media"]))
    decoded = [cap.read()[1] for _ in range(FRAMES)]
    cap.release()
    (out / "png").mkdir()
    for i, image in enumerate(decoded):
        cv2.imwrite(str(out / "png" / f"{i:06d}.png"), image)
    return out / record["media"], out / "png", Intrinsics(*record["intrinsics"]), decoded


def torch_motions(models, decoded: list[np.ndarray], k: Intrinsics) -> np.ndarray:
    """TorchPipeline on the decoded frames, converted here (BGR uint8 -> RGB float [0, 255])."""
    from mvoformer.runtime.contract import FlowSource
    from mvoformer.runtime.dis_flow import DISFlow, grey_u8

    images = [np.ascontiguousarray(f[:, :, ::-1].transpose(2, 0, 1)[None], dtype=np.float32) for f in decoded]
    flows = None
    if models.flow_source is FlowSource.DIS:
        dis = DISFlow(models.dis)
        flows = [torch.from_numpy(dis(grey_u8(a), grey_u8(b))) for a, b in zip(images, images[1:])]
    layer = torch.from_numpy(intrinsics_layer(*TINY_SIZE, k)[None])  # (1, 2, H, W)
    pipeline = TorchPipeline(models.decoder, models.sea_raft, models.dino)
    return pipeline.motions([torch.from_numpy(i) for i in images], layer, flows).numpy()


@pytest.mark.parametrize("configuration,flow_source", [
    ("flow_only", "dis"),
    pytest.param("full", "sea_raft", marks=pytest.mark.slow),  # ~40 s on 2 cores, mostly the tiny export
])
def test_motions_equal_torch_pipeline_and_runs_are_deterministic(clip, tmp_path, configuration, flow_source,
                                                                  mvo_run):
    video, folder, k, decoded = clip
    model = tiny_model_dir(tmp_path, configuration, flow_source)
    kk = ",".join(f"{v:.17g}" for v in k.as_tuple())
    for name, source, extra in (("video", video, []), ("folder", folder, ["--fps", FPS]),
                                ("again", video, [])):
        result = mvo_run(source, "--intrinsics", kk, "--model", model, "-o", tmp_path / f"{name}.txt",
                         "--motions", tmp_path / f"{name}_m.txt", "--device", "cpu", *extra)
        assert result.exit_code == 0, (result.stdout, result.stderr)
    got = read_motions(tmp_path / "video_m.txt")
    expected = torch_motions(tiny_models(configuration, flow_source), decoded, k)
    p = parity(got, expected)
    print(f"{configuration}/{flow_source}: {p.describe()}")
    assert got.shape == (FRAMES - 1, 6) and p.scale > 1e-3
    assert p.within(PIPELINE_MOTION_TOLERANCE), p.describe()
    for suffix in (".txt", "_m.txt"):  # determinism: the same run twice, byte for byte
        assert (tmp_path / f"video{suffix}").read_bytes() == (tmp_path / f"again{suffix}").read_bytes()
        assert data_lines(tmp_path / f"video{suffix}") == data_lines(tmp_path / f"folder{suffix}")  # same pixels


def data_lines(path) -> list[str]:
    return [line for line in path.read_text().splitlines() if not line.startswith("#")]
