"""Ray-cast rendering of shaded body primitives over a textured room, vectorized with numpy.

Per view and batch of frames (rays from `benchmark.synthetic.rays`, float32):

1. Culling: primitives are bounded by spheres (capsules by a few along their axis) and tested against
   every tile's bounding cone (angle between cone axis and sphere center <= cone half-angle + the sphere's
   angular radius), after a first pass with one sphere around the whole scene; only the surviving
   (frame, tile, primitive) pairs are intersected (a leg touches a few tiles, not the image).
2. Z-buffer: the pairs' hit distances ``(pairs, rays)`` are reduced to the nearest primitive per ray
   (`np.minimum.reduceat` over the pairs of a tile), so bodies occlude each other by depth.
3. Lambertian shading: ``albedo * texture * gain * (ambient + diffuse * max(0, n . L))`` with a
   per-frame light direction and gain (lighting changes), over the room backdrop where no primitive is
   hit; evaluated once per (pixel, primitive), then averaged over the pixel's subsamples (anti-aliased
   edges). Sensor noise is added later (`imaging.to_uint8`).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import NamedTuple

import numpy as np
from jaxtyping import Float

from benchmark.synthetic.primitives import Hits, Scene, capsule_t, ellipsoid_t, surface_shading
from benchmark.synthetic.rays import TiledRays, untile

__all__ = [
    "Backdrop",
    "Lighting",
    "room_backdrop",
    "take_lighting",
    "rasterize",
    "shade",
    "render_tiles",
    "backdrop_color",
]


class Backdrop(NamedTuple):
    """An axis-aligned room seen from inside, its walls textured by a sum of cosine waves.

    ``color(p) = base * (1 + sum_i amp_i cos(k_i . p + phase_i)) * (1 + tile_amp * tiles(p))`` where
    ``tiles`` is a checker of period ``tile_size`` on the floor and walls; the floor inside
    ``|x|, |y| < floor_half`` (an arena) is ``floor_gain`` times brighter.
    """

    lo: Float[np.ndarray, "3"]
    hi: Float[np.ndarray, "3"]
    base: Float[np.ndarray, "3"]
    wave_k: Float[np.ndarray, "W 3"]
    wave_phase: Float[np.ndarray, " W"]
    wave_amp: Float[np.ndarray, " W"]
    tile_amp: float
    tile_size: float
    floor_half: float = 0.0
    floor_gain: float = 1.0


class Lighting(NamedTuple):
    """Per-frame light: unit direction towards the light ``(F, 3)``, global gain ``(F,)``, ambient, diffuse."""

    direction: Float[np.ndarray, "F 3"]
    gain: Float[np.ndarray, " F"]
    ambient: float
    diffuse: float


def take_lighting(lighting: Lighting, frames: slice | np.ndarray) -> Lighting:
    """The lighting of some frames (the per-frame fields only; `primitives.take_frames` for the scene)."""
    return lighting._replace(direction=lighting.direction[frames], gain=lighting.gain[frames])


def room_backdrop(
    rng: np.random.Generator, background: Mapping[str, float], *, lo, hi, color, wave_scale: float, **tiles
) -> Backdrop:
    """A room from ``lo`` to ``hi`` whose walls carry six random cosine waves.

    ``base = brightness * color``; wave vectors ``k_i ~ N(0, wave_scale^2 I)``, phases uniform in
    ``[0, 2 pi)`` and amplitudes Dirichlet-distributed, summing to ``contrast`` (drawn in that order).

    Args:
        rng: the preset's backdrop stream.
        background: ``brightness`` and ``contrast`` (preset defaults merged with the config's).
        lo, hi: the room's corners (world units).
        color: the walls' RGB tint.
        wave_scale: std of the wave vectors' components (1 / world units).
        tiles: the checker and arena fields of `Backdrop` (``tile_amp``, ``tile_size``, ``floor_half``,
            ``floor_gain``).
    """
    return Backdrop(
        lo=np.asarray(lo, dtype=np.float64),
        hi=np.asarray(hi, dtype=np.float64),
        base=float(background["brightness"]) * np.asarray(color, dtype=np.float64),
        wave_k=rng.normal(0, wave_scale, (6, 3)),
        wave_phase=rng.uniform(0, 2 * np.pi, 6),
        wave_amp=float(background["contrast"]) * rng.dirichlet(np.ones(6)),
        **tiles,
    )


def backdrop_color(backdrop: Backdrop, origin: np.ndarray, d: Float[np.ndarray, "*B 3"]) -> Float[np.ndarray, "*B 3"]:
    """Color of the room wall each ray exits through (rays start inside the room)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t_hi = (backdrop.hi - origin) / d
        t_lo = (backdrop.lo - origin) / d
    t_exit = np.where(d > 0, t_hi, np.where(d < 0, t_lo, np.inf)).min(axis=-1)
    p = origin + t_exit[..., None] * d
    waves = np.cos(p @ backdrop.wave_k.T + backdrop.wave_phase) @ backdrop.wave_amp
    checker = np.sign(np.sin(np.pi * p / backdrop.tile_size)).prod(axis=-1)
    value = (1.0 + waves) * (1.0 + backdrop.tile_amp * checker)
    if backdrop.floor_half > 0:
        arena = np.all(np.abs(p[..., :2]) < backdrop.floor_half, axis=-1) & (p[..., 2] < backdrop.lo[2] + 1e-3)
        value = np.where(arena, backdrop.floor_gain * value, value)
    return np.clip(value, 0.0, None)[..., None] * backdrop.base


def _angular_radius(to_c: np.ndarray, radii: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit directions to sphere centers and the spheres' angular radii seen from the rays' origin."""
    dist = np.linalg.norm(to_c, axis=-1)
    angular = np.where(dist <= radii, np.pi, np.arcsin(np.clip(radii / np.maximum(dist, 1e-12), 0.0, 1.0)))
    return to_c / np.maximum(dist, 1e-12)[..., None], angular


def _cull(scene: Scene, rays: TiledRays, n_sub: int = 3) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(frame, tile, primitive) pairs where the primitive may be hit by a ray of the tile (conservative).

    A primitive is bounded by spheres (an ellipsoid by one of its largest semi-axis; a capsule by ``n_sub``
    spheres along its axis, tighter for long thin limbs); a sphere seen under angular radius
    ``asin(R / dist)`` can only meet a tile's rays when its center is within that plus the tile's
    half-angle of the tile's axis. A first pass with one sphere around the whole scene skips the tiles
    that see only the backdrop (most of a full arena frame).

    Returns:
        ``f_idx, tile_idx, s_idx`` sorted by (frame, tile, primitive).
    """
    caps, ells = scene.capsules, scene.ellipsoids
    frac = (np.arange(n_sub) + 0.5) / n_sub
    ba = caps.b - caps.a
    cap_c = caps.a[:, :, None, :] + frac[None, None, :, None] * ba[:, :, None, :]  # (F, C, n_sub, 3)
    cap_r = 0.5 / n_sub * np.linalg.norm(ba, axis=-1)[..., None] + caps.radius[None, :, None]
    n_frames, n_caps = caps.a.shape[:2]
    centers = np.concatenate([cap_c.reshape(n_frames, -1, 3), ells.center], axis=1)  # (F, S', 3)
    ell_r = np.broadcast_to(ells.axes.max(axis=-1), ells.center.shape[:-1])
    radii = np.concatenate([np.broadcast_to(cap_r, cap_c.shape[:-1]).reshape(n_frames, -1), ell_r], axis=1)
    shared = rays.axis.shape[0] == 1
    n_tiles = rays.axis.shape[1]

    mid = centers.mean(axis=1)
    big = np.max(np.linalg.norm(centers - mid[:, None], axis=-1) + radii, axis=1)
    u_mid, ang_mid = _angular_radius(mid - rays.origin, big)
    cos = np.einsum("fti,fi->ft", rays.axis, u_mid)
    coarse = np.arccos(np.clip(cos, -1.0, 1.0)) <= rays.half_angle + ang_mid[:, None]
    f_t, tile_t = np.nonzero(np.broadcast_to(coarse, (n_frames, n_tiles)))
    axis = rays.axis[0 if shared else f_t, tile_t]  # (A, 3)
    half = rays.half_angle[0 if shared else f_t, tile_t]
    u, angular = _angular_radius(centers - rays.origin, radii)  # (F, S', 3), (F, S')
    cos = np.einsum("ai,asi->as", axis, u[f_t])
    fine = np.arccos(np.clip(cos, -1.0, 1.0)) <= half[:, None] + angular[f_t]
    fine = np.concatenate(
        [fine[:, : n_caps * n_sub].reshape(-1, n_caps, n_sub).any(axis=-1), fine[:, n_caps * n_sub :]], axis=-1
    )
    a_idx, s_idx = np.nonzero(fine)
    return f_t[a_idx], tile_t[a_idx], s_idx


def rasterize(scene: Scene, rays: TiledRays) -> Hits:
    """Nearest primitive along every ray of every frame: ``Hits`` of shape ``(F, n_tiles * P)``."""
    n_frames = scene.keypoints.shape[0]
    n_tiles, n_per = rays.directions.shape[2:4]
    n_caps = scene.capsules.radius.shape[0]
    f_idx, tile_idx, s_idx = _cull(scene, rays)  # sorted by (frame, tile, primitive)
    depth = np.full((n_frames, n_tiles, n_per), np.inf, dtype=rays.directions.dtype)
    index = np.full((n_frames, n_tiles, n_per), -1)
    if f_idx.size:
        ray_f = f_idx if rays.directions.shape[1] > 1 else np.zeros_like(f_idx)
        t = np.empty((f_idx.size, n_per), dtype=rays.directions.dtype)
        cap = s_idx < n_caps
        if cap.any():
            caps, fc, sc = scene.capsules, f_idx[cap], s_idx[cap]
            d = rays.directions[:, ray_f[cap], tile_idx[cap]]  # (3, pairs, P)
            t[cap] = capsule_t(d, rays.origin, caps.a[fc, sc], caps.b[fc, sc], caps.radius[sc])
        if (~cap).any():
            ells, fe, se = scene.ellipsoids, f_idx[~cap], s_idx[~cap] - n_caps
            d = rays.directions[:, ray_f[~cap], tile_idx[~cap]]
            t[~cap] = ellipsoid_t(d, rays.origin, ells.center[fe, se], ells.rotation[fe, se], ells.axes[se])
        key = f_idx * n_tiles + tile_idx
        starts = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
        t_min = np.minimum.reduceat(t, starts, axis=0)
        group = np.repeat(np.arange(starts.size), np.diff(np.r_[starts, f_idx.size]))
        winner = np.where((t == t_min[group]) & np.isfinite(t), s_idx[:, None], -1)
        s_win = np.maximum.reduceat(winner, starts, axis=0)
        depth[f_idx[starts], tile_idx[starts]] = t_min
        index[f_idx[starts], tile_idx[starts]] = s_win
    return Hits(depth.reshape(n_frames, -1), index.reshape(n_frames, -1))


def shade(
    scene: Scene, rays: TiledRays, hits: Hits, lighting: Lighting, background: Float[np.ndarray, "F R 3"]
) -> Float[np.ndarray, "F tiles pixels 3"]:
    """Pixel colors: the mean over each pixel's subsamples of the primitive hit, or the backdrop.

    Shading is evaluated once per (pixel, primitive): a subsample that hits the same primitive as an
    earlier subsample of its pixel reuses that subsample's color (inside a body all subsamples do), so
    only silhouette pixels pay for several shading evaluations; tiles without any hit are the backdrop.
    Lambertian model: ``albedo * texture * (ambient + diffuse * max(0, n . L))``, times the frame's gain.
    """
    n_frames = hits.index.shape[0]
    n_tiles, n_per = rays.directions.shape[2:4]
    s2 = rays.supersample**2
    n_pix = n_per // s2
    bg = background.reshape(-1, n_tiles, n_pix, s2, 3)
    out = np.broadcast_to(bg.mean(axis=-2), (n_frames, n_tiles, n_pix, 3)).copy()
    ids_all = hits.index.reshape(n_frames, n_tiles, n_pix, s2)
    f_a, tile_a = np.nonzero((ids_all >= 0).any(axis=(-1, -2)))  # tiles with something in them
    if f_a.size:
        ids = ids_all[f_a, tile_a]  # (A, pixels, s2)
        first = np.argmax(ids[..., :, None] == ids[..., None, :], axis=-2)  # first subsample with the same id
        color = bg[0 if bg.shape[0] == 1 else f_a, tile_a].copy()
        a, pixel, sub = np.nonzero((first == np.arange(s2)) & (ids >= 0))
        frame, tile, ray = f_a[a], tile_a[a], pixel * s2 + sub
        d_frame = frame if rays.directions.shape[1] > 1 else np.zeros_like(frame)
        d = rays.directions[:, d_frame, tile, ray].T  # (N, 3)
        prim = ids[a, pixel, sub]
        t = hits.t.reshape(n_frames, n_tiles, n_per)[frame, tile, ray]
        points = rays.origin.astype(d.dtype) + t[:, None] * d
        normals, texture = surface_shading(points, frame, prim, scene)
        albedo = np.concatenate([scene.capsules.texture.albedo, scene.ellipsoids.texture.albedo])[prim].astype(d.dtype)
        light = lighting.direction[frame].astype(d.dtype)
        lambert = np.maximum(np.sum(normals * light, axis=-1), 0.0)
        color[a, pixel, sub] = albedo * (texture * (lighting.ambient + lighting.diffuse * lambert))[:, None]
        out[f_a, tile_a] = np.take_along_axis(color, first[..., None], axis=-2).mean(axis=-2)
    return out * lighting.gain.astype(out.dtype)[:, None, None, None]


def render_tiles(
    scene: Scene, rays: TiledRays, lighting: Lighting, background: Float[np.ndarray, "F R 3"]
) -> Float[np.ndarray, "F H W 3"]:
    """Noise-free images in [0, ~1] of a batch of frames seen through ``rays``.

    Args:
        scene: F frames of primitives.
        rays: the view's tiled rays (shared by all frames or one set per frame).
        lighting: F frames of lighting.
        background: backdrop color of every ray in tile order, ``(1 or F, n_tiles * P, 3)``.
    """
    hits = rasterize(scene, rays)
    return untile(shade(scene, rays, hits, lighting, background), rays)
