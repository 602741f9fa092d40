"""Preprocessing equals the official CropCenter + make_intrinsics_layer, with the intrinsics following."""

import numpy as np
import pytest

from mvoformer.runtime.camera import Intrinsics, check_intrinsics, parse_numbers
from mvoformer.runtime.errors import InputError
from mvoformer.runtime.preprocess import CropTransform, Preprocessor, ResizePolicy, intrinsics_layer, to_rgb_float

torch = pytest.importorskip("torch")
F = torch.nn.functional


def official_crop_center(img_chw: np.ndarray, k: Intrinsics, th=480, tw=640):
    """The official CropCenter arithmetic, written out in torch for reference."""
    img = torch.from_numpy(img_chw)
    h, w = img.shape[1:]
    scale_h = th / h if th > h else 1.0
    scale_w = tw / w if tw > w else 1.0
    scale = 1.0
    if scale_h > 1 or scale_w > 1:
        scale = max(scale_h, scale_w)
        w, h = int(round(w * scale)), int(round(h * scale))
        img = F.interpolate(img[None], size=(h, w), mode="bilinear", align_corners=False)[0]
    x1, y1 = int((w - tw) / 2), int((h - th) / 2)
    hh, ww = torch.meshgrid(torch.arange(th), torch.arange(tw), indexing="ij")
    fx, fy, cx, cy = k.fx * scale, k.fy * scale, k.cx * scale - x1, k.cy * scale - y1
    layer = torch.stack(((ww.float() - cx + 0.5) / fx, (hh.float() - cy + 0.5) / fy))
    return img[:, y1:y1 + th, x1:x1 + tw].numpy(), layer.numpy(), (fx, fy, cx, cy)


@pytest.mark.parametrize("size,k", [
    ((376, 1241), Intrinsics(707.0912, 707.0912, 601.8873, 183.1104)),  # KITTI: upscaled x1.2766
    ((480, 752), Intrinsics(458.654, 457.296, 367.215, 248.375)),  # EuRoC: cropped only
    ((480, 640), Intrinsics(320.0, 320.0, 320.0, 240.0)),  # TartanAir: identity
    ((360, 640), Intrinsics(772.548, 772.548, 320.0, 180.0)),  # Shibuya: upscaled x1.333
])
def test_matches_official_crop_center(size, k):
    rng = np.random.default_rng(0)
    frame = rng.integers(0, 256, size=(*size, 3), dtype=np.uint8)
    pre = Preprocessor(size, (480, 640), k, policy=ResizePolicy.OFFICIAL)
    ours = pre(frame)[0]
    rgb = frame[:, :, ::-1].astype(np.float32).transpose(2, 0, 1).copy()
    ref_img, ref_layer, ref_k = official_crop_center(rgb, k)
    np.testing.assert_allclose(pre.intrinsics.as_tuple(), ref_k, rtol=1e-12)
    np.testing.assert_allclose(pre.layer[0], ref_layer, atol=1e-6)
    # cv2's float bilinear and torch's differ by float rounding: ~0.01 grey levels, far below the uint8 step
    np.testing.assert_allclose(ours, ref_img, atol=0.02)
    # the cover policy is the same for every input no larger than the target
    np.testing.assert_array_equal(Preprocessor(size, (480, 640), k)(frame), pre(frame))


def test_cover_downscales_large_video():
    t = CropTransform.fit((1080, 1920), (480, 640), ResizePolicy.COVER)
    assert t.resized == (480, 853) and t.offset == (0, 106)
    k = t.intrinsics(Intrinsics(1500, 1500, 960, 540))
    np.testing.assert_allclose(k.as_tuple(), (1500 * 4 / 9, 1500 * 4 / 9, 960 * 4 / 9 - 106, 240))
    assert CropTransform.fit((1080, 1920), (480, 640), ResizePolicy.OFFICIAL).scale == 1.0


def test_intrinsics_layer_formula():
    k = Intrinsics(100.0, 50.0, 2.0, 1.0)
    layer = intrinsics_layer(3, 4, k)
    assert layer.shape == (2, 3, 4)
    np.testing.assert_allclose(layer[0, 0], (np.arange(4) - 2 + 0.5) / 100, rtol=1e-6)
    np.testing.assert_allclose(layer[1, :, 0], (np.arange(3) - 1 + 0.5) / 50, rtol=1e-6)


def test_grey_and_alpha_become_rgb():
    grey = np.arange(12, dtype=np.uint8).reshape(3, 4)
    out = to_rgb_float(grey)
    assert out.shape == (3, 4, 3) and np.all(out[..., 0] == out[..., 2])
    bgra = np.zeros((2, 2, 4), np.uint8)
    bgra[..., 0] = 10  # blue
    assert to_rgb_float(bgra)[0, 0].tolist() == [0, 0, 10]
    assert to_rgb_float(np.full((2, 2), 65535, np.uint16)).max() == pytest.approx(255.0)


def test_bgr_becomes_rgb_exactly():
    rng = np.random.default_rng(0)
    for frame, scale in ((rng.integers(0, 256, (5, 7, 3), dtype=np.uint8), 1.0),
                         (rng.integers(0, 65536, (5, 7, 3), dtype=np.uint16), 257.0)):
        rgb = frame[:, :, ::-1].astype(np.float32) / scale
        np.testing.assert_array_equal(to_rgb_float(frame), rgb)
        np.testing.assert_array_equal(to_rgb_float(frame, bgr=False), rgb[:, :, ::-1])


@pytest.mark.parametrize("text,msg", [("1,2,3", "needs 4"), ("a,b,c,d", "must be numbers"),
                                      ("1,2,3,inf", "finite")])
def test_parse_errors(text, msg):
    with pytest.raises(InputError, match=msg):
        parse_numbers(text, "--intrinsics", (4,))


@pytest.mark.parametrize("k,msg", [(Intrinsics(0, 1, 1, 1), "positive"), (Intrinsics(1, -1, 1, 1), "positive"),
                                   (Intrinsics(1, 1, 700, 1), "outside"), (Intrinsics(1, 1, 1, -3), "outside")])
def test_intrinsics_checks(k, msg):
    with pytest.raises(InputError, match=msg):
        check_intrinsics(k, 640, 480)


def test_size_change_mid_stream_is_refused():
    pre = Preprocessor((48, 64), (32, 32), Intrinsics(50, 50, 32, 24))
    pre(np.zeros((48, 64, 3), np.uint8))
    with pytest.raises(InputError, match="size changed"):
        pre(np.zeros((50, 64, 3), np.uint8))


def test_undistortion_keeps_intrinsics_and_straightens():
    """A point distorted by OpenCV's model lands back at its pinhole projection."""
    import cv2
    k = Intrinsics(200.0, 200.0, 160.0, 120.0)
    dist = (-0.3, 0.1, 0.001, -0.001)
    img = np.zeros((240, 320), np.uint8)
    ideal = np.array([[250.0, 60.0]])
    norm = (ideal - [k.cx, k.cy]) / [k.fx, k.fy]
    pts, _ = cv2.projectPoints(np.array([[*norm[0], 1.0]]), np.zeros(3), np.zeros(3), k.matrix(), np.array(dist))
    u, v = np.rint(pts[0, 0]).astype(int)
    img[v - 1:v + 2, u - 1:u + 2] = 255
    pre = Preprocessor((240, 320), (240, 320), k, distortion=dist)
    out = pre(img)[0, 0]
    yy, xx = np.nonzero(out > 60)
    assert abs(xx.mean() - ideal[0, 0]) < 1.5 and abs(yy.mean() - ideal[0, 1]) < 1.5


def _blob(h: int, w: int, x0: float, y0: float) -> np.ndarray:
    yy, xx = np.mgrid[0:h, 0:w]
    g = 255.0 * np.exp(-((xx - x0) ** 2 + (yy - y0) ** 2) / (2 * 6.0 ** 2))
    return np.repeat(g[:, :, None], 3, axis=2).astype(np.float32)


@pytest.mark.parametrize("src, x0, y0", [((370, 1226), 640.3, 150.7), ((1080, 1920), 1200.2, 700.9),
                                         ((120, 160), 70.4, 50.6)])
def test_pixel_intrinsics_project_where_the_resized_image_shows_it(src, x0, y0):
    """A blob at an OpenCV pixel of the source lands, after resize + crop, where pixel_intrinsics projects
    its ray (to 1e-3 px); the official transform is off by about 0.5 (s - 1) px, which the network's
    parity needs but geometry on the pixels must not use."""
    k = Intrinsics(0.6 * src[1], 0.6 * src[1], 0.49 * src[1], 0.52 * src[0])
    pre = Preprocessor(src, (240, 320), k)
    out = pre(_blob(*src, x0, y0), bgr=False)[0, 0]  # (240, 320)
    yy, xx = np.mgrid[0:240, 0:320]
    seen = np.array([(out * xx).sum(), (out * yy).sum()]) / out.sum()
    ray = np.array([(x0 - k.cx) / k.fx, (y0 - k.cy) / k.fy])

    def projected(kk):
        return np.array([kk.fx * ray[0] + kk.cx, kk.fy * ray[1] + kk.cy])

    assert np.abs(projected(pre.pixel_intrinsics) - seen).max() < 1e-3
    s = pre.crop.scale
    assert np.abs(projected(pre.intrinsics) - seen).max() == pytest.approx(0.5 * abs(s - 1), abs=0.15)


def test_pixel_intrinsics_without_a_resize_are_the_official_ones():
    k = Intrinsics(300.0, 301.0, 170.5, 118.25)
    pre = Preprocessor((240, 400), (240, 320), k)  # a crop only
    assert pre.pixel_intrinsics == pre.intrinsics
