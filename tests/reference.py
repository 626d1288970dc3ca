"""Independent reference computations used by the tests (plain numpy, no pinodual).

Everything here is written from the textbook definitions, not from pinodual's
code, so that the tests compare two separate implementations.
"""

from __future__ import annotations

import numpy as np


def rot_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def trans(x: float, y: float, z: float) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


def rpy(r: float, p: float, y: float) -> np.ndarray:
    """Rz(y) Ry(p) Rx(r) built from elementary rotations."""
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def base(offset, angles) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = rpy(*angles)
    T[:3, 3] = offset
    return T


def dh_frames(rows, q, T_base=None) -> list[np.ndarray]:
    """World poses of DH frames 0..n; rows are (a, alpha, d, theta_offset)."""
    T = np.eye(4) if T_base is None else T_base.copy()
    out = [T]
    for (a, alpha, d, off), th in zip(rows, q, strict=True):
        T = T @ rot_z(th + off) @ trans(0, 0, d) @ trans(a, 0, 0) @ rot_x(alpha)
        out.append(T)
    return out


def dh_geometric_jacobian(rows, q, T_base=None) -> np.ndarray:
    """6 x n geometric Jacobian [z_{i-1} x (p_n - p_{i-1}); z_{i-1}] in world axes."""
    F = dh_frames(rows, q, T_base)
    pn = F[-1][:3, 3]
    J = np.zeros((6, len(rows)))
    for i in range(len(rows)):
        z = F[i][:3, 2]
        p = F[i][:3, 3]
        J[:3, i] = np.cross(z, pn - p)
        J[3:, i] = z
    return J


def so3_log(R: np.ndarray) -> np.ndarray:
    """Rotation vector of R (axis * angle), angle in [0, pi)."""
    c = np.clip((np.trace(R) - 1) / 2, -1.0, 1.0)
    th = np.arccos(c)
    w = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if th < 1e-12:
        return w / 2
    return th / (2 * np.sin(th)) * w


def axis_angle(k: np.ndarray, th: float) -> np.ndarray:
    """Rodrigues' formula for a unit axis k."""
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(th) * K + (1 - np.cos(th)) * K @ K


BAXTER_ROWS = [
    (0.069, -np.pi / 2, 0.270, 0.0),
    (0.0, np.pi / 2, 0.0, 0.0),
    (0.069, -np.pi / 2, 0.364, 0.0),
    (0.0, np.pi / 2, 0.0, 0.0),
    (0.01, -np.pi / 2, 0.374, 0.0),
    (0.0, np.pi / 2, 0.0, 0.0),
    (0.0, 0.0, 0.28, 0.0),
]
"""The paper's Table 1, typed in again from the paper."""
