"""Body primitives (capsules and ellipsoids) and batched ray intersection with them.

One set of primitives describes an animal (and its props: a ball, a treadmill rim, an obstacle)
at every frame. The renderer shoots one ray per pixel through them; the visibility test shoots
one ray per keypoint, so images and ``visible`` flags come from the same geometry.

Ray ``o + t d`` (``|d| = 1``) against

- a capsule (segment ``a -> b``, radius ``r``): the infinite cylinder quadric
  ``A t^2 + 2 B t + C = 0`` with ``A = |ba|^2 - (ba.d)^2``, ``B = |ba|^2 (d.oa) - (ba.oa)(ba.d)``,
  ``C = |ba|^2 |oa|^2 - (ba.oa)^2 - r^2 |ba|^2`` (``oa = o - a``, ``ba = b - a``), accepted when the hit's
  axial coordinate lies inside the segment, else the end-cap sphere on that side;
- an ellipsoid (center ``c``, rotation ``R`` whose columns are its axes, semi-axes ``s``): the unit sphere
  in local coordinates ``M (x - c)``, ``M = diag(1/s) R^T``, i.e. ``A = d^T Q d`` (``Q = M^T M``),
  ``B = d^T M^T M (o - c)``, ``C = |M (o - c)|^2 - 1``.

Every ray of one view starts at the camera center, so all terms without ``d`` are per-primitive
constants (computed in float64) and the per-ray terms are dot products: the work per (ray, primitive)
pair is a dozen element-wise operations in the rays' dtype. The renderer uses float32 rays (3x faster;
at the mouse's 1.1 m camera distance about 0.2% of silhouette subsamples flip); the visibility test
behind the ``visible`` labels uses float64.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from jaxtyping import Bool, Float, Int

__all__ = [
    "Texture",
    "Capsules",
    "Ellipsoids",
    "Scene",
    "Hits",
    "intersect",
    "capsule_t",
    "ellipsoid_t",
    "surface_shading",
    "frame_rotation",
    "take_frames",
]

MISS = np.inf

# The ray-primitive kernels' arrays: P rays against primitives with leading dims N (frames, primitives).
RayDirections = Float[np.ndarray, "3 *N P"]  # unit directions, components first (``d[0]`` all x): contiguous products
HitDistances = Float[np.ndarray, "*N P"]  # distance to each ray's first hit, ``MISS`` (inf) for none
Points = Float[np.ndarray, "*N 3"]  # a point (capsule end, centre) or semi-axes per primitive
Vec3 = Float[np.ndarray, "3"]  # the rays' common origin


class Texture(NamedTuple):
    """Surface appearance of P primitives: RGB albedo and a pattern of amplitude ``amp`` and frequency ``freq``."""

    albedo: Float[np.ndarray, "prims 3"]
    amp: Float[np.ndarray, " prims"]
    freq: Float[np.ndarray, " prims"]


class Capsules(NamedTuple):
    """Capsules over time. Texture stripes run along the axis: ``1 + amp cos(2 pi freq s)``, s in [0, 1]."""

    a: Float[np.ndarray, "time caps 3"]
    b: Float[np.ndarray, "time caps 3"]
    radius: Float[np.ndarray, " caps"]
    texture: Texture


class Ellipsoids(NamedTuple):
    """Ellipsoids over time; ``rotation[..., :, i]`` is local axis i in world coordinates.

    Texture in local unit coordinates q: stripes ``1 + amp cos(pi freq q_x)`` (``pattern_kind`` 0) or spots
    ``1 + amp sign(cos(freq q_x) cos(freq q_y) cos(freq q_z))`` (kind 1); a rotating rotation (the fly's
    ball) moves the texture with the surface.
    """

    center: Float[np.ndarray, "time ells 3"]
    rotation: Float[np.ndarray, "time ells 3 3"]
    axes: Float[np.ndarray, "ells 3"]
    pattern_kind: Int[np.ndarray, " ells"]
    texture: Texture


class Scene(NamedTuple):
    """Everything that occludes, plus the keypoints.

    Attributes:
        capsules, ellipsoids: the primitives; global primitive index = capsules first, then ellipsoids.
        keypoints: ``(T, K, 3)`` true 3D keypoints.
        keypoint_radius: ``(K,)`` how far in front of a keypoint an occluder must be to hide it (the
            joint's own radius), in world units.
        keypoint_owner: ``(K, S)`` True where primitive s is part of the keypoint's own joint (the limb
            segments meeting there): never counted as occluding it.
    """

    capsules: Capsules
    ellipsoids: Ellipsoids
    keypoints: Float[np.ndarray, "time keypoints 3"]
    keypoint_radius: Float[np.ndarray, " keypoints"]
    keypoint_owner: Bool[np.ndarray, "keypoints prims"]

    @property
    def n_primitives(self) -> int:
        return self.capsules.radius.shape[0] + self.ellipsoids.axes.shape[0]


class Hits(NamedTuple):
    """First intersection of each ray: distance ``t`` (inf = miss) and primitive index (-1 = miss)."""

    t: Float[np.ndarray, "time rays"]
    index: Int[np.ndarray, "time rays"]


def frame_rotation(forward: Float[np.ndarray, "*B 3"], up: Float[np.ndarray, "*B 3"]) -> Float[np.ndarray, "*B 3 3"]:
    """Rotation whose columns are ``x = forward``, ``z = up`` made orthogonal to x, ``y = z x x``."""
    x = forward / np.linalg.norm(forward, axis=-1, keepdims=True)
    z = up - np.sum(up * x, axis=-1, keepdims=True) * x
    z = z / np.linalg.norm(z, axis=-1, keepdims=True)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=-1)


def take_frames(scene: Scene, frames: slice | np.ndarray) -> Scene:
    """The scene restricted to some frames (time-varying fields only)."""
    caps, ells = scene.capsules, scene.ellipsoids
    return scene._replace(
        capsules=caps._replace(a=caps.a[frames], b=caps.b[frames]),
        ellipsoids=ells._replace(center=ells.center[frames], rotation=ells.rotation[frames]),
        keypoints=scene.keypoints[frames],
    )


def _dot(d: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``d (3, ..., P)`` (components first, contiguous) dotted with ``v (..., 3)`` -> ``(..., P)``."""
    return d[0] * v[..., 0, None] + d[1] * v[..., 1, None] + d[2] * v[..., 2, None]


def capsule_t(d: RayDirections, origin: Vec3, a: Points, b: Points, radius: Float[np.ndarray, "*N"]) -> HitDistances:
    """Distance to the first hit of rays ``origin + t d`` with capsules (inf = miss); leading dims broadcast.

    ``d`` holds the ray directions' components first (``d[0]`` all x), which keeps the per-ray products
    contiguous.
    """
    dt = d.dtype
    ba, oa = b - a, origin - a  # per-primitive constants in float64, then cast to the rays' dtype
    baba = np.sum(ba * ba, axis=-1)[..., None]
    baoa = np.sum(ba * oa, axis=-1)[..., None]
    oaoa = np.sum(oa * oa, axis=-1)[..., None]
    r2 = (radius**2)[..., None]
    c_cyl = (baba * oaoa - baoa * baoa - r2 * baba).astype(dt)
    c_cap_a = (oaoa - r2).astype(dt)
    c_cap_b = (oaoa - 2.0 * baoa + baba - r2).astype(dt)  # |o - b|^2 - r^2
    ba, oa, baba, baoa = ba.astype(dt), oa.astype(dt), baba.astype(dt), baoa.astype(dt)
    bard = _dot(d, ba)
    rdoa = _dot(d, oa)
    a_q = np.maximum(baba - bard * bard, np.finfo(dt).tiny)
    b_q = baba * rdoa - baoa * bard
    h = b_q * b_q - a_q * c_cyl
    hit_cyl = h >= 0.0
    t = (-b_q - np.sqrt(np.maximum(h, 0.0))) / a_q
    y = baoa + t * bard
    body = hit_cyl & (y > 0.0) & (y < baba)
    side_a = y <= 0.0
    b_cap = np.where(side_a, rdoa, rdoa - bard)
    h_cap = b_cap * b_cap - np.where(side_a, c_cap_a, c_cap_b)
    t_cap = -b_cap - np.sqrt(np.maximum(h_cap, 0.0))
    t = np.where(body, t, np.where(hit_cyl & (h_cap > 0.0), t_cap, MISS))
    return np.where(t > 0.0, t, MISS)


def ellipsoid_t(
    d: RayDirections, origin: Vec3, center: Points, rotation: Float[np.ndarray, "*N 3 3"], axes: Points
) -> HitDistances:
    """Distance to the first hit of rays with ellipsoids (inf = miss); leading dims broadcast, ``d`` as in
    `capsule_t`."""
    dt = d.dtype
    m = np.swapaxes(rotation, -1, -2) / axes[..., :, None]  # diag(1/s) R^T
    q = np.matmul(np.swapaxes(m, -1, -2), m).astype(dt)  # Q = M^T M
    local_o = np.einsum("...ij,...j->...i", m, origin - center)
    w = np.einsum("...ji,...j->...i", m, local_o).astype(dt)  # M^T M (o - c)
    c_q = (np.sum(local_o * local_o, axis=-1) - 1.0)[..., None].astype(dt)
    dx, dy, dz = d[0], d[1], d[2]
    a_q = (
        dx * (q[..., 0, 0, None] * dx + 2.0 * (q[..., 0, 1, None] * dy + q[..., 0, 2, None] * dz))
        + dy * (q[..., 1, 1, None] * dy + 2.0 * q[..., 1, 2, None] * dz)
        + q[..., 2, 2, None] * dz * dz
    )
    b_q = _dot(d, w)
    h = b_q * b_q - a_q * c_q
    t = (-b_q - np.sqrt(np.maximum(h, 0.0))) / np.maximum(a_q, np.finfo(dt).tiny)
    return np.where((h > 0.0) & (t > 0.0), t, MISS)


def intersect(
    directions: Float[np.ndarray, "F R 3"],
    origin: Float[np.ndarray, "3"],
    scene: Scene,
    exclude: Bool[np.ndarray, "R S"] | None = None,
) -> Hits:
    """First hit of every ray with every primitive of its frame (dense: every ray against every primitive).

    Args:
        directions: unit ray directions; F is 1 (same rays every frame) or the scene's frame count.
        origin: the rays' common origin (the camera center), world coordinates.
        scene: primitives with F frames.
        exclude: primitives that ray r ignores (a keypoint's own limb in the visibility test).

    Returns:
        Distances along the rays and the primitive hit (capsules first, then ellipsoids).
    """
    caps, ells = scene.capsules, scene.ellipsoids
    d = np.moveaxis(directions, -1, 0)[:, :, None, :]  # (3, F, 1, R) against primitives (F, S)
    t = np.concatenate(
        [
            capsule_t(d, origin, caps.a, caps.b, np.broadcast_to(caps.radius, caps.a.shape[:-1])),
            ellipsoid_t(d, origin, ells.center, ells.rotation, np.broadcast_to(ells.axes, ells.center.shape)),
        ],
        axis=1,
    )  # (F, S, R)
    t = np.swapaxes(t, 1, 2)
    if exclude is not None:
        t = np.where(exclude[None], MISS, t)
    index = np.argmin(t, axis=-1)
    t_min = np.take_along_axis(t, index[..., None], axis=-1)[..., 0]
    return Hits(t_min, np.where(np.isfinite(t_min), index, -1))


def surface_shading(
    points: Float[np.ndarray, "N 3"], frame: Int[np.ndarray, " N"], prim: Int[np.ndarray, " N"], scene: Scene
) -> tuple[Float[np.ndarray, "N 3"], Float[np.ndarray, " N"]]:
    """Unit outward normals and texture factors at surface points ``points`` of primitives ``prim`` in frames
    ``frame`` (computed in the points' dtype)."""
    dt = points.dtype
    n_caps = scene.capsules.radius.shape[0]
    normals = np.zeros_like(points)
    texture = np.ones(points.shape[0], dtype=dt)
    is_cap = prim < n_caps
    if is_cap.any():
        f, c, p = frame[is_cap], prim[is_cap], points[is_cap]
        caps = scene.capsules
        a = caps.a[f, c].astype(dt)
        ba = caps.b[f, c].astype(dt) - a
        s = np.clip(np.sum((p - a) * ba, axis=-1) / np.sum(ba * ba, axis=-1), 0.0, 1.0)
        normals[is_cap] = p - a - s[:, None] * ba
        amp, freq = caps.texture.amp[c].astype(dt), caps.texture.freq[c].astype(dt)
        texture[is_cap] = 1.0 + amp * np.cos((2 * np.pi) * freq * s)
    is_ell = ~is_cap
    if is_ell.any():
        f, e, p = frame[is_ell], prim[is_ell] - n_caps, points[is_ell]
        ells = scene.ellipsoids
        rot = ells.rotation[f, e].astype(dt)  # (N, 3, 3), columns = axes
        inv = (1.0 / ells.axes[e]).astype(dt)
        rel = p - ells.center[f, e].astype(dt)
        local = (rel[:, :, None] * rot).sum(axis=1) * inv  # q = diag(1/s) R^T (p - c)
        normals[is_ell] = (rot * (local * inv)[:, None, :]).sum(axis=2)  # R diag(1/s) q
        kind, amp, freq = ells.pattern_kind[e], ells.texture.amp[e].astype(dt), ells.texture.freq[e].astype(dt)
        tex = np.ones(e.shape[0], dtype=dt)
        stripes, spots = (kind == 0) & (amp != 0), (kind == 1) & (amp != 0)
        if stripes.any():
            tex[stripes] = 1.0 + amp[stripes] * np.cos(np.pi * freq[stripes] * local[stripes, 0])
        if spots.any():
            fq, q = freq[spots, None], local[spots]
            tex[spots] = 1.0 + amp[spots] * np.sign(np.prod(np.cos(fq * q), axis=-1))
        texture[is_ell] = tex
    norm = np.sqrt(np.sum(normals * normals, axis=-1, keepdims=True))
    return normals / np.where(norm > 0, norm, 1.0), texture
