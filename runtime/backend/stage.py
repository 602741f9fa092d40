"""The geometric back end: a trajectory stage that refines every frame's motion with bundle adjustment.

Per frame: the tracks move into it (`tracks`), its pose is solved against the landmarks they carry (PnP),
and when the tracks show enough parallax since the last keyframe it becomes one: outlier tracks are
dropped by an essential-matrix fit, new landmarks triangulated, and the window of recent keyframes is
adjusted (`window`); a keyframe leaving the window leaves each landmark it saw a prior at its estimate
(`_keep_departing`). Without landmarks (at the start, or when the view has moved on: pure rotation, a
cut) the pose follows the tracks' own motion (the essential matrix's where they show parallax, else their
rotation and the network's direction) at the network's length, and a new map starts from the
essential matrix once there is parallax again; its baseline gets the network's length at the
trajectory's scale, so the scale carries over.

Latency: frames between two keyframes are final once the later one is among the window's fixed keyframes
(``window - held`` keyframes later: 5 by default); their poses are then solved again on the landmarks as the
window left them. A frame is final at the latest ``max_latency`` frames after it arrived (standstill and
pure rotation make no keyframes). ``flush`` hands out the rest as it stands.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np

from mvoformer.runtime import geometry as G
from mvoformer.runtime.backend import geometry as V
from mvoformer.runtime.backend.keyframes import Keyframe, Pending, pending_poses
from mvoformer.runtime.backend.tracks import REFERENCE_WIDTH, TrackConfig, Tracks, sample_map
from mvoformer.runtime.backend.window import WindowConfig, adjust, held_keyframes
from mvoformer.runtime.dis_flow import grey_u8
from mvoformer.runtime.motion.two_view import rotation_only
from mvoformer.runtime.stage import Final, FrameRecord, TrackingView


@dataclass(frozen=True)
class BackendConfig:
    """Pixel values are for 320 px wide frames and scale with the width."""

    window: int = 6  # keyframes adjusted together (the oldest held fixed: `WindowConfig.held`)
    max_latency: int = 40  # frames: the most a pose waits before it is final
    kf_parallax: float = 16.0  # px: parallax (75th percentile of the tracks) that makes a keyframe
    init_parallax: float = 10.0  # px: parallax a new map needs between its first two keyframes
    min_parallax: float = 2.0  # px: below this no keyframe (standstill, pure rotation)
    min_survival: float = 0.5  # fraction of the last keyframe's tracks alive below which one is made
    max_gap: int = 8  # frames: with some parallax, a keyframe at least this often (and the longest step a speed factor spans)
    min_angle_deg: float = 0.5  # ray angle a landmark needs to be triangulated
    max_reproj: float = 2.0  # px: triangulated landmarks must reproject this well
    outlier_px: float = 3.0  # px: a track that reprojects worse after adjustment ends
    epipolar_px: float = 1.0  # px: essential-matrix inlier threshold
    min_map_inliers: int = 40  # tracks a new map needs
    min_pnp: int = 15  # landmarks in view to solve a pose
    respawn: float = 0.7  # new tracks when fewer than this fraction of the grid has one
    shared_landmarks: bool = True  # frames between keyframes solved on the landmarks both saw (`Pending.solve_on`)
    scale_rate: float = 0.05  # weight of each keyframe step in the long-horizon scale (trajectory / network)
    # px: frame-to-frame parallax (median, after a rotation-only fit) from which a frame's predicted motion is
    # the essential matrix's (`_frame_motion`); 0: always the rotation-only fit
    frame_essential_px: float = 1.0
    # a landmark's estimate kept as a prior (`_keep_departing`) when the oldest keyframe that saw it leaves the
    # window, its sigma along the ray this many times the depth's uncertainty from the rays' angle; 0: none
    # (replays, 10 clips x 10 starts: x1 / x3 / x10 -0.042 / -0.050 / -0.044 mean log ATE, a broad optimum)
    landmark_prior: float = 3.0
    # the tracks' image: the network's crop at up to this many times its input size, never finer than the
    # source's own pixels (`stage.view_size`; the pipeline's flow, read at the finer pixels, is LK's first
    # guess); 1: the network's input itself. At 2 (record backend_sensitivity_view_2026-12-25.json, 13 clips
    # x 10 starts): mean log ATE -0.035, TartanAir 0.475 -> 0.288 m, KITTI 05 1.310 -> 0.871, KITTI 01
    # 0.126 -> 0.209 (blow-ups), TUM +7 %; the stage 16.1 -> 19.6 ms per frame on TartanAir (AMD EPYC, 2
    # cores, AVX-512 with VNNI, no AMX): opt-in
    view: float = 1.0
    tracks: TrackConfig = field(default_factory=TrackConfig)
    adjustment: WindowConfig = field(default_factory=WindowConfig)


# deg: an essential matrix's rotation this far from the rotation-only fit is recoverPose's twisted-pair
# ambiguity (a 180 deg flip, seen on TUM fr1/rpy's near-pure rotation) or a failed fit, never the fit's bias
# (at most 6.8 deg in replays of TartanAir, KITTI 01 and TUM)
TWISTED_PAIR_DEG = 30.0


def _camera_motion(motion: np.ndarray) -> np.ndarray:
    """(6,) NED motion of frame t in t-1 -> (4, 4) in the camera convention."""
    return G.ned_to_camera(G.motions_to_matrices(motion[None]))[0]


def _ned_motion(rel: np.ndarray) -> np.ndarray:
    """(4, 4) motion of frame t in t-1, camera convention -> (6,) NED [t, rotvec], as the pose chain takes it."""
    return G.matrices_to_motions(G.camera_to_ned(rel[None]))[0]


def _uncertainty_weights(uncertainty: np.ndarray | None, xy: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """(M,) observation weights from the pose network's uncertainty map U (1, 1, h, w): its own mask weight
    1 / (2 U^2), capped at 3 as the network caps it; 1 without a map."""
    if uncertainty is None:
        return np.ones(xy.shape[0])
    values = sample_map(uncertainty, xy, size)
    return np.clip(1.0 / (2.0 * np.maximum(values, 1e-3) ** 2), 0.05, 3.0)


class BundleAdjustment:
    """The `TrajectoryStage` of ``--backend ba``."""

    def __init__(self, config: BackendConfig = BackendConfig()):
        self.config = config
        self.reset()

    @property
    def view_scale(self) -> float:
        """How much finer than the network's input the odometry should hand this stage its frames
        (`FrameRecord.view`); 1: no view."""
        return self.config.view

    def reset(self) -> None:
        self.tracks: Tracks | None = None
        self.keyframes: list[Keyframe] = []
        self.points: dict[int, np.ndarray] = {}  # landmark per track id, world coordinates (3,)
        self.point_priors: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # id -> (position (3,), cov (3, 3))
        self.pending: deque[Pending] = deque()
        self.pose = np.eye(4)  # the newest frame's estimate
        self.emitted = np.eye(4)  # the last final pose handed out
        self.scale = 1.0  # trajectory units per network translation unit
        self.mapping = False  # landmarks to track against (False at the start and when the map is lost)
        self.network = np.eye(4)  # the network's motion since the last keyframe
        self.frames_since_keyframe = 0
        self.grey_prev: np.ndarray | None = None
        self.stats = {"keyframes": 0, "adjustments": 0, "pnp": 0, "no_map": 0, "maps": 0, "forced": 0,
                      "latency_max": 0, "latency_sum": 0, "final": 0}

    # ------------------------------------------------------------------ the stage protocol
    def push(self, record: FrameRecord) -> Final:
        grey = self._grey(record)
        if record.pair is None:  # a sequence's first frame: the origin, final at once
            self._start(record, grey)
            return [(record, None)]
        pair = record.pair
        net = _camera_motion(pair.motion)
        self.network = self.network @ net
        self.frames_since_keyframe += 1
        self.tracks.advance(pair.flow, self.grey_prev, grey, pair.flow_back, pair.uncertainty)
        self.grey_prev = grey
        self.pose = self._track(net)
        before = self.keyframes[-1]
        self.pending.append(Pending(record, before, np.linalg.inv(before.pose) @ self.pose,
                                    self.tracks.ids.copy(), self.tracks.xy.copy()))
        keyframes = self.stats["keyframes"]
        if self.mapping:
            common = self._common(self.keyframes[-1])
            if self._wants_keyframe(*common):
                self._add_keyframe(grey, pair.uncertainty, *common)
        else:
            self._try_new_map(grey, pair.uncertainty)
        # a new keyframe has just spawned on this image: a second search of it could add no track
        if self.stats["keyframes"] == keyframes and len(self.tracks) < self.config.respawn * self.tracks.capacity:
            self.tracks.spawn(grey)
        final = self._final()
        self._forget_landmarks()
        return final

    def flush(self) -> Final:
        final = [self._hand_out(p) for p in self.pending]  # at the end: no latency to count
        self.pending.clear()
        return final

    def peek(self) -> Final:
        """The held frames' motions as the window stands now, not released: each frame's pose from its
        keyframes (`Pending.pose`; the newest one's is its PnP pose of this frame), without the final
        hand-out's second PnP solve, and in one batch (about 1 ms for 40 held frames on a 2-core AMD EPYC, AVX2, no VNNI/AMX)."""
        if not self.pending:
            return []
        poses = pending_poses(self.pending)  # (N, 4, 4)
        before = np.concatenate([self.emitted[None], poses[:-1]])
        motions = G.matrices_to_motions(G.camera_to_ned(G.rigid_inverse(before) @ poses))  # (N, 6)
        return [(p.record, m) for p, m in zip(self.pending, motions)]

    def describe(self) -> str:
        c = self.config
        later = c.window - held_keyframes(c.adjustment, c.window)
        return (f"ba: sliding-window bundle adjustment over flow tracks (GTSAM), {c.window} keyframes; a pose is "
                f"final {later} keyframes after its own, at most {c.max_latency} frames later"
                + (f"; tracks on the source's pixels, up to {c.view:g}x the network's input" if c.view > 1 else ""))

    def summary(self) -> str | None:
        s = self.stats
        latency = f", poses final {s['latency_sum'] / s['final']:.1f} frames later on average (at most " \
                  f"{s['latency_max']})" if s["final"] else ""
        return (f"{s['keyframes']} keyframes, {s['adjustments']} adjustments, {s['maps']} map start"
                f"{'s' if s['maps'] != 1 else ''}, {s['no_map']} frames without a map, {s['forced']} poses "
                f"final by the latency limit{latency}")

    # ------------------------------------------------------------------ tracking
    def _view(self, record: FrameRecord) -> TrackingView | None:
        """The record's finer view where this stage asks for one (a replay at ``view`` 1 of records made for
        a finer one ignores theirs), else None: the tracks run on the network's input."""
        return record.view if self.config.view > 1.0 else None

    def _grey(self, record: FrameRecord) -> np.ndarray:
        view = self._view(record)
        return grey_u8(record.image) if view is None else view.grey

    def _start(self, record: FrameRecord, grey: np.ndarray) -> None:
        self.reset()
        view = self._view(record)  # the tracks' pixels are OpenCV's: the view's, or the resized frames'
        self.k = ((record.pixel_intrinsics or record.intrinsics) if view is None else view.intrinsics).matrix()
        self.px = grey.shape[1] / REFERENCE_WIDTH
        self.tracks = Tracks(grey.shape, self.config.tracks)
        self.tracks.spawn(grey)
        self.grey_prev = grey
        self._new_keyframe(record.index, None)

    def _track(self, net: np.ndarray) -> np.ndarray:
        """The new frame's pose: PnP on the landmarks in view, from the previous pose moved by the tracks'
        own motion (`_frame_motion`; the network's rotation can be far off in curves) with the network's
        translation length at the trajectory's scale; that prediction itself where there is no map."""
        t = self.tracks
        step = net.copy()
        step[:3, 3] *= self.scale
        if len(t) >= 20:
            step[:3, :3], direction = self._frame_motion(t.prev_xy, t.xy)
            if direction is not None:
                step[:3, 3] = direction * float(np.linalg.norm(step[:3, 3]))
        predicted = self.pose @ step
        if self.mapping:
            pose = self._solve(t.ids, t.xy, predicted, kill=True)
            if pose is not None:
                self.stats["pnp"] += 1
                return pose
            self.mapping = False  # the view has left the map: a new one starts from the next parallax
        self.stats["no_map"] += 1
        return predicted

    def _frame_motion(self, xa: np.ndarray, xb: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """The tracks' own motion of this frame in the previous one (tracks a -> b): its (3, 3) rotation and
        unit translation direction, or None where the tracks cannot say. A rotation-only fit takes the flow
        a translation adds for turning (TartanAir, 2-4 px of it per frame: 2.1 deg/frame off, replays), so
        where that parallax is there the essential matrix gives both (its rotation 0.3 deg/frame off there,
        and a direction better than the network's, 51 deg off in the frames without a map); without it E is
        ill-conditioned and the rotation-only fit is the right model (pure rotation, far scenes)."""
        c = self.config
        rot, _ = rotation_only(xa, xb, self.k)  # b = R a
        if c.frame_essential_px <= 0 or xa.shape[0] < c.min_map_inliers:
            return rot.T, None
        if np.median(V.parallax_px(xa, xb, self.k, rot)) < c.frame_essential_px * self.px:
            return rot.T, None
        found = V.relative_pose(xa, xb, self.k, c.epipolar_px * self.px)
        if found is None or found[1].sum() < c.min_map_inliers:
            return rot.T, None
        motion = found[0]  # (4, 4) b in a, unit baseline
        if np.degrees(np.linalg.norm(G.matrix_to_rotvec((rot @ motion[:3, :3])[None])[0])) > TWISTED_PAIR_DEG:
            return rot.T, None
        return motion[:3, :3], motion[:3, 3]

    def _solve(self, ids: np.ndarray, xy: np.ndarray, predicted: np.ndarray, kill: bool = False) -> np.ndarray | None:
        have = np.fromiter((int(i) in self.points for i in ids), bool, ids.size)
        if have.sum() < self.config.min_pnp:
            return None
        points = np.stack([self.points[int(i)] for i in ids[have]])
        pose, outliers = V.solve_pnp(points, xy[have], self.k, predicted, self.config.outlier_px * self.px,
                                     self.config.min_pnp)
        if kill:
            self._kill(ids[have][outliers])
        return pose

    # ------------------------------------------------------------------ keyframes
    def _common(self, kf: Keyframe) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The tracks seen in ``kf`` and now: ids, their pixels there and now (ids ascend in both)."""
        t = self.tracks
        there, now = np.isin(kf.ids, t.ids), np.isin(t.ids, kf.ids)
        return kf.ids[there], kf.xy[there], t.xy[now]

    def _parallax(self, xa: np.ndarray, xb: np.ndarray) -> float:
        """75th percentile of the tracks' parallax (the median is all far points in a driving scene)."""
        return float(np.percentile(V.parallax_px(xa, xb, self.k), 75)) if xa.shape[0] >= 8 else 0.0

    def _wants_keyframe(self, ids: np.ndarray, xa: np.ndarray, xb: np.ndarray) -> bool:
        """``ids, xa, xb``: `_common` of the newest keyframe."""
        c = self.config
        kf = self.keyframes[-1]
        parallax = self._parallax(xa, xb)
        if parallax >= c.kf_parallax * self.px:
            return True
        worn = ids.size < c.min_survival * kf.ids.size or self.frames_since_keyframe >= c.max_gap
        return parallax >= c.min_parallax * self.px and worn

    def _try_new_map(self, grey: np.ndarray, uncertainty: np.ndarray | None) -> None:
        """Without a map: once the tracks since the last keyframe show parallax, the essential matrix gives
        the new keyframe's pose, its baseline the network's length at the trajectory's scale. When those
        tracks die first (pure rotation, a cut), this frame becomes the keyframe to start from."""
        c = self.config
        anchor = self.keyframes[-1]
        ids, xa, xb = self._common(anchor)
        if ids.size < c.min_map_inliers or ids.size < 0.3 * anchor.ids.size:
            self._insert_keyframe(grey, uncertainty, adjust_window=False)
            return
        parallax = self._parallax(xa, xb)
        if parallax < c.init_parallax * self.px and not (
                parallax >= 2 * c.min_parallax * self.px and self.frames_since_keyframe >= c.max_gap):
            return
        found = V.relative_pose(xa, xb, self.k, c.epipolar_px * self.px)
        if found is None or found[1].sum() < c.min_map_inliers:
            return
        rel, inliers = found
        self._kill(ids[~inliers])
        rel[:3, 3] *= self.scale * max(float(np.linalg.norm(self.network[:3, 3])), 1e-6)
        self.pose = anchor.pose @ rel
        self.stats["maps"] += 1
        self._insert_keyframe(grey, uncertainty)
        self.mapping = len(self.points) >= c.min_pnp

    def _add_keyframe(self, grey: np.ndarray, uncertainty: np.ndarray | None, ids: np.ndarray, xa: np.ndarray,
                      xb: np.ndarray) -> None:
        """``ids, xa, xb``: `_common` of the newest keyframe, as `_wants_keyframe` read them."""
        if ids.size >= 15:  # epipolar outliers (moving objects, tracks that jumped an occlusion) end here
            found = V.relative_pose(xa, xb, self.k, self.config.epipolar_px * self.px)
            if found is not None:
                self._kill(ids[~found[1]])
        self._insert_keyframe(grey, uncertainty)

    def _new_keyframe(self, frame: int, uncertainty: np.ndarray | None) -> Keyframe:
        t = self.tracks
        kf = Keyframe(frame, self.pose.copy(), t.ids.copy(), t.xy.copy(),
                      _uncertainty_weights(uncertainty, t.xy, (t.height, t.width)), self.network.copy(),
                      self.frames_since_keyframe)
        self.keyframes.append(kf)
        self.network = np.eye(4)
        self.frames_since_keyframe = 0
        self.stats["keyframes"] += 1
        return kf

    def _insert_keyframe(self, grey: np.ndarray, uncertainty: np.ndarray | None, adjust_window: bool = True) -> None:
        """The newest frame becomes a keyframe: bracket the frames since the previous one, slide the
        window, triangulate, adjust, and give the new keyframe fresh tracks."""
        c = self.config
        before = self.keyframes[-1]
        kf = self._new_keyframe(self.pending[-1].frame, uncertainty)
        for p in self.pending:
            if p.before is before and p.after is None and p.frame != kf.frame:
                p.bracket(kf)
        self.pending[-1].become(kf)
        if len(self.keyframes) > c.window:
            self._keep_departing(self.keyframes.pop(0))
        self._triangulate()
        if adjust_window:
            # a keyframe step longer than max_gap went through a stretch without parallax (standstill, pure
            # rotation), where the speed says nothing of the next step's: no speed factor across it (a test's
            # 15-frame standstill then moves at most 2.5 % of a step per frame, 3.3 % without the speed
            # factors, 6.7 % with no limit; replays: against no limit -0.001 mean log ATE, at 5 frames +0.068)
            adjust(self.keyframes, self.points, self.k, self.px, self.scale, c.adjustment, self.point_priors,
                   speed_frames=c.max_gap)
            self.stats["adjustments"] += 1
            self._drop_outliers()
            self._update_scale()
        self.pose = kf.pose.copy()
        self.tracks.spawn(grey)
        t = self.tracks
        kf.ids, kf.xy, kf.weight = t.ids.copy(), t.xy.copy(), _uncertainty_weights(uncertainty, t.xy, (t.height, t.width))

    def _triangulate(self) -> None:
        """Landmarks for the newest keyframe's tracks that have none, from the oldest window keyframe that
        saw them, where the rays meet at a usable angle, in front of both cameras, and reproject well."""
        c = self.config
        new = self.keyframes[-1]
        for old in self.keyframes[:-1]:
            shared = np.isin(old.ids, new.ids)
            fresh = shared & np.fromiter((int(i) not in self.points for i in old.ids), bool, old.ids.size)
            if not fresh.any():
                continue
            ids, xa = old.ids[fresh], old.xy[fresh]
            xb = new.xy[np.isin(new.ids, ids)]
            pts, angle = V.triangulate(old.pose, new.pose, xa, xb, self.k)
            ok = (angle >= c.min_angle_deg) & (V.depths(old.pose, pts) > 0) & (V.depths(new.pose, pts) > 0)
            ok &= V.reprojection_px(old.pose, pts, xa, self.k) <= c.max_reproj * self.px
            ok &= V.reprojection_px(new.pose, pts, xb, self.k) <= c.max_reproj * self.px
            self.points.update((int(i), p) for i, p in zip(ids[ok], pts[ok]))

    def _keep_departing(self, old: Keyframe) -> None:
        """What the window forgets when ``old`` leaves it, kept as a prior on each landmark ``old`` saw (once:
        the first keyframe to leave carries the most of it). The estimate, across the ray from ``old`` as
        sure as one observation, along it as the depth's uncertainty from the widest angle the rays of a
        window keyframe make with it, times ``landmark_prior``. Without it the rest of the window is solved
        again as if those observations had never been, and the scale walks by about 1 % per departure."""
        factor = self.config.landmark_prior
        ids = np.array([i for i in old.ids.tolist() if i in self.points and i not in self.point_priors], np.int64)
        if factor <= 0 or ids.size == 0:
            return
        points = np.stack([self.points[int(i)] for i in ids])  # (N, 3) world
        rays = points - old.pose[:3, 3]
        depth = np.linalg.norm(rays, axis=1)  # (N,)
        rays /= np.maximum(depth, 1e-12)[:, None]
        sine = np.zeros(ids.size)  # of the widest angle to a window keyframe that sees the landmark
        for kf in self.keyframes:
            seen = np.isin(ids, kf.ids)
            other = points[seen] - kf.pose[:3, 3]
            other /= np.maximum(np.linalg.norm(other, axis=1), 1e-12)[:, None]
            sine[seen] = np.maximum(sine[seen], np.linalg.norm(np.cross(rays[seen], other), axis=1))
        across = depth * self.config.adjustment.sigma_px * self.px / float(self.k[0, 0])  # (N,) one observation
        along = factor * across / np.maximum(sine, 1e-3)
        outer = rays[:, :, None] * rays[:, None, :]  # (N, 3, 3)
        covs = across[:, None, None] ** 2 * (np.eye(3) - outer) + along[:, None, None] ** 2 * outer
        for i, p, cov, s in zip(ids.tolist(), points, covs, sine):
            if s > 0:  # still seen by the window
                self.point_priors[i] = (p.copy(), cov)

    def _drop_outliers(self) -> None:
        limit = self.config.outlier_px * self.px
        bad = []
        for kf in self.keyframes:
            have = np.fromiter((int(i) in self.points for i in kf.ids), bool, kf.ids.size)
            if have.any():
                pts = np.stack([self.points[int(i)] for i in kf.ids[have]])
                wrong = (V.reprojection_px(kf.pose, pts, kf.xy[have], self.k) > limit) | (V.depths(kf.pose, pts) <= 0)
                bad.append(kf.ids[have][wrong])
        if bad:
            self._kill(np.unique(np.concatenate(bad)))

    def _kill(self, ids: np.ndarray) -> None:
        """End tracks that proved wrong: the track, its landmark and its keyframe observations."""
        if ids.size == 0:
            return
        self.tracks.kill(ids)
        for i in ids:
            self.points.pop(int(i), None)
            self.point_priors.pop(int(i), None)
        for kf in self.keyframes:
            kf.drop(ids)

    def _forget_landmarks(self) -> None:
        """Landmarks no live track and no window keyframe sees (memory stays bounded by the window)."""
        seen = set(self.tracks.ids.tolist())
        for kf in self.keyframes:
            seen.update(kf.ids.tolist())
        for i in [i for i in self.points if i not in seen]:
            del self.points[i]
            self.point_priors.pop(i, None)

    def _update_scale(self) -> None:
        """Trajectory units per network unit over a long horizon (a geometric moving average): the network's
        lengths pull each keyframe step towards it, so the scale cannot wander where geometry is weak."""
        a, b = self.keyframes[-2], self.keyframes[-1]
        length = float(np.linalg.norm(b.network[:3, 3]))
        if length > 1e-9:
            ratio = float(np.linalg.norm(b.pose[:3, 3] - a.pose[:3, 3])) / length
            if ratio > 0:
                rate = self.config.scale_rate
                self.scale = float(np.exp((1 - rate) * np.log(self.scale) + rate * np.log(ratio)))

    # ------------------------------------------------------------------ output
    def _final(self) -> Final:
        """The frames no adjustment will move again (both their keyframes held), and any older than
        ``max_latency``."""
        kfs = self.keyframes
        fixed = kfs[held_keyframes(self.config.adjustment, len(kfs)) - 1].frame
        final = []
        newest = self.pending[-1].frame if self.pending else -1
        while self.pending:
            p = self.pending[0]
            settled = p.before.frame < kfs[0].frame or (p.after is not None and p.after.frame <= fixed)
            if not settled and newest - p.frame < self.config.max_latency:
                break
            self.stats["forced"] += not settled
            self._count_latency(newest - p.frame)
            final.append(self._hand_out(self.pending.popleft()))
        return final

    def _count_latency(self, frames: int) -> None:
        s = self.stats
        s["latency_max"], s["latency_sum"], s["final"] = max(s["latency_max"], frames), s["latency_sum"] + frames, s["final"] + 1

    def _hand_out(self, p: Pending) -> tuple[FrameRecord, np.ndarray]:
        """The frame's final motion from the last handed-out pose: a keyframe's pose is the window's, any
        other frame's is solved again on the landmarks as they are now (`Pending.solve_on`: those both its
        keyframes saw, where there are enough)."""
        pose = p.pose()
        if p.before.frame != p.frame:
            ids, xy = p.solve_on(self.points, self.config.min_pnp) if self.config.shared_landmarks else (p.ids, p.xy)
            solved = self._solve(ids, xy, pose)
            pose = pose if solved is None else solved
        rel = np.linalg.inv(self.emitted) @ pose
        self.emitted = pose
        return p.record, _ned_motion(rel)
