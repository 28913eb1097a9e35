"""Small-vector math on plain tuples.

The simulator and controllers work on 3-vectors, 3x3 matrices and quaternions, where numpy's
per-call overhead (about 1 us) costs more than the arithmetic itself. These functions use
tuples of floats: 3-vectors (x, y, z), matrices as row-major 9-tuples, quaternions
(x, y, z, w). They mirror the small fixed-size structs of the C firmware.
"""

from __future__ import annotations

import math

Vec = tuple[float, float, float]
Mat = tuple[float, float, float, float, float, float, float, float, float]
Quat = tuple[float, float, float, float]

ZERO: Vec = (0.0, 0.0, 0.0)
E3: Vec = (0.0, 0.0, 1.0)
IDENTITY_QUAT: Quat = (0.0, 0.0, 0.0, 1.0)


def add(a: Vec, b: Vec) -> Vec:
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def sub(a: Vec, b: Vec) -> Vec:
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def scale(s: float, a: Vec) -> Vec:
    return (s * a[0], s * a[1], s * a[2])


def mul(a: Vec, b: Vec) -> Vec:
    """Element-wise product (diagonal gains, diagonal inertia)."""
    return (a[0] * b[0], a[1] * b[1], a[2] * b[2])


def dot(a: Vec, b: Vec) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def cross(a: Vec, b: Vec) -> Vec:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def norm(a: Vec) -> float:
    return math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


def normalize(a: Vec) -> Vec:
    n = norm(a)
    return (a[0] / n, a[1] / n, a[2] / n)


def mat_vec(m: Mat, v: Vec) -> Vec:
    return (
        m[0] * v[0] + m[1] * v[1] + m[2] * v[2],
        m[3] * v[0] + m[4] * v[1] + m[5] * v[2],
        m[6] * v[0] + m[7] * v[1] + m[8] * v[2],
    )


def mat_t_vec(m: Mat, v: Vec) -> Vec:
    """m^T v."""
    return (
        m[0] * v[0] + m[3] * v[1] + m[6] * v[2],
        m[1] * v[0] + m[4] * v[1] + m[7] * v[2],
        m[2] * v[0] + m[5] * v[1] + m[8] * v[2],
    )


def mat_t_mat(a: Mat, b: Mat) -> Mat:
    """a^T b."""
    a0, a1, a2, a3, a4, a5, a6, a7, a8 = a
    b0, b1, b2, b3, b4, b5, b6, b7, b8 = b
    return (
        a0 * b0 + a3 * b3 + a6 * b6, a0 * b1 + a3 * b4 + a6 * b7, a0 * b2 + a3 * b5 + a6 * b8,
        a1 * b0 + a4 * b3 + a7 * b6, a1 * b1 + a4 * b4 + a7 * b7, a1 * b2 + a4 * b5 + a7 * b8,
        a2 * b0 + a5 * b3 + a8 * b6, a2 * b1 + a5 * b4 + a8 * b7, a2 * b2 + a5 * b5 + a8 * b8,
    )


def from_columns(c0: Vec, c1: Vec, c2: Vec) -> Mat:
    return (c0[0], c1[0], c2[0], c0[1], c1[1], c2[1], c0[2], c1[2], c2[2])


def solve_sym(m: Mat, b: Vec) -> Vec:
    """Solve m x = b for a symmetric positive-definite 3x3 m (Cramer's rule)."""
    a00, a01, a02, _, a11, a12, _, _, a22 = m
    c00 = a11 * a22 - a12 * a12
    c01 = a02 * a12 - a01 * a22
    c02 = a01 * a12 - a02 * a11
    c11 = a00 * a22 - a02 * a02
    c12 = a01 * a02 - a00 * a12
    c22 = a00 * a11 - a01 * a01
    det = a00 * c00 + a01 * c01 + a02 * c02
    return (
        (c00 * b[0] + c01 * b[1] + c02 * b[2]) / det,
        (c01 * b[0] + c11 * b[1] + c12 * b[2]) / det,
        (c02 * b[0] + c12 * b[1] + c22 * b[2]) / det,
    )


def rotate_about(v: Vec, axis_angle: Vec) -> Vec:
    """Rotate v by the rotation vector axis_angle (Rodrigues); keeps |v| exactly up to rounding."""
    angle = norm(axis_angle)
    if angle < 1e-12:
        return add(v, cross(axis_angle, v))
    k = scale(1.0 / angle, axis_angle)
    c, s = math.cos(angle), math.sin(angle)
    kv = cross(k, v)
    kdv = dot(k, v) * (1.0 - c)
    return (
        v[0] * c + kv[0] * s + k[0] * kdv,
        v[1] * c + kv[1] * s + k[1] * kdv,
        v[2] * c + kv[2] * s + k[2] * kdv,
    )


# Quaternions (x, y, z, w), body-to-world.


def quat_multiply(a: Quat, b: Quat) -> Quat:
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
        aw * bw - ax * bx - ay * by - az * bz,
    )


def quat_integrate(q: Quat, body_rate: Vec, dt: float) -> Quat:
    """Advance an attitude by a constant body rate over dt (exact exponential map), normalised."""
    wx, wy, wz = body_rate
    angle = math.sqrt(wx * wx + wy * wy + wz * wz) * dt
    if angle < 1e-12:
        dq = (0.5 * wx * dt, 0.5 * wy * dt, 0.5 * wz * dt, 1.0)
    else:
        s = math.sin(0.5 * angle) * dt / angle
        dq = (wx * s, wy * s, wz * s, math.cos(0.5 * angle))
    x, y, z, w = quat_multiply(q, dq)
    n = math.sqrt(x * x + y * y + z * z + w * w)
    return (x / n, y / n, z / n, w / n)


def quat_turn(a: Quat, b: Quat) -> Vec:
    """The rotation vector (rad, a's body frame) that turns attitude a into b: log(a^-1 b)."""
    x, y, z, w = quat_multiply((-a[0], -a[1], -a[2], a[3]), b)
    if w < 0.0:  # the shorter way round
        x, y, z, w = -x, -y, -z, -w
    s = math.sqrt(x * x + y * y + z * z)
    if s < 1e-12:
        return (2.0 * x, 2.0 * y, 2.0 * z)
    angle = 2.0 * math.atan2(s, w)
    return (x * angle / s, y * angle / s, z * angle / s)


def quat_to_matrix(q: Quat) -> Mat:
    x, y, z, w = q
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    return (
        1.0 - 2.0 * (yy + zz), 2.0 * (xy - wz), 2.0 * (xz + wy),
        2.0 * (xy + wz), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - wx),
        2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (xx + yy),
    )


def quat_body_z(q: Quat) -> Vec:
    """Third column of the rotation matrix: the body z axis (thrust direction) in the world."""
    x, y, z, w = q
    return (2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y))


def matrix_to_quat(m: Mat) -> Quat:
    """Rotation matrix to unit quaternion (Shepperd's method, numerically safe branch)."""
    m00, m01, m02, m10, m11, m12, m20, m21, m22 = m
    trace = m00 + m11 + m22
    if trace > 0.0:
        s = 2.0 * math.sqrt(trace + 1.0)
        q = ((m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s, 0.25 * s)
    elif m00 > m11 and m00 > m22:
        s = 2.0 * math.sqrt(1.0 + m00 - m11 - m22)
        q = (0.25 * s, (m01 + m10) / s, (m02 + m20) / s, (m21 - m12) / s)
    elif m11 > m22:
        s = 2.0 * math.sqrt(1.0 + m11 - m00 - m22)
        q = ((m01 + m10) / s, 0.25 * s, (m12 + m21) / s, (m02 - m20) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + m22 - m00 - m11)
        q = ((m02 + m20) / s, (m12 + m21) / s, 0.25 * s, (m10 - m01) / s)
    if q[3] < 0.0:
        q = (-q[0], -q[1], -q[2], -q[3])
    return q


def quat_from_euler(roll: float, pitch: float, yaw: float) -> Quat:
    """The attitude R = Rz(yaw) Ry(pitch) Rx(roll) (rad) as a quaternion (x, y, z, w)."""
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    return (sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy)
