"""Flow tracks: they follow a known image motion to a fraction of a pixel, stay one per grid cell, end
where they leave the image or where the frames disagree with the flow."""

import cv2
import numpy as np

from mvoformer.runtime.backend.tracks import TrackConfig, Tracks, flow_hw2, sample, sample_flow

from tests.support.corridor import noise_texture

H, W = 240, 320


def texture(seed: int = 0) -> np.ndarray:
    """Multi-octave noise larger than a frame (corners in every grid cell), uint8."""
    return noise_texture(np.random.default_rng(seed), 2 * W).astype(np.uint8)


def shifted(tex: np.ndarray, dx: float, dy: float) -> np.ndarray:
    """The frame whose content is ``tex``'s moved by (+dx, +dy) pixels (sub-pixel, by warping)."""
    m = np.float32([[1, 0, W / 2 - dx], [0, 1, H / 2 - dy]])  # frame(x) = tex(x + offset - d)
    return cv2.warpAffine(tex, m, (W, H), flags=cv2.INTER_CUBIC | cv2.WARP_INVERSE_MAP)


def constant_flow(dx: float, dy: float) -> np.ndarray:
    return np.broadcast_to(np.float32([dx, dy])[None, :, None, None], (1, 2, H, W)).copy()  # (1, 2, H, W)


def test_sample_and_layout_helpers():
    field = np.arange(H * W * 2, dtype=np.float32).reshape(H, W, 2)
    np.testing.assert_allclose(sample(field, np.array([[3.0, 4.0], [3.5, 4.0]])),
                               [field[4, 3], 0.5 * (field[4, 3] + field[4, 4])])
    np.testing.assert_array_equal(flow_hw2(np.transpose(field, (2, 0, 1))[None]), field)


def test_spawn_fills_the_grid_once_and_respects_live_tracks():
    tracks = Tracks((H, W))
    tracks.spawn(shifted(texture(), 0, 0))
    assert 0.9 * tracks.capacity <= len(tracks) <= tracks.capacity
    cells = set(zip((tracks.xy[:, 0] // tracks.cell).astype(int), (tracks.xy[:, 1] // tracks.cell).astype(int)))
    assert len(cells) == len(tracks)  # one per cell
    before = len(tracks)
    tracks.spawn(shifted(texture(), 0, 0))
    assert len(tracks) == before  # every cell already has one
    assert np.all(np.diff(tracks.ids) > 0)


def test_tracks_follow_a_sub_pixel_motion_even_from_a_biased_flow():
    tex = texture()
    tracks = Tracks((H, W))
    frames = [shifted(tex, 1.3 * k, -0.7 * k) for k in range(6)]
    tracks.spawn(frames[0])
    start = dict(zip(tracks.ids.tolist(), tracks.xy.copy()))
    for k in range(1, 6):  # the flow says 2 % less than the truth, as DIS does on large motions
        tracks.advance(constant_flow(1.3 * 0.98, -0.7 * 0.98), frames[k - 1], frames[k])
    moved = tracks.xy - np.array([start[i] for i in tracks.ids.tolist()])
    assert len(tracks) > 0.8 * tracks.capacity * 0.9
    np.testing.assert_allclose(np.median(moved, axis=0), [6.5, -3.5], atol=0.02)  # LK removes the bias
    assert np.percentile(np.linalg.norm(moved - [6.5, -3.5], axis=1), 90) < 0.1


def test_tracks_leaving_the_image_and_inconsistent_frames_end():
    tex = texture()
    tracks = Tracks((H, W))
    a, b = shifted(tex, 0, 0), shifted(tex, 20, 0)
    tracks.spawn(a)
    tracks.advance(constant_flow(20, 0), a, b)
    assert len(tracks) and np.all(tracks.xy[:, 0] <= W - 1 - TrackConfig().border)
    survivors = len(tracks)
    noise = np.random.default_rng(1).integers(0, 255, (H, W), dtype=np.uint8)
    tracks.advance(constant_flow(0, 0), b, noise)  # an unrelated frame: LK cannot agree both ways
    assert len(tracks) < 0.1 * survivors


def test_high_uncertainty_ends_tracks():
    tex = texture()
    tracks = Tracks((H, W))
    a = shifted(tex, 0, 0)
    tracks.spawn(a)
    u = np.full((1, 1, 15, 20), 0.5, np.float32)
    u[..., :, 10:] = 5.0  # the right half of the image is uncertain
    tracks.advance(constant_flow(0, 0), a, a, uncertainty=u)
    assert len(tracks) and np.all(tracks.xy[:, 0] < W / 2 + tracks.cell)


def test_a_coarser_flow_is_read_at_its_own_pixel_centres_and_scaled():
    """A flow on the network's 240x320 frame read for tracks on a 480x640 view of the same crop: bilinear
    reading keeps a linear field linear, so at every view pixel it is exactly the field at that pixel's
    centre on the coarse grid (cv2.resize's alignment), its vectors doubled."""
    y, x = np.mgrid[0:H, 0:W].astype(np.float64)
    a = np.array([0.01, -0.02, 1.5])  # u = a0 x + a1 y + a2 on the coarse grid
    b = np.array([0.03, 0.005, -0.7])
    flow = np.stack([a[0] * x + a[1] * y + a[2], b[0] * x + b[1] * y + b[2]])[None].astype(np.float32)
    xy = np.random.default_rng(0).uniform([4, 4], [2 * W - 5, 2 * H - 5], (50, 2))  # view pixels, inside
    coarse = (xy + 0.5) / 2 - 0.5
    want = 2 * np.stack([coarse @ a[:2] + a[2], coarse @ b[:2] + b[2]], axis=1)
    np.testing.assert_allclose(sample_flow(flow, xy, (2 * H, 2 * W)), want, atol=2e-3)
    assert np.array_equal(sample_flow(flow, xy[:5], (H, W)), sample(flow_hw2(flow), xy[:5]))  # same size: as is


def test_tracks_on_a_finer_view_follow_its_motion_from_the_coarse_flow():
    """Tracks on a 480x640 view moved by (9, -5) px, from the 240x320 flow of the same motion (half of it):
    they land where a flow of the view's own size takes them (read unscaled, the guess would be 5 px off,
    beyond LK's reach, and the tracks would end)."""
    tex = noise_texture(np.random.default_rng(1), 4 * W).astype(np.uint8)

    def view(dx, dy):
        m = np.float32([[1, 0, W - dx], [0, 1, H - dy]])
        return cv2.warpAffine(tex, m, (2 * W, 2 * H), flags=cv2.INTER_CUBIC | cv2.WARP_INVERSE_MAP)

    a, b = view(0, 0), view(9.0, -5.0)
    moved = {}
    own_size = np.broadcast_to(np.float32([9.0, -5.0])[None, :, None, None], (1, 2, 2 * H, 2 * W))
    for name, flow in (("coarse", constant_flow(4.5, -2.5)), ("own size", own_size)):
        tracks = Tracks((2 * H, 2 * W))
        tracks.spawn(a)
        start = tracks.xy.copy()
        tracks.advance(flow, a, b)
        assert len(tracks) > 0.9 * start.shape[0], name
        moved[name] = dict(zip(tracks.ids.tolist(), tracks.xy - start[tracks.ids]))
    both = sorted(set(moved["coarse"]) & set(moved["own size"]))
    assert len(both) > 0.9 * len(moved["own size"])
    diff = np.array([moved["coarse"][i] - moved["own size"][i] for i in both])
    assert np.abs(diff).max() < 1e-3, np.abs(diff).max()
    np.testing.assert_allclose(np.median([moved["coarse"][i] for i in both], axis=0), [9.0, -5.0], atol=0.15)
