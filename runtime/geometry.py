"""Rigid-body geometry in numpy: rotation vectors, quaternions, SE(3) chains and frame conventions.

Vectorised over a leading axis. Quaternions are (x, y, z, w), the TUM and scipy order, with w >= 0.
Written by hand because the runtime may depend on numpy and OpenCV only (cv2.Rodrigues converts one
vector per call, far too slow for trajectories), and scipy is not a runtime dependency.
"""

from __future__ import annotations

import numpy as np

# Change of basis from the camera convention (x right, y down, z forward) to the TartanAir NED camera
# frame (x forward, y right, z down) used by MVOFormer's motions: p_ned = NED_FROM_CAM @ p_cam.
NED_FROM_CAM = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])


def _skew(v: np.ndarray) -> np.ndarray:
    """(N, 3) -> (N, 3, 3) cross-product matrices."""
    z = np.zeros(v.shape[0])
    return np.stack([z, -v[:, 2], v[:, 1], v[:, 2], z, -v[:, 0], -v[:, 1], v[:, 0], z], axis=1).reshape(-1, 3, 3)


def rotvec_to_matrix(rotvec: np.ndarray) -> np.ndarray:
    """(N, 3) rotation vectors -> (N, 3, 3) rotation matrices (Rodrigues)."""
    rotvec = np.asarray(rotvec, dtype=np.float64).reshape(-1, 3)
    theta = np.linalg.norm(rotvec, axis=1)
    small = theta < 1e-8
    safe = np.where(small, 1.0, theta)
    # Taylor series near zero keeps sin(t)/t and (1-cos t)/t^2 accurate.
    a = np.where(small, 1.0 - theta**2 / 6.0, np.sin(safe) / safe)
    b = np.where(small, 0.5 - theta**2 / 24.0, (1.0 - np.cos(safe)) / safe**2)
    k = _skew(rotvec)
    return np.eye(3)[None] + a[:, None, None] * k + b[:, None, None] * (k @ k)


def matrix_to_quat(matrix: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotation matrices -> (N, 4) unit quaternions (x, y, z, w), w >= 0.

    Shepperd's method: of the four candidate formulas, use the one with the largest pivot.
    """
    m = np.asarray(matrix, dtype=np.float64).reshape(-1, 3, 3)
    tr = np.trace(m, axis1=1, axis2=2)
    diag = np.stack([m[:, 0, 0], m[:, 1, 1], m[:, 2, 2], tr], axis=1)
    pivot = np.argmax(diag, axis=1)
    q = np.empty((m.shape[0], 4))
    for i in range(3):  # x, y or z is the largest component
        sel = pivot == i
        j, k = (i + 1) % 3, (i + 2) % 3
        mm = m[sel]
        qi = np.sqrt(np.maximum(1.0 + 2.0 * mm[:, i, i] - tr[sel], 0.0)) / 2.0
        q[sel, i] = qi
        q[sel, j] = (mm[:, j, i] + mm[:, i, j]) / (4.0 * qi)
        q[sel, k] = (mm[:, k, i] + mm[:, i, k]) / (4.0 * qi)
        q[sel, 3] = (mm[:, k, j] - mm[:, j, k]) / (4.0 * qi)
    sel = pivot == 3
    mm = m[sel]
    w = np.sqrt(np.maximum(1.0 + tr[sel], 0.0)) / 2.0
    q[sel, 3] = w
    q[sel, 0] = (mm[:, 2, 1] - mm[:, 1, 2]) / (4.0 * w)
    q[sel, 1] = (mm[:, 0, 2] - mm[:, 2, 0]) / (4.0 * w)
    q[sel, 2] = (mm[:, 1, 0] - mm[:, 0, 1]) / (4.0 * w)
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return np.where(q[:, 3:4] < 0, -q, q)


def quat_to_matrix(quat: np.ndarray) -> np.ndarray:
    """(N, 4) quaternions (x, y, z, w), normalised here -> (N, 3, 3) rotation matrices."""
    q = np.asarray(quat, dtype=np.float64).reshape(-1, 4)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    x, y, z, w = q.T
    return np.stack([
        1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w),
        2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w),
        2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y),
    ], axis=1).reshape(-1, 3, 3)


def matrix_to_rotvec(matrix: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotation matrices -> (N, 3) rotation vectors with angle in [0, pi]."""
    q = matrix_to_quat(matrix)  # w >= 0, so the angle is at most pi
    s = np.linalg.norm(q[:, :3], axis=1)
    angle = 2.0 * np.arctan2(s, q[:, 3])
    small = s < 1e-12
    # angle / sin(angle / 2) -> 2 as the angle -> 0
    factor = np.where(small, 2.0, angle / np.where(small, 1.0, s))
    return q[:, :3] * factor[:, None]


def se3(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    """(N, 3, 3), (N, 3) -> (N, 4, 4) homogeneous transforms."""
    n = rotation.shape[0]
    out = np.tile(np.eye(4), (n, 1, 1))
    out[:, :3, :3] = rotation
    out[:, :3, 3] = translation
    return out


def rigid_inverse(poses: np.ndarray) -> np.ndarray:
    """(N, 4, 4) -> (N, 4, 4) [R^T | -R^T t]."""
    rt = np.transpose(poses[:, :3, :3], (0, 2, 1))
    out = np.tile(np.eye(4), (poses.shape[0], 1, 1))
    out[:, :3, :3] = rt
    out[:, :3, 3] = -(rt @ poses[:, :3, 3:4])[:, :, 0]
    return out


def motions_to_matrices(motions: np.ndarray) -> np.ndarray:
    """(N, 6) motions [tx, ty, tz, rx, ry, rz] (rotation vector) -> (N, 4, 4)."""
    motions = np.asarray(motions, dtype=np.float64).reshape(-1, 6)
    return se3(rotvec_to_matrix(motions[:, 3:]), motions[:, :3])


def matrices_to_motions(matrices: np.ndarray) -> np.ndarray:
    """(N, 4, 4) -> (N, 6) motions [t, rotvec]."""
    return np.concatenate([matrices[:, :3, 3], matrix_to_rotvec(matrices[:, :3, :3])], axis=1)


def compose_motions(motions: np.ndarray, start: np.ndarray | None = None) -> np.ndarray:
    """Chain relative motions into poses by right-multiplication, as the official
    ``motion_ses2pose_quats`` does: P_0 = start (identity by default), P_{i+1} = P_i @ M_i.

    (N, 6) -> (N + 1, 4, 4).
    """
    mats = motions_to_matrices(motions)
    poses = np.empty((mats.shape[0] + 1, 4, 4))
    poses[0] = np.eye(4) if start is None else start
    for i, m in enumerate(mats):
        poses[i + 1] = poses[i] @ m
    return poses


def relative_motions(poses: np.ndarray) -> np.ndarray:
    """(N, 4, 4) poses -> (N - 1, 4, 4) motions inv(P_i) @ P_{i+1}."""
    return np.linalg.inv(poses[:-1]) @ poses[1:]


def poses_to_tum(poses: np.ndarray) -> np.ndarray:
    """(N, 4, 4) -> (N, 7) [tx, ty, tz, qx, qy, qz, qw]."""
    return np.concatenate([poses[:, :3, 3], matrix_to_quat(poses[:, :3, :3])], axis=1)


def tum_to_poses(rows: np.ndarray) -> np.ndarray:
    """(N, 7) [tx, ty, tz, qx, qy, qz, qw] -> (N, 4, 4)."""
    rows = np.asarray(rows, dtype=np.float64).reshape(-1, 7)
    return se3(quat_to_matrix(rows[:, 3:]), rows[:, :3])


def change_basis(poses: np.ndarray, basis: np.ndarray) -> np.ndarray:
    """Express poses in another frame convention: B @ P @ B^-1 for a rotation B. (N, 4, 4) -> (N, 4, 4)."""
    b = np.eye(4)
    b[:3, :3] = basis
    return b[None] @ poses @ b.T[None]


def ned_to_camera(poses: np.ndarray) -> np.ndarray:
    """Poses in the NED camera frame -> camera convention (x right, y down, z forward)."""
    return change_basis(poses, NED_FROM_CAM.T)


def camera_to_ned(poses: np.ndarray) -> np.ndarray:
    """Poses in the camera convention -> NED camera frame (the official ``kitti2tartan``)."""
    return change_basis(poses, NED_FROM_CAM)
