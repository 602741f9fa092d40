"""The device path of the network motion source (I/O binding, `runtime/motion/binding.py`) run on the CPU
provider: every graph's outputs stay bound values from graph to graph and the motions, flows and
uncertainties equal the host path's bit for bit. The bundled DIS model (torch-free) and a tiny full model."""

from __future__ import annotations

import numpy as np
import onnxruntime as ort
import pytest

from mvoformer.runtime.camera import Intrinsics
from mvoformer.runtime.model_dir import load_model_dir
from mvoformer.runtime.motion.binding import DeviceRunner, device_of
from mvoformer.runtime.motion.network import NetworkMotion
from mvoformer.runtime.preprocess import Preprocessor

K = (120.0, 120.0, 80.0, 64.0)


def frames(count, size, seed=0):
    """Smooth random RGB frames moving (+2, +1) px per frame, as decoded (H, W, 3) uint8."""
    rng = np.random.default_rng(seed)
    import cv2

    h, w = size
    big = cv2.GaussianBlur(rng.uniform(0, 255, (h + 40, w + 40, 3)).astype(np.float32), (0, 0), 3.0)
    big = cv2.normalize(big, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)
    return [big[20 - k:20 - k + h, 20 - 2 * k:20 - 2 * k + w] for k in range(count)]


def motions(source, images, intrinsics):
    pre = Preprocessor(images[0].shape[:2], source.input_size, Intrinsics(*intrinsics))
    encoded = [source.encode(pre(f, True)) for f in images]
    return [source.pair(a, b, pre.layer, pre.intrinsics) for a, b in zip(encoded, encoded[1:])]


def same_pairs(host, bound):
    for a, b in zip(host, bound, strict=True):
        assert np.array_equal(a.motion, b.motion) and np.array_equal(a.flow, b.flow)
        assert (a.uncertainty is None) == (b.uncertainty is None)
        if a.uncertainty is not None:
            assert np.array_equal(a.uncertainty, b.uncertainty)
    assert np.abs(host[0].motion).max() > 0


def test_device_of_binds_under_gpu_providers_only():
    assert device_of(["CUDAExecutionProvider", "CPUExecutionProvider"]) == "cuda"
    assert device_of(["TensorrtExecutionProvider", "CUDAExecutionProvider"]) == "cuda"
    assert device_of(["CPUExecutionProvider"]) is None and device_of(["OpenVINOExecutionProvider"]) is None


def test_the_cpu_path_binds_nothing():
    assert NetworkMotion(load_model_dir(), "cpu").device is None


def test_bound_dis_model_equals_the_host_path():
    spec = load_model_dir()
    images = frames(4, (240, 320))
    host = motions(NetworkMotion(spec, "cpu", threads=2), images, (300.0, 300.0, 160.0, 120.0))
    source = NetworkMotion(spec, "cpu", threads=2, bind="cpu")
    assert isinstance(source.device, DeviceRunner)
    same_pairs(host, motions(source, images, (300.0, 300.0, 160.0, 120.0)))


def test_bound_full_model_keeps_values_bound_between_graphs_and_equals_the_host_path(tmp_path):
    pytest.importorskip("torch")
    from tests.support.tiny_models import TINY_SIZE, tiny_model_dir

    spec = load_model_dir(tiny_model_dir(tmp_path))
    images = frames(3, TINY_SIZE)
    host = motions(NetworkMotion(spec, "cpu", threads=2), images, K)
    source = NetworkMotion(spec, "cpu", threads=2, bind="cpu")
    fed = []
    run = source.chain.run
    source.chain.run = lambda graph, feeds: fed.append(feeds) or run(graph, feeds)
    same_pairs(host, motions(source, images, K))
    assert fed and all(isinstance(v, ort.OrtValue) for feeds in fed for v in feeds.values())
