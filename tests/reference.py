"""Independent reference computations used by the tests (plain numpy, no pinodual).

Everything here is written from the textbook definitions, not from pinodual's
code, so that the tests compare two separate implementations.
"""

from __future__ import annotations

import itertools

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


def skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def relative_jacobian_eq2(H_w1, H_w2, H_w3, H_w4, J_A_world, J_B_world, a_idx, b_idx, nv):
    """Eq. (2) as printed: J_R = [-psi_23 Omega_21 J_A, Omega_24 J_B].

    J_A_world, J_B_world: 6 x n LOCAL_WORLD_ALIGNED Jacobians of {2} (arm A's
    columns) and {3} (arm B's columns); J_A and J_B are these expressed in {1}
    and {4} axes, as the paper defines them.
    """
    R_w1, R_w2, R_w4 = H_w1[:3, :3], H_w2[:3, :3], H_w4[:3, :3]
    R_1w, R_4w = R_w1.T, R_w4.T
    J_A = np.vstack([R_1w @ J_A_world[:3], R_1w @ J_A_world[3:]])
    J_B = np.vstack([R_4w @ J_B_world[:3], R_4w @ J_B_world[3:]])
    R_21 = R_w2.T @ R_w1
    R_24 = R_w2.T @ R_w4
    t_23 = R_w2.T @ (H_w3[:3, 3] - H_w2[:3, 3])
    psi = np.block([[np.eye(3), -skew(t_23)], [np.zeros((3, 3)), np.eye(3)]])
    Omega_21 = np.block([[R_21, np.zeros((3, 3))], [np.zeros((3, 3)), R_21]])
    Omega_24 = np.block([[R_24, np.zeros((3, 3))], [np.zeros((3, 3)), R_24]])
    J = np.zeros((6, nv))
    J[:, a_idx] = -psi @ Omega_21 @ J_A
    J[:, b_idx] = Omega_24 @ J_B
    return J


def eq10(R: np.ndarray, Rd: np.ndarray) -> np.ndarray:
    """Eq. (10): one half of the sum of the column cross products, literally."""
    return 0.5 * sum(np.cross(R[:, i], Rd[:, i]) for i in range(3))


class NIPIDReference:
    """Eqs. (5)-(8) of the paper in plain numpy, one neuron per component.

    history "zero": e(t-1) = e(t-2) = 0 at the start; "first": both = e(0).
    inputs "paper": y1 = e; "time-scaled": y1 = e dt. u_max clamps |u|.
    """

    def __init__(self, weights, gain, eta, history="zero", u_max=None, inputs="paper"):
        self.w = np.array(weights, dtype=float)
        dim = self.w.shape[0]
        self.K = np.broadcast_to(np.asarray(gain, dtype=float), (dim,)).copy()
        self.eta = np.asarray(eta, dtype=float)
        self.history, self.u_max, self.inputs = history, u_max, inputs
        self.e1 = np.zeros(dim)
        self.e2 = np.zeros(dim)
        self.u = np.zeros(dim)
        self.started = False

    def step(self, e, dt=1.0):
        e = np.asarray(e, dtype=float)
        if not self.started:
            self.started = True
            if self.history == "first":
                self.e1, self.e2 = e.copy(), e.copy()
        y = np.stack([e * (dt if self.inputs == "time-scaled" else 1.0),
                      e - self.e1, e - 2 * self.e1 + self.e2], axis=1)
        omega = self.w / np.abs(self.w).sum(axis=1, keepdims=True)
        u = self.u + self.K * (omega * y).sum(axis=1)
        if self.u_max is not None:
            u = np.clip(u, -self.u_max, self.u_max)
        self.w = self.w + self.eta[None, :] * (e * u)[:, None] * y
        self.e2, self.e1, self.u = self.e1, e.copy(), u
        return u


def priority_velocity(Js, rs, projection="paper"):
    """Strict-priority qdot from textbook pseudo-inverses (numpy.linalg.pinv).

    paper: qdot = sum_k N_{k-1} J_k^+ r_k; siciliano: qdot_k = qdot_{k-1} +
    (J_k N_{k-1})^+ (r_k - J_k qdot_{k-1}); N_k projects onto the null space of
    [J_1; ...; J_k].
    """
    n = Js[0].shape[1]
    qdot = np.zeros(n)
    N = np.eye(n)
    stacked = np.zeros((0, n))
    for J, r in zip(Js, rs, strict=True):
        if projection == "paper":
            qdot = qdot + N @ np.linalg.pinv(J, rcond=1e-10) @ r
        else:
            qdot = qdot + np.linalg.pinv(J @ N, rcond=1e-10) @ (r - J @ qdot)
        stacked = np.vstack([stacked, J])
        N = np.eye(n) - np.linalg.pinv(stacked, rcond=1e-10) @ stacked
    return qdot


def mdh_frames(rows, q, T_base=None, flange=None) -> list[np.ndarray]:
    """World poses of modified-DH (Craig) frames 0..n, plus the flange frame if given.

    Craig's link transform: T_i = Rx(alpha_{i-1}) Tx(a_{i-1}) Rz(theta_i) Tz(d_i);
    rows are (a_{i-1}, alpha_{i-1}, d_i, theta_offset_i) as manufacturers print
    them; flange is (a, alpha, d, theta), one more constant row.
    """
    T = np.eye(4) if T_base is None else T_base.copy()
    out = [T]
    for (a, alpha, d, off), th in zip(rows, q, strict=True):
        T = T @ rot_x(alpha) @ trans(a, 0, 0) @ rot_z(th + off) @ trans(0, 0, d)
        out.append(T)
    if flange is not None:
        a, alpha, d, th = flange
        out.append(T @ rot_x(alpha) @ trans(a, 0, 0) @ rot_z(th) @ trans(0, 0, d))
    return out


def mdh_geometric_jacobian(rows, q, T_base=None, flange=None) -> np.ndarray:
    """6 x n geometric Jacobian of the last frame, [z_i x (p_e - p_i); z_i], world axes.

    In modified DH joint i turns about z of frame i (not i-1).
    """
    F = mdh_frames(rows, q, T_base, flange)
    pe = F[-1][:3, 3]
    J = np.zeros((6, len(rows)))
    for i in range(len(rows)):
        z = F[i + 1][:3, 2]
        p = F[i + 1][:3, 3]
        J[:3, i] = np.cross(z, pe - p)
        J[3:, i] = z
    return J


PANDA_MDH_ROWS = [
    (0.0, 0.0, 0.333, 0.0),
    (0.0, -np.pi / 2, 0.0, 0.0),
    (0.0, np.pi / 2, 0.316, 0.0),
    (0.0825, np.pi / 2, 0.0, 0.0),
    (-0.0825, -np.pi / 2, 0.384, 0.0),
    (0.0, np.pi / 2, 0.0, 0.0),
    (0.088, np.pi / 2, 0.0, 0.0),
]
"""Franka's modified-DH table ("Robot and interface specifications"), typed in again:
(a_{i-1} [m], alpha_{i-1} [rad], d_i [m], theta offset [rad]) per joint."""

PANDA_FLANGE = (0.0, 0.0, 0.107, 0.0)
"""Franka's flange row: a, alpha, d, theta."""


def constrained_lsq_brute_force(M, b, C, lo, hi, tol=1e-9):
    """min |M z - b|^2 over lo <= C z <= hi by enumerating every active set (exact)."""
    n = M.shape[1]
    best = None
    for act in itertools.product((0, 1, 2), repeat=C.shape[0]):
        idx = [i for i in range(C.shape[0]) if act[i]]
        if len(idx) > n:
            continue
        if idx:
            E = C[idx]
            e = np.array([lo[i] if act[i] == 1 else hi[i] for i in idx])
            z0, _, rank, _ = np.linalg.lstsq(E, e, rcond=None)
            if np.linalg.norm(E @ z0 - e) > 1e-9:
                continue
            N = np.linalg.svd(E)[2][rank:].T
        else:
            z0, N = np.zeros(n), np.eye(n)
        w = np.linalg.lstsq(M @ N, b - M @ z0, rcond=None)[0] if N.shape[1] else np.zeros(0)
        z = z0 + N @ w
        if np.all(C @ z >= lo - tol) and np.all(C @ z <= hi + tol):
            cost = float(np.sum((M @ z - b) ** 2))
            best = cost if best is None else min(best, cost)
    return best
