"""Affine templates: a known warp is recovered to hundredths of a pixel; tracks through a zoom (forward
motion) do not drift where frame-to-frame LK does; a template that no longer matches starts again on the
current image and its track lives on."""

import cv2
import numpy as np

from mvoformer.runtime.backend.patches import AffinePatches
from mvoformer.runtime.backend.tracks import TrackConfig, Tracks

from tests.runtime.backend.test_tracks import H, W, texture


def view(tex: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    """The frame showing ``tex`` mapped by the (2, 3) affine ``matrix`` (texture -> frame pixels)."""
    return cv2.warpAffine(tex, matrix.astype(np.float32), (W, H), flags=cv2.INTER_CUBIC)


def zoom(tex: np.ndarray, scale: float, dx: float) -> np.ndarray:
    """(2, 3): ``tex`` scaled about its centre to the frame's, moved right by ``dx`` px."""
    c = np.array([tex.shape[1] / 2, tex.shape[0] / 2])
    return np.array([[scale, 0, W / 2 - scale * c[0] + dx], [0, scale, H / 2 - scale * c[1]]])


def frame_to_frame(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(3, 3) pixel map from the frame of texture map ``a`` to that of ``b``."""
    return np.vstack([b, [0, 0, 1]]) @ np.linalg.inv(np.vstack([a, [0, 0, 1]]))


def map_flow(m: np.ndarray) -> np.ndarray:
    """(1, 2, H, W) flow of the pixel map ``m``."""
    y, x = np.mgrid[0:H, 0:W].astype(np.float64)
    return np.stack([m[0, 0] * x + m[0, 1] * y + m[0, 2] - x, m[1, 0] * x + m[1, 1] * y + m[1, 2] - y])[None].astype(np.float32)


def corners(image: np.ndarray) -> np.ndarray:
    tracks = Tracks((H, W))
    tracks.spawn(image)
    return tracks.xy[(tracks.xy[:, 0] > 30) & (tracks.xy[:, 0] < W - 30) & (tracks.xy[:, 1] > 30) & (tracks.xy[:, 1] < H - 30)]


def test_a_known_affine_warp_is_recovered_from_a_guess_half_a_pixel_off():
    tex = texture()
    first = zoom(tex, 1.0, 0.0)
    a = view(tex, first)
    xy = corners(a)
    angle = np.radians(1.5)
    linear = 1.06 * np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    m = np.hstack([linear, (np.array([W / 2, H / 2]) - linear @ [W / 2, H / 2] + [0.37, -0.61])[:, None]])
    b = view(tex, (np.vstack([m, [0, 0, 1]]) @ np.vstack([first, [0, 0, 1]]))[:2])  # frame a mapped by m
    truth = xy @ linear.T + m[:, 2]
    patches = AffinePatches(15)
    patches.add(a.astype(np.float32), xy)
    guess = truth + np.random.default_rng(0).uniform(-0.5, 0.5, truth.shape)
    warps, ncc = patches.align(b.astype(np.float32), guess, 12)
    error = np.linalg.norm(warps[:, :, 2] - truth, axis=1)
    assert xy.shape[0] > 100 and np.median(ncc) > 0.98
    assert np.median(error) < 0.03 and np.percentile(error, 90) < 0.08
    np.testing.assert_allclose(np.median(warps[:, :, :2], axis=0), linear, atol=0.01)


def test_tracks_through_a_zoom_do_not_drift_where_frame_to_frame_lk_does():
    """Forward motion: 2.5 % larger every frame, 0.3 px to the side, 11 frames; the flow 2 % short."""
    tex = texture()
    maps = [zoom(tex, 1.025 ** k, 0.3 * k) for k in range(12)]
    frames = [view(tex, m) for m in maps]
    errors = {}
    for side in (15, 0):
        tracks = Tracks((H, W), TrackConfig(template=side))
        tracks.spawn(frames[0])
        ids, start = tracks.ids.copy(), tracks.xy.copy()
        for k in range(1, len(frames)):
            tracks.advance(map_flow(frame_to_frame(maps[k - 1], maps[k])) * 0.98, frames[k - 1], frames[k])
        whole = frame_to_frame(maps[0], maps[-1])
        truth = start @ whole[:2, :2].T + whole[:2, 2]
        alive = np.isin(ids, tracks.ids)
        assert alive.sum() > 100
        errors[side] = np.linalg.norm(tracks.xy - truth[alive], axis=1)
    assert np.median(errors[15]) < 0.03 and np.percentile(errors[15], 90) < 0.08
    assert np.median(errors[0]) > 0.2  # the drift the templates remove: LK's steps add up


def test_a_template_that_no_longer_matches_starts_again_and_its_track_lives_on():
    """The scene's appearance changes slowly (one texture fades into another): each frame still matches
    the one before, not the first."""
    a, b = view(texture(0), zoom(texture(0), 1, 0)), view(texture(3), zoom(texture(3), 1, 0))
    frames = [cv2.addWeighted(a, 1 - t, b, t, 0) for t in np.linspace(0, 1, 21)]
    tracks = Tracks((H, W))
    tracks.spawn(frames[0])
    first = tracks.ids.copy()
    for k in range(1, len(frames)):
        tracks.advance(np.zeros((1, 2, H, W), np.float32), frames[k - 1], frames[k])
    alive = np.isin(tracks.ids, first)
    assert alive.sum() > 0.3 * first.size
    last = frames[-1].astype(np.float32)
    now = tracks.patches.align(last, tracks.xy, 12)[1][alive]
    original = AffinePatches(TrackConfig().template)
    original.add(frames[0].astype(np.float32), tracks.xy[alive])
    assert np.median(now) > 0.9  # restarted on recent frames
    assert np.median(original.align(last, tracks.xy[alive], 12)[1]) < 0.5  # the first frame's would not match


def test_the_template_keeps_its_pixel_size_at_any_frame_size():
    """At 480x640 a template covers a quarter of the scene it covers at 240x320: an affine warp fits it better."""
    assert Tracks((480, 640)).patches.offsets.shape[1] == Tracks((H, W)).patches.offsets.shape[1] == 15 * 15
    assert Tracks((H, W), TrackConfig(template=0)).patches is None
