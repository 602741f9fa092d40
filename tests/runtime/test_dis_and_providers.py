"""DIS flow source and execution-provider selection."""

import logging

import numpy as np
import onnxruntime as ort
import pytest

from mvoformer.runtime.dis_flow import DISFlow, DISParams, grey_u8
from mvoformer.runtime.providers import Device, resolve_providers


def textured(h=96, w=128, seed=0):
    rng = np.random.default_rng(seed)
    import cv2
    img = cv2.GaussianBlur(rng.uniform(0, 255, (h, w)).astype(np.float32), (0, 0), 2.0)
    return cv2.normalize(img, None, 0, 255, cv2.NORM_MINMAX)


def test_dis_recovers_a_translation_and_is_deterministic():
    base = textured(h=120, w=160)
    prev = base[10:106, 10:138]
    cur = base[10 + 2:106 + 2, 10 + 3:138 + 3]  # content moves by (-3, -2) pixels
    rgb = lambda g: np.repeat(g[None], 3, axis=0)[None]
    dis = DISFlow(DISParams())
    flow = dis(grey_u8(rgb(prev)), grey_u8(rgb(cur)))
    assert flow.shape == (1, 2, 96, 128) and flow.dtype == np.float32
    interior = flow[0, :, 16:-16, 16:-16]
    np.testing.assert_allclose(np.median(interior[0]), -3.0, atol=0.1)
    np.testing.assert_allclose(np.median(interior[1]), -2.0, atol=0.1)
    dis(grey_u8(rgb(cur)), grey_u8(rgb(prev)))  # another pair in between changes nothing
    np.testing.assert_array_equal(dis(grey_u8(rgb(prev)), grey_u8(rgb(cur))), flow)


def test_dis_params_round_trip_and_bad_preset():
    p = DISParams(preset="fast", finest_scale=1)
    assert DISParams.from_manifest(p.to_manifest()) == p
    with pytest.raises(ValueError, match="preset"):
        DISFlow(DISParams(preset="slowest"))


def test_providers_cpu_and_fallback(caplog):
    assert resolve_providers("cpu") == ["CPUExecutionProvider"]
    assert resolve_providers(Device.AUTO)[-1] == "CPUExecutionProvider"
    if "CUDAExecutionProvider" not in ort.get_available_providers():
        with caplog.at_level(logging.WARNING, logger="mvoformer"):
            assert resolve_providers("cuda") == ["CPUExecutionProvider"]
        assert "running on the CPU" in caplog.text
    with pytest.raises(ValueError):
        resolve_providers("gpu")
