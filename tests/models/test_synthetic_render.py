"""Synthetic scenes: textures, ray casting, exact flow and occlusion, against analytic references and OpenCV."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from mvoformer.models.synthetic import render as R
from mvoformer.models.synthetic.camera import MotionKind, PinholeCamera, rotate
from mvoformer.models.synthetic.flow import exact_flow, flow_from_depth
from mvoformer.models.synthetic.scene import custom_scene
from mvoformer.models.synthetic.sequence import SequenceSpec, plan_sequence, render_sequence
from mvoformer.models.synthetic.textures import TextureAtlas, TextureKind, make_texture
from mvoformer.runtime.camera import Intrinsics
from mvoformer.runtime.geometry import ned_to_camera

# Seeds whose first frames show independently moving objects (checked by test_moving_objects_*).
SMALL = {MotionKind.DRIVING: 3, MotionKind.HANDHELD: 1, MotionKind.AERIAL: 7}


@pytest.fixture(scope="module")
def small() -> dict:
    """Three 3-frame sequences at 120 x 160, one per kind."""
    return {k: render_sequence(SequenceSpec(k, 3, 120, 160, seed)) for k, seed in SMALL.items()}


@pytest.fixture(scope="module")
def full() -> dict:
    """Two-frame driving and hand-held sequences at 240 x 320 for the photometric and DIS checks."""
    return {k: render_sequence(SequenceSpec(k, 2, 240, 320, 0)) for k in (MotionKind.DRIVING, MotionKind.HANDHELD)}


@pytest.mark.parametrize("kind", list(TextureKind))
def test_textures_tile_seamlessly(kind):
    tex = make_texture(np.random.default_rng(0), kind, 128).astype(np.float64)
    # Across the wrap the tile changes no more than it does between some pair of neighbouring columns
    # (rows) inside it: the seam is not special. A tile that does not wrap has its largest jump there.
    cols = np.abs(np.diff(tex, axis=1)).mean(axis=(0, 2))
    rows = np.abs(np.diff(tex, axis=0)).mean(axis=(1, 2))
    assert np.abs(tex[:, 0] - tex[:, -1]).mean() <= 1.1 * cols.max()
    assert np.abs(tex[0] - tex[-1]).mean() <= 1.1 * rows.max()
    assert tex.std() > 5.0  # never flat


def test_atlas_samples_texels_and_wraps():
    rng = np.random.default_rng(1)
    tiles = [rng.integers(0, 256, size=(64, 64, 3), dtype=np.uint8) for _ in range(3)]
    atlas = TextureAtlas(tiles)
    i, j = rng.integers(0, 64, size=(2, 50))
    tex = rng.integers(0, 3, size=50)
    u, v = j + 0.5, i + 0.5  # texel centres
    ref = np.stack([tiles[t][a, b] for t, a, b in zip(tex, i, j)]).astype(np.float32)
    np.testing.assert_allclose(atlas.sample(tex, u, v, np.zeros(50)), ref, atol=0.51)
    np.testing.assert_allclose(atlas.sample(tex, u + 64 * 3, v - 64, np.zeros(50)), ref, atol=0.51)
    # Level 1 at the centre of a 2x2 block is that block's mean; level 0.5 is halfway.
    i2, j2 = i // 2 * 2, j // 2 * 2
    block = np.stack([tiles[t][a:a + 2, b:b + 2].reshape(4, 3).mean(0) for t, a, b in zip(tex, i2, j2)])
    got = atlas.sample(tex, j2 + 1.0, i2 + 1.0, np.ones(50))
    np.testing.assert_allclose(got, block, atol=1.01)


def test_cast_matches_brute_force(small):
    """Box culling never drops a hit: compare with testing every box against every ray."""
    for seq in small.values():
        plan = seq.plan
        intr, pose, scene = plan.camera, plan.poses[1], plan.scene
        dirs = rotate(intr.ray_grid().reshape(-1, 3), pose[:3, :3])
        hits = R.cast(scene, 1, pose[:3, 3], dirs, np.empty((0, 2)), intr, pose, grid=True, sky=False)
        with np.errstate(divide="ignore"):
            best = np.where(dirs[:, 1] > 0, -pose[1, 3] / dirs[:, 1], np.inf)  # ground plane y = 0
        rot, pos = scene.box_poses(1)
        for k in range(scene.n_boxes):
            hit, t, _ = R._slab(rot[k].T @ (pose[:3, 3] - pos[k]), (dirs @ rot[k]).T, scene.half[k])
            best = np.where(hit & (t < best), t, best)
        np.testing.assert_allclose(hits.t, best, rtol=1e-12)


def test_points_lie_on_the_surfaces_they_hit(small):
    for seq in small.values():
        plan = seq.plan
        surf = R.trace(plan.scene, plan.camera, plan.poses[0], 0)
        # Back-project with the documented pixel convention: ((u + 0.5 - cx) / fx, ..., 1) * depth.
        cam = plan.camera.ray_grid() * surf.depth[..., None]
        world = cam @ plan.poses[0][:3, :3].T + plan.poses[0][:3, 3]
        np.testing.assert_allclose(world, surf.point, rtol=1e-9, atol=1e-9)
        obj = surf.obj
        assert np.abs(surf.point[obj == R.GROUND_ID][:, 1]).max() < 1e-9  # ground plane y = 0
        box = obj >= 0
        ratio = np.abs(surf.local[box]) / plan.scene.half[obj[box]]
        np.testing.assert_allclose(ratio.max(1), 1.0, atol=1e-9)  # on the box's boundary
        sky = obj == R.NO_HIT
        np.testing.assert_allclose(np.abs(surf.local[sky]).max(1), plan.scene.sky_half, rtol=1e-9)
        # Normals: the box axis whose coordinate sits at +-half, with that sign; all face the camera.
        n = R.normals(plan.scene, 0, obj.ravel(), surf.face.ravel()).reshape(surf.point.shape)
        rot, _ = plan.scene.box_poses(0)
        axis = ratio.argmax(1)
        sign = np.sign(surf.local[box][np.arange(axis.size), axis])
        np.testing.assert_allclose(n[box], rot[obj[box], :, axis] * sign[:, None], atol=1e-12)
        solid = obj != R.NO_HIT
        assert np.all(np.einsum("nj,nj->n", n[solid], plan.poses[0][:3, 3] - surf.point[solid]) > 0)


def test_same_seed_same_sequence():
    spec = SequenceSpec(MotionKind.HANDHELD, 2, 48, 64, seed=11)
    a, b = render_sequence(spec), render_sequence(spec)
    for name in ("images", "depths", "flows", "valid", "dynamic"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    np.testing.assert_array_equal(a.plan.poses, b.plan.poses)
    c = render_sequence(SequenceSpec(MotionKind.HANDHELD, 2, 48, 64, seed=12))
    assert np.abs(a.images.astype(int) - c.images).mean() > 10
    assert not np.allclose(a.plan.poses, c.plan.poses)


def _relative(seq, t: int) -> np.ndarray:
    """Camera t -> camera t + 1, from the published NED poses converted back (tests the convention too)."""
    cam = ned_to_camera(seq.plan.poses_ned)
    return np.linalg.inv(cam[t + 1]) @ cam[t]


def test_static_flow_is_depth_through_relative_pose(small):
    for kind, seq in small.items():
        for t in range(2):
            static = ~seq.dynamic[t]
            ref = flow_from_depth(seq.depths[t].astype(np.float64), seq.plan.camera, _relative(seq, t))
            err = np.linalg.norm(ref - seq.flows[t], axis=2)[static]
            assert err.max() < 1e-3, f"{kind}: static flow differs from depth + pose by {err.max():.2e} px"


def test_moving_objects_have_their_own_flow(small):
    for kind, seq in small.items():
        dyn = seq.dynamic[0] & seq.valid[0]
        assert dyn.sum() > 30, f"{kind}: seed {SMALL[kind]} shows no moving object"
        ref = flow_from_depth(seq.depths[0].astype(np.float64), seq.plan.camera, _relative(seq, 0))
        diff = np.linalg.norm(ref - seq.flows[0], axis=2)[dyn]
        # Static pixels agree to 1e-3 px (test above); moving ones differ by far more.
        assert np.median(diff) > 0.1, f"{kind}: moving objects move like the static scene"


def test_valid_pixels_land_at_their_depth_in_the_next_frame(small):
    for kind, seq in small.items():
        plan = seq.plan
        h, w = seq.depths.shape[1:]
        rel = _relative(seq, 0)
        cam = plan.camera.ray_grid() * seq.depths[0][..., None].astype(np.float64)
        z_next = (cam.reshape(-1, 3) @ rel[:3, :3].T + rel[:3, 3])[:, 2].reshape(h, w)
        u, v = np.meshgrid(np.arange(w), np.arange(h))
        tu = np.rint(u + seq.flows[0][..., 0]).astype(int)
        tv = np.rint(v + seq.flows[0][..., 1]).astype(int)
        vis = seq.valid[0] & ~seq.dynamic[0]
        # Away from depth edges of frame t + 1, where the nearest pixel may show another surface.
        log_depth = np.log(seq.depths[1])
        edge = cv2.dilate((np.abs(cv2.Laplacian(log_depth, cv2.CV_32F)) > 0.05).astype(np.uint8),
                          np.ones((3, 3), np.uint8)).astype(bool)
        vis[vis] = ~edge[tv[vis], tu[vis]]
        rel_err = np.abs(seq.depths[1][tv[vis], tu[vis]] - z_next[vis]) / z_next[vis]
        assert vis.sum() > 0.3 * h * w and np.mean(rel_err < 0.05) > 0.99, kind


def _segment_hits_box(start: np.ndarray, end: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Whether segments start -> end (N, 3) pass through an axis-aligned box, by dense sampling of the
    part of each segment within the box's z range (start z = 0 < box z < end z)."""
    s = np.linspace(lo[2], hi[2], 401)[None, :, None] / end[:, None, 2:]  # (N, S, 1)
    p = start[:, None] + s * (end - start)[:, None]  # (N, S, 3)
    return ((p >= lo) & (p <= hi)).all(-1).any(-1)


def test_occlusion_matches_analytic_scene():
    """A box 4 m ahead of a wall at 12 m; the camera steps 0.5 m right, so the box covers a band of wall."""
    poses = np.tile(np.eye(4), (2, 1, 1))
    poses[:, 1, 3] = -1.5
    poses[1, 0, 3] = 0.5
    box = (np.array([0.0, -1.5, 4.0]), np.eye(3), np.array([0.5, 0.5, 0.5]))
    wall = (np.array([0.0, -5.0, 12.0]), np.eye(3), np.array([10.0, 5.0, 0.2]))
    scene = custom_scene(poses, static=(box, wall))
    intr = PinholeCamera(Intrinsics(200.0, 200.0, 80.0, 60.0), 160, 120)
    _, surf = R.render(scene, intr, poses[0], 0)
    flow, valid = exact_flow(scene, intr, surf, poses[1], 0)
    on_wall = surf.obj == 1
    h, w = surf.depth.shape
    u, v = np.meshgrid(np.arange(w), np.arange(h))
    tu, tv = u + flow[..., 0], v + flow[..., 1]
    inside = (tu >= -0.5) & (tu <= w - 0.5) & (tv >= -0.5) & (tv <= h - 0.5)
    pts = surf.point[on_wall & inside]
    hidden = _segment_hits_box(np.broadcast_to(poses[1, :3, 3], pts.shape), pts, box[0] - box[2], box[0] + box[2])
    assert hidden.sum() > 500  # a band some 20 px wide, 57 px tall
    mismatch = hidden != ~valid[on_wall & inside]
    assert mismatch.sum() <= 2, f"{mismatch.sum()} wall pixels classified differently from the analytic test"
    assert not valid[~inside].any()


def test_warping_next_image_by_flow_reproduces_image(full):
    for kind, seq in full.items():
        h, w = seq.depths.shape[1:]
        u, v = np.meshgrid(np.arange(w, dtype=np.float32), np.arange(h, dtype=np.float32))

        def error(flow):
            warped = cv2.remap(seq.images[1], u + flow[..., 0], v + flow[..., 1], cv2.INTER_LINEAR)
            return np.abs(warped.astype(np.float64) - seq.images[0]).mean(2)

        # Away from object boundaries, where a pixel mixes two surfaces.
        boundary = cv2.dilate((cv2.Laplacian(seq.depths[0], cv2.CV_32F) ** 2 > 1e-4 * seq.depths[0] ** 2)
                              .astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
        keep = seq.valid[0] & ~boundary
        exact = error(seq.flows[0])[keep].mean()
        shifted = error(seq.flows[0] + np.float32(1.0))[keep].mean()
        assert exact < 5.0, f"{kind}: photometric error {exact:.2f} grey levels"
        assert exact < 0.5 * shifted, f"{kind}: exact {exact:.2f} vs 1-px-off {shifted:.2f}"


def test_dis_flow_tracks_exact_flow(full):
    """OpenCV DIS (medium preset) on rendered pairs: end-point error against the exact flow."""
    for kind, seq in full.items():
        g0, g1 = (cv2.cvtColor(im, cv2.COLOR_RGB2GRAY) for im in seq.images)
        dis = cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM).calc(g0, g1, None)
        epe = np.linalg.norm(dis - seq.flows[0], axis=2)[seq.valid[0]]
        print(f"DIS EPE {kind}: mean {epe.mean():.3f} px, median {np.median(epe):.3f} px, "
              f">3 px {np.mean(epe > 3):.3f}")
        assert np.median(epe) < 0.4 and epe.mean() < 1.0 and np.mean(epe > 3) < 0.05, kind


def test_supersampling_changes_pixels_not_geometry():
    plan = plan_sequence(SequenceSpec(MotionKind.DRIVING, 2, 60, 80, seed=2))
    image, surf = R.render(plan.scene, plan.camera, plan.poses[0], 0)
    fine, surf2 = R.render(plan.scene, plan.camera, plan.poses[0], 0, supersample=2)
    np.testing.assert_array_equal(surf.depth, surf2.depth)
    diff = np.abs(image.astype(int) - fine).mean()
    assert 0.0 < diff < 10.0  # the same picture, smoother edges
