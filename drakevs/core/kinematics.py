"""Forward kinematics and the camera Jacobian of a serial arm of revolute joints, compiled (no pydrake).

The arm is data (``SerialChain``): n revolute joints, joint i turning about ``axes[i]`` (unit, in its own frame)
by q_i, and n + 1 constant transforms between them: ``links[0]`` from the base (the robot world R) to joint 0's
frame, ``links[i]`` from joint i-1's moving frame to joint i's frame, ``links[n]`` from the last moving frame to
the camera frame C. So X_RC(q) = links[0] · Rot(axes[0], q_0) · links[1] · … · Rot(axes[n-1], q_{n-1}) · links[n].
``drakevs.robots.iiwa.model.ArmModel.chain()`` reads it off a Drake plant.

The Jacobian maps q̇ to the camera twist V_C = [v; ω] in C (this project's order, docs/conventions.md), the one
``drakevs.robots.twist_to_joints.TwistToJoints`` uses: column i is [R_CR (z_i × (p_C − p_i)); R_CR z_i] with z_i,
p_i joint i's axis and origin in R.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drakevs.core.jit import compiled_array, njit
from drakevs.core.se3 import compose_into


@dataclass(frozen=True, eq=False)
class SerialChain:
    """links (n + 1, 4, 4) constant transforms, axes (n, 3) unit joint axes (see the module docstring)."""

    links: np.ndarray
    axes: np.ndarray

    @property
    def num_joints(self) -> int:
        return self.axes.shape[0]


@njit
def _rotation_into(axis, angle, out):
    """Rodrigues: the 3x3 rotation by `angle` about the unit `axis`, into out[:3, :3]."""
    x, y, z = axis[0], axis[1], axis[2]
    c, s = np.cos(angle), np.sin(angle)
    t = 1.0 - c
    out[0, 0] = c + x * x * t
    out[0, 1] = x * y * t - z * s
    out[0, 2] = x * z * t + y * s
    out[1, 0] = y * x * t + z * s
    out[1, 1] = c + y * y * t
    out[1, 2] = y * z * t - x * s
    out[2, 0] = z * x * t - y * s
    out[2, 1] = z * y * t + x * s
    out[2, 2] = c + z * z * t


@njit
def camera_kinematics_one(links, axes, q, X_out, J_out, work):
    """One arm at q: X_RC into X_out (4x4) and the 6 x n camera Jacobian ([v; ω] in C) into J_out.

    work: (n + 3, 4, 4) scratch (work[:n] keeps each joint's moving frame in R).
    """
    n = axes.shape[0]
    X = work[n]
    R = work[n + 1]
    tmp = work[n + 2]
    for r in range(4):
        for c in range(4):
            X[r, c] = links[0, r, c]
    for c in range(4):
        R[3, c] = 0.0
    R[3, 3] = 1.0
    for i in range(n):
        R[0, 3] = 0.0
        R[1, 3] = 0.0
        R[2, 3] = 0.0
        _rotation_into(axes[i], q[i], R)
        compose_into(X, R, tmp)
        for r in range(4):
            for c in range(4):
                work[i, r, c] = tmp[r, c]
        compose_into(tmp, links[i + 1], X)
    for r in range(4):
        for c in range(4):
            X_out[r, c] = X[r, c]
    px, py, pz = X[0, 3], X[1, 3], X[2, 3]
    for i in range(n):
        F = work[i]
        a = axes[i]
        # z_i = R_RF a, p_i = p_RF (the joint's moving frame shares its origin and axis with its fixed frame).
        zx = F[0, 0] * a[0] + F[0, 1] * a[1] + F[0, 2] * a[2]
        zy = F[1, 0] * a[0] + F[1, 1] * a[1] + F[1, 2] * a[2]
        zz = F[2, 0] * a[0] + F[2, 1] * a[1] + F[2, 2] * a[2]
        dx, dy, dz = px - F[0, 3], py - F[1, 3], pz - F[2, 3]
        vx, vy, vz = zy * dz - zz * dy, zz * dx - zx * dz, zx * dy - zy * dx
        # Expressed in C: R_CR = R_RC^T.
        for r in range(3):
            J_out[r, i] = X[0, r] * vx + X[1, r] * vy + X[2, r] * vz
            J_out[3 + r, i] = X[0, r] * zx + X[1, r] * zy + X[2, r] * zz


@njit
def camera_kinematics_into(links, axes, q, X_out, J_out, work):
    """Batched camera_kinematics_one: q (B, n) -> X_out (B, 4, 4), J_out (B, 6, n); work (n + 3, 4, 4)."""
    for b in range(q.shape[0]):
        camera_kinematics_one(links, axes, q[b], X_out[b], J_out[b], work)


def camera_kinematics(chain: SerialChain, q):
    """(X_RC (..., 4, 4), J (..., 6, n)) of the camera at joint positions q (..., n)."""
    q = np.asarray(q, dtype=float)
    flat = compiled_array(q.reshape(-1, chain.num_joints))
    X = np.empty((flat.shape[0], 4, 4))
    J = np.empty((flat.shape[0], 6, chain.num_joints))
    work = np.empty((chain.num_joints + 3, 4, 4))
    camera_kinematics_into(chain.links, chain.axes, flat, X, J, work)
    return X.reshape(q.shape[:-1] + (4, 4)), J.reshape(q.shape[:-1] + (6, chain.num_joints))
