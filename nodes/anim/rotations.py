"""Batched rotation maths shared by the solvers and the rig tools (scipy `Rotation` has no
batched shortest arc, swing-twist split or weighted Wahba fit).

Quaternions are scipy's scalar-last (x, y, z, w). See docs/design.md, "Conventions".
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from .skeleton import Skeleton

IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])


# Below this many rotations scipy's own product is cheaper than the numpy one's fixed cost.
_COMPOSE_MIN = 40


def compose(p: Rotation, q: Rotation) -> Rotation:
    """`p * q`, the same bit for bit, faster on many rotations.

    scipy 1.17's product allocates per element (~0.7 us a rotation: most of a batched
    solve's rotation time at a clip's keys x joints). This does the same arithmetic
    (the Hamilton product in scipy's operation order, then `Rotation`'s own
    normalisation) on whole arrays; tests/test_rotations_compose.py checks it equals
    `p * q` exactly."""
    if p.single or q.single or max(len(p), len(q)) < _COMPOSE_MIN:
        return p * q
    a, b = p.as_quat(), q.as_quat()
    a0, a1, a2, a3 = a[..., 0], a[..., 1], a[..., 2], a[..., 3]
    b0, b1, b2, b3 = b[..., 0], b[..., 1], b[..., 2], b[..., 3]
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a3 * b0 + b3 * a0 + (a1 * b2 - a2 * b1)
    out[..., 1] = a3 * b1 + b3 * a1 + (a2 * b0 - a0 * b2)
    out[..., 2] = a3 * b2 + b3 * a2 + (a0 * b1 - a1 * b0)
    out[..., 3] = a3 * b3 - a0 * b0 - a1 * b1 - a2 * b2
    return Rotation.from_quat(out)


# Quaternion arithmetic on whole arrays in a few matrix products: the analytic solve walks
# the tree level by level (8-10 levels of ~5 joints x K keys), where each scipy `Rotation`
# call is ~25-60 us of array-API dispatch and validation for ~100 rotations (measured:
# from_quat + apply ~85 us, a product ~150 us; these ~20-40 us). The same maths to rounding
# (scipy converts to a matrix for `apply` too). Constant tensors, scalar-last (x, y, z, w):
# (a * b)_i = sum_kj a_k _HAMILTON[k, i, j] b_j; R(q)_ij = sum_kl q_k q_l _MATRIX[k, l, i, j].
def _hamilton_tensor() -> np.ndarray:
    g = np.zeros((4, 4, 4))
    e = np.eye(4)
    for k in range(4):
        for j in range(4):
            (a0, a1, a2, a3), (b0, b1, b2, b3) = e[k], e[j]
            g[k, :, j] = (a3 * b0 + b3 * a0 + a1 * b2 - a2 * b1,
                          a3 * b1 + b3 * a1 + a2 * b0 - a0 * b2,
                          a3 * b2 + b3 * a2 + a0 * b1 - a1 * b0,
                          a3 * b3 - a0 * b0 - a1 * b1 - a2 * b2)
    return g.reshape(4, 16)


def _matrix_tensor() -> np.ndarray:
    def mat(q: np.ndarray) -> np.ndarray:  # (w^2 - |u|^2) I + 2 u u^T + 2 w [u]x
        x, y, z, w = q
        u = np.array([x, y, z])
        skew = np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]])
        return (w * w - u @ u) * np.eye(3) + 2 * np.outer(u, u) + 2 * w * skew

    e = np.eye(4)
    h = np.zeros((4, 4, 3, 3))
    for k in range(4):
        for m in range(4):  # the symmetric bilinear form, by polarisation
            h[k, m] = mat(e[k]) if k == m else (mat(e[k] + e[m]) - mat(e[k]) - mat(e[m])) / 2
    return h.reshape(16, 9)


_HAMILTON = _hamilton_tensor()
_MATRIX = _matrix_tensor()


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(..., 4) unit quaternions a, b -> the normalised products a * b (as `compose`, to
    rounding), by one matrix product with a constant tensor."""
    # one (1, 4) x (4, 16) product per rotation, not one (N, 4) x (4, 16): BLAS kernels
    # round a row differently with N, and a key must come out the same in any batch
    left = (a[..., None, :] @ _HAMILTON).reshape(a.shape[:-1] + (4, 4))
    out = (left @ b[..., None])[..., 0]
    return out / np.sqrt(np.einsum("...i,...i->...", out, out))[..., None]


def quat_matrices(q: np.ndarray) -> np.ndarray:
    """(..., 4) unit quaternions -> (..., 3, 3) rotation matrices (as scipy's
    `as_matrix`, to rounding)."""
    qq = (q[..., :, None] * q[..., None, :]).reshape(q.shape[:-1] + (1, 16))
    return (qq @ _MATRIX).reshape(q.shape[:-1] + (3, 3))  # per rotation, as above


def quat_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(..., 4) unit quaternions, (..., 3) vectors (broadcast) -> the vectors rotated (as
    scipy's `Rotation.apply`, to rounding: by the rotation matrix, one small product per
    rotation), without a `Rotation` object's per-call validation."""
    return (quat_matrices(q) @ v[..., None])[..., 0]


def quat_inverse(q: np.ndarray) -> np.ndarray:
    """(..., 4) unit quaternions -> their inverse rotations (the conjugates)."""
    out = -q
    out[..., 3] = q[..., 3]
    return out


def axis_angle_quats(axes: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """(..., 3) unit axes, (...) angles in radians -> (..., 4) quaternions of those turns
    (w = cos(θ/2) >= 0 for |θ| <= π, as scipy's `from_rotvec(axes * angles)`)."""
    half = 0.5 * np.asarray(angles, float)
    out = np.empty(np.broadcast_shapes(axes.shape[:-1], half.shape) + (4,))
    out[..., :3] = axes * np.sin(half)[..., None]
    out[..., 3] = np.cos(half)
    return out


def shortest_arc(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N, 3) unit vectors a, b -> (N, 4) quaternions of the minimal rotation taking a to b."""
    w = 1.0 + np.einsum("ni,ni->n", a, b)
    q = np.empty((len(w), 4))
    # a x b, np.cross's bits, by components written in place (np.cross's axis handling
    # cost ~4x the arithmetic; the solves make a dozen of these per clip)
    a0, a1, a2, b0, b1, b2 = a[:, 0], a[:, 1], a[:, 2], b[:, 0], b[:, 1], b[:, 2]
    np.subtract(a1 * b2, a2 * b1, out=q[:, 0])
    np.subtract(a2 * b0, a0 * b2, out=q[:, 1])
    np.subtract(a0 * b1, a1 * b0, out=q[:, 2])
    q[:, 3] = w
    flip = w < 1e-12  # antiparallel: half turn about any axis perpendicular to a
    if flip.any():
        other = np.where(np.abs(a[flip, 0:1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
        axis = np.cross(a[flip], other)
        q[flip, :3] = axis / np.linalg.norm(axis, axis=1, keepdims=True)
        q[flip, 3] = 0.0
    return q / np.sqrt(np.add.reduce(q * q, axis=1, keepdims=True))  # np.linalg.norm's


def twist_angles(quats: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """(N, 4) rotations, (3,) or (N, 3) axis -> (N,) twist about that axis, degrees in
    (-180, 180]: the angle of T in the swing-twist decomposition Q = S · T."""
    axis = np.broadcast_to(np.asarray(axis, float), quats[:, :3].shape)
    axis = axis / np.linalg.norm(axis, axis=1, keepdims=True)
    proj = np.einsum("ni,ni->n", quats[:, :3], axis)
    ang = 2.0 * np.arctan2(proj, quats[:, 3])
    return np.rad2deg((ang + np.pi) % (2 * np.pi) - np.pi)


def link_twists(skeleton: Skeleton, quats: np.ndarray) -> np.ndarray:
    """(K, J, 4) local rotations -> (K, J) twist of each joint about its rest link axis,
    degrees (0 where the joint has no link). Reads back exactly what the solve applied."""
    K, J = quats.shape[:2]
    out = np.zeros((K, J))
    for i in skeleton.link_indices:
        out[:, i] = twist_angles(quats[:, i], skeleton.tip_offsets[i])
    return out


def kabsch(local: np.ndarray, world: np.ndarray, weight: np.ndarray
           ) -> tuple[np.ndarray, np.ndarray]:
    """Best rotation R with R @ local_i ~ world_i (both centred by weight), batched.

    local (n, 3), world (N, n, 3), weight (N, n) -> quats (N, 4), ok (N,) (enough spread)."""
    wsum = weight.sum(axis=1, keepdims=True)
    safe = np.maximum(wsum, 1e-12)
    lc = local[None] - (weight[..., None] * local[None]).sum(1, keepdims=True) / safe[..., None]
    wc = world - (weight[..., None] * world).sum(1, keepdims=True) / safe[..., None]
    q, ok = wahba(lc, wc, weight)
    return q, ok & (wsum[:, 0] >= 3)


def wahba(local: np.ndarray, world: np.ndarray, weight: np.ndarray
          ) -> tuple[np.ndarray, np.ndarray]:
    """Best rotation R with R @ local_i ~ world_i (no centring), batched SVD by hand: scipy's
    align_vectors solves one problem per call. local (n, 3) or (N, n, 3), world (N, n, 3),
    weight (N, n) -> quats (N, 4), ok (N,) where the vectors are not all parallel."""
    local = np.broadcast_to(local, world.shape)
    # sum_n w_n local_n world_n^T as one batched matrix product (a three-operand einsum
    # was ~5x slower on the analytic solve's few points per key)
    H = (weight[..., None] * local).transpose(0, 2, 1) @ world
    U, s, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(Vt.transpose(0, 2, 1) @ U.transpose(0, 2, 1)))
    D = np.tile(np.eye(3), (len(H), 1, 1))
    D[:, 2, 2] = d
    R = Vt.transpose(0, 2, 1) @ D @ U.transpose(0, 2, 1)
    ok = s[:, 1] > 1e-9 * np.maximum(s[:, 0], 1e-300)
    R[~ok] = np.eye(3)
    # orthonormal with det +1 by construction: scipy's validity check (~0.1 ms) skipped
    return Rotation.from_matrix(R, assume_valid=True).as_quat(), ok
