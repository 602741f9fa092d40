"""On a GPU (onnxruntime-gpu): the chained graphs on CUDA through I/O binding against the CPU, fp16 and int8
graphs against fp32, and TensorRT's engine cache reused by a second session. Skipped without the CUDA
provider; ``benchmarks/gpu_check.sh`` runs these and the fps benchmark in one go."""

from __future__ import annotations

import time

import numpy as np
import onnxruntime as ort
import pytest

AVAILABLE = ort.get_available_providers()
if "CUDAExecutionProvider" not in AVAILABLE:
    pytest.skip("no CUDAExecutionProvider (onnxruntime-gpu on a machine with an NVIDIA GPU)", allow_module_level=True)
pytest.importorskip("torch")

from mvoformer.export.reduce import reduce_model_dir  # noqa: E402
from mvoformer.export.registry import PIPELINE_MOTION_TOLERANCE, REDUCED_TOLERANCES  # noqa: E402
from mvoformer.runtime.camera import Intrinsics  # noqa: E402
from mvoformer.runtime.contract import Graph  # noqa: E402
from mvoformer.runtime.model_dir import load_model_dir  # noqa: E402
from mvoformer.runtime.motion.binding import DeviceRunner  # noqa: E402
from mvoformer.runtime.motion.network import NetworkMotion  # noqa: E402
from mvoformer.runtime.precision import Precision  # noqa: E402
from mvoformer.runtime.preprocess import Preprocessor  # noqa: E402
from mvoformer.runtime.providers import create_session  # noqa: E402

from tests.support.clip import CLIP_SIZE, FOCAL, write_kitti_clip  # noqa: E402
from tests.support.tiny_models import tiny_model_dir  # noqa: E402

K = (FOCAL, FOCAL, CLIP_SIZE[1] / 2, CLIP_SIZE[0] / 2)


@pytest.fixture(scope="module")
def models(tmp_path_factory):
    """The tiny full model at fp32, fp16 and int8 (every graph), calibrated on the tests' own clip."""
    tmp = tmp_path_factory.mktemp("gpu")
    fp32 = tiny_model_dir(tmp)
    clip = write_kitti_clip(tmp / "clip")
    out = {"fp32": fp32, "clip": clip}
    for precision in (Precision.FP16, Precision.INT8):
        out[precision.value] = tmp / precision.value
        reduce_model_dir(fp32, out[precision.value], precision, clip, pairs=4, speed_check=False)
    return out


def motions(model_dir, device, clip, frames=4):
    import cv2

    source = NetworkMotion(load_model_dir(model_dir), device)
    images = [cv2.imread(str(clip / "image_2" / f"{i:06d}.png")) for i in range(frames)]
    pre = Preprocessor(images[0].shape[:2], source.input_size, Intrinsics(*K))
    encoded = [source.encode(pre(f, True)) for f in images]
    pairs = [source.pair(a, b, pre.layer, pre.intrinsics) for a, b in zip(encoded, encoded[1:])]
    return source, np.stack([p.motion for p in pairs])


def rel(got, want):
    return float(np.abs(got - want).max() / np.abs(want).max())


def test_cuda_chains_the_graphs_on_the_device_and_equals_the_cpu(models):
    source, cuda = motions(models["fp32"], "cuda", models["clip"])
    assert isinstance(source.device, DeviceRunner) and source.device.device == "cuda"
    assert source.providers[0] == "CUDAExecutionProvider"
    _, cpu = motions(models["fp32"], "cpu", models["clip"])
    assert rel(cuda, cpu) <= PIPELINE_MOTION_TOLERANCE


@pytest.mark.parametrize("precision", [Precision.FP16, Precision.INT8])
def test_reduced_graphs_on_cuda_against_fp32(models, precision):
    _, reduced = motions(models[precision.value], "cuda", models["clip"])
    _, fp32 = motions(models["fp32"], "cpu", models["clip"])
    print(f"{precision.value} on CUDA: motion rel {rel(reduced, fp32):.3g}")
    assert rel(reduced, fp32) <= REDUCED_TOLERANCES[(precision, Graph.POSE_NETWORK, "motion")]


@pytest.mark.skipif("TensorrtExecutionProvider" not in AVAILABLE, reason="no TensorrtExecutionProvider")
def test_tensorrt_builds_engines_once_and_reuses_them(models, tmp_path, monkeypatch):
    monkeypatch.setenv("MVOFORMER_CACHE", str(tmp_path))
    path = load_model_dir(models["fp16"]).graphs[Graph.POSE_NETWORK]
    providers = ["TensorrtExecutionProvider", "CUDAExecutionProvider", "CPUExecutionProvider"]
    feeds = {i.name: np.zeros([d for d in i.shape], np.float32) for i in
             create_session(path, ["CPUExecutionProvider"]).get_inputs()}
    times = []
    for _ in range(2):
        t0 = time.perf_counter()
        session = create_session(path, providers, precision=Precision.FP16)
        session.run(None, feeds)  # the engine is built (or loaded) by the first run
        times.append(time.perf_counter() - t0)
    assert session.get_providers()[0] == "TensorrtExecutionProvider"
    assert any((tmp_path / "tensorrt").iterdir())  # engines and timing cache written
    print(f"TensorRT session + first run: {times[0]:.1f} s building, {times[1]:.1f} s from the cache")
    assert times[1] < times[0] / 2


def test_tensorrt_runs_the_int8_graphs(models):
    if "TensorrtExecutionProvider" not in AVAILABLE:
        pytest.skip("no TensorrtExecutionProvider")
    _, int8 = motions(models["int8"], "tensorrt", models["clip"])
    _, fp32 = motions(models["fp32"], "cpu", models["clip"])
    assert rel(int8, fp32) <= REDUCED_TOLERANCES[(Precision.INT8, Graph.POSE_NETWORK, "motion")]
