"""Evaluation figures as evo draws them, with matplotlib (the ``plot`` extra): one page of four panels.

With ground truth (a `Comparison`): the aligned trajectory top-down, coloured by its ATE with a colour bar,
the reference dashed beside it; the ATE over time with its rmse, median and mean as lines and mean +- std
as a band; x/y/z and roll/pitch/yaw of both against time. Without ground truth: the trajectory, x/y/z and
roll/pitch/yaw, in the trajectory's own units (``units``: "m" only where the scale is metric). The file
type follows the suffix (.png, .pdf, .svg). matplotlib is imported here only, with its non-interactive
backend, so the runtime runs without it (`runtime.evaluation.plot` draws with OpenCV then).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mvoformer.runtime.evaluation.plot import choose_plane
from mvoformer.runtime.trajectory import Trajectory

SUFFIXES = (".png", ".pdf", ".svg")
AXES = ("x", "y", "z")


def matplotlib_available() -> bool:
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        return False
    return True


def euler_deg(rotations: np.ndarray) -> np.ndarray:
    """(N, 3, 3) camera-to-world rotations -> (N, 3) roll, pitch, yaw in degrees (ZYX, as evo plots
    them), unwrapped so a turn past 180 deg does not jump."""
    r = np.asarray(rotations, dtype=np.float64)
    yaw = np.arctan2(r[:, 1, 0], r[:, 0, 0])
    pitch = np.arcsin(np.clip(-r[:, 2, 0], -1.0, 1.0))
    roll = np.arctan2(r[:, 2, 1], r[:, 2, 2])
    return np.degrees(np.unwrap(np.stack([roll, pitch, yaw], axis=1), axis=0))


def view_plane(traj: Trajectory) -> tuple[int, int]:
    """The two world axes of a top-down view: across the world axis the cameras' "down" (their y axis, in
    the camera convention) points along where they agree on one (cars, hand-held, robots), else the two
    axes the trajectory extends most along (a camera looking down from a drone)."""
    down = np.mean(traj.poses[:, :3, 1], axis=0) if traj.convention == "camera" else np.zeros(3)
    if np.max(np.abs(down)) > 0.7:
        vertical = int(np.argmax(np.abs(down)))
        return tuple(k for k in range(3) if k != vertical)  # type: ignore[return-value]
    return choose_plane(traj.positions)


def _times(traj: Trajectory) -> tuple[np.ndarray, str]:
    if traj.timestamps is None:
        return np.arange(len(traj), dtype=np.float64), "frame"
    return traj.timestamps - traj.timestamps[0], "t (s)"


def figure(path: str | Path, est: Trajectory, gt: Trajectory | None = None, ate: np.ndarray | None = None,
           stats: dict | None = None, title: str = "", units: str = "arbitrary units") -> Path:
    """Write the four-panel page. est, gt: matched and aligned trajectories of M poses (gt None: the
    estimate alone); ate (M,) the position error per pose; stats: its rmse/median/mean/std."""
    import matplotlib

    matplotlib.use("Agg", force=False)  # no display needed; a caller's own backend is left alone
    import matplotlib.pyplot as plt

    path = Path(path)
    fig, ((top, err), (xyz, rpy)) = plt.subplots(2, 2, figsize=(13, 9.5))
    positions = est.positions
    a, b = view_plane(est if gt is None else gt)
    t, t_label = _times(est)
    if gt is not None:
        top.plot(gt.positions[:, a], gt.positions[:, b], "--", color="0.35", lw=1.2, label="reference")
    if ate is not None:
        points = top.scatter(positions[:, a], positions[:, b], c=ate, cmap="jet", s=10, zorder=3)
        fig.colorbar(points, ax=top, label=f"ATE ({units})")
        top.plot(positions[:, a], positions[:, b], color="0.6", lw=0.6, zorder=2)
    else:
        top.plot(positions[:, a], positions[:, b], color="tab:blue", lw=1.5, label="estimate")
    top.plot(*positions[0, [a, b]], "k^", ms=8, label="start")
    top.set(xlabel=f"{AXES[a]} ({units})", ylabel=f"{AXES[b]} ({units})",
            title="trajectory" + (", coloured by ATE" if ate is not None else ""))
    top.set_aspect("equal", adjustable="datalim")  # one scale on both axes, the panel keeps its size
    top.legend(loc="best", fontsize=8, framealpha=0.8)
    if ate is not None:
        err.plot(t, ate, color="tab:gray", lw=1, label="ATE")
        s = stats or {}
        for key, colour in (("rmse", "tab:blue"), ("median", "tab:orange"), ("mean", "tab:red")):
            if key in s:
                err.axhline(s[key], color=colour, lw=1.3, label=f"{key} {s[key]:.4g}")
        if "mean" in s and "std" in s:
            err.axhspan(s["mean"] - s["std"], s["mean"] + s["std"], color="tab:olive", alpha=0.2,
                        label=f"std {s['std']:.4g}")
        err.set(xlabel=t_label, ylabel=f"ATE ({units})", title="absolute trajectory error over time")
        err.legend(loc="upper left", fontsize=8)
    else:
        err.axis("off")
        err.text(0.5, 0.5, "no ground truth: no error to plot", ha="center", va="center", color="0.4")
    for k, colour in enumerate(("tab:red", "tab:green", "tab:blue")):
        xyz.plot(t, positions[:, k], color=colour, lw=1.3, label=f"{AXES[k]}")
        if gt is not None:
            xyz.plot(t, gt.positions[:, k], "--", color=colour, lw=1, alpha=0.7, label=f"{AXES[k]} reference")
    xyz.set(xlabel=t_label, ylabel=f"position ({units})", title="x, y, z")
    xyz.legend(loc="best", fontsize=8, ncol=2)
    angles = euler_deg(est.poses[:, :3, :3])
    ref_angles = None if gt is None else euler_deg(gt.poses[:, :3, :3])
    if ref_angles is not None:  # both on the same 360-degree branch, so they overlay where they agree
        angles += 360.0 * np.round((ref_angles[0] - angles[0]) / 360.0)
    for k, (name, colour) in enumerate(zip(("roll", "pitch", "yaw"), ("tab:red", "tab:green", "tab:blue"))):
        rpy.plot(t, angles[:, k], color=colour, lw=1.3, label=name)
        if ref_angles is not None:
            rpy.plot(t, ref_angles[:, k], "--", color=colour, lw=1, alpha=0.7, label=f"{name} reference")
    rpy.set(xlabel=t_label, ylabel="angle (deg)", title="roll, pitch, yaw (ZYX)")
    rpy.legend(loc="best", fontsize=8, ncol=2)
    for ax in (top, err, xyz, rpy):
        ax.grid(True, alpha=0.3)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def comparison_figure(path: str | Path, comparison, title: str = "", metric: bool = True) -> Path:
    """The page for a `runtime.evaluation.Comparison` (the aligned estimate against the reference)."""
    stats = comparison.summary()["ate"]
    return figure(path, comparison.est_aligned, comparison.gt, comparison.ate, stats, title,
                  "m" if metric else "arbitrary units")

