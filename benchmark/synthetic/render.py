"""Ray-cast rendering of shaded body primitives over a textured room, vectorized with numpy.

Per view and batch of frames:

1. Culling: every primitive's bounding sphere is tested against every tile's bounding cone
   (angle between cone axis and sphere center <= cone half-angle + sphere's angular radius), giving
   (frame, tile, primitive) pairs; only those are intersected (a leg touches a few tiles, not the image).
2. Z-buffer: the pairs' hit distances ``(pairs, rays)`` are reduced to the nearest primitive per ray
   (`np.minimum.reduceat` over the pairs of a tile), so bodies occlude each other by depth.
3. Lambertian shading: ``albedo * texture * gain * (ambient + diffuse * max(0, n . L))`` with a
   per-frame light direction and gain (lighting changes), over the room backdrop where no primitive is hit.
4. Box-filter downsampling of the supersampled grid (anti-aliased edges); sensor noise is added later.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from jaxtyping import Float

from benchmark.synthetic.primitives import Hits, Scene, capsule_t, ellipsoid_t, surface_shading
from benchmark.synthetic.rays import TiledRays, untile

__all__ = ["Backdrop", "Lighting", "rasterize", "shade", "render_tiles", "downsample", "backdrop_color"]


class Backdrop(NamedTuple):
    """An axis-aligned room seen from inside, its walls textured by a sum of cosine waves.

    ``color(p) = base * (1 + sum_i amp_i cos(k_i . p + phase_i)) * (1 + tile_amp * tiles(p))`` where
    ``tiles`` is a checker of period ``tile_size`` on the floor and walls.
    """

    lo: Float[np.ndarray, "3"]
    hi: Float[np.ndarray, "3"]
    base: Float[np.ndarray, "3"]
    wave_k: Float[np.ndarray, "W 3"]
    wave_phase: Float[np.ndarray, " W"]
    wave_amp: Float[np.ndarray, " W"]
    tile_amp: float
    tile_size: float


class Lighting(NamedTuple):
    """Per-frame light: unit direction towards the light ``(F, 3)``, global gain ``(F,)``, ambient, diffuse."""

    direction: Float[np.ndarray, "F 3"]
    gain: Float[np.ndarray, " F"]
    ambient: float
    diffuse: float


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
    return np.clip(value, 0.0, None)[..., None] * backdrop.base


def _cull(scene: Scene, rays: TiledRays, n_sub: int = 3) -> np.ndarray:
    """``(F, n_tiles, S)`` True where primitive s may be hit by a ray of the tile (conservative).

    A primitive is bounded by spheres (an ellipsoid by one of its largest semi-axis; a capsule by ``n_sub``
    spheres along its axis, tighter for long thin limbs); a sphere seen under angular radius
    ``asin(R / dist)`` can only meet a tile's rays when its center is within that plus the tile's
    half-angle of the tile's axis.
    """
    caps, ells = scene.capsules, scene.ellipsoids
    frac = (np.arange(n_sub) + 0.5) / n_sub
    ba = caps.b - caps.a
    cap_c = caps.a[:, :, None, :] + frac[None, None, :, None] * ba[:, :, None, :]  # (F, C, n_sub, 3)
    cap_r = 0.5 / n_sub * np.linalg.norm(ba, axis=-1)[..., None] + caps.radius[None, :, None]
    n_frames, n_caps = caps.a.shape[:2]
    centers = np.concatenate([cap_c.reshape(n_frames, -1, 3), ells.center], axis=1)
    ell_r = np.broadcast_to(ells.axes.max(axis=-1), ells.center.shape[:-1])
    radii = np.concatenate([np.broadcast_to(cap_r, cap_c.shape[:-1]).reshape(n_frames, -1), ell_r], axis=1)
    to_c = centers - rays.origin
    dist = np.linalg.norm(to_c, axis=-1)
    angular = np.where(dist <= radii, np.pi, np.arcsin(np.clip(radii / np.maximum(dist, 1e-12), 0.0, 1.0)))
    cos = np.einsum("fti,fsi->fts", rays.axis, to_c / dist[..., None])
    overlap = np.arccos(np.clip(cos, -1.0, 1.0)) <= rays.half_angle[..., None] + angular[:, None, :]
    n_tiles = rays.axis.shape[1]
    overlap = np.broadcast_to(overlap, (n_frames, n_tiles, overlap.shape[-1]))
    cap_overlap = overlap[..., : n_caps * n_sub].reshape(n_frames, n_tiles, n_caps, n_sub).any(axis=-1)
    return np.concatenate([cap_overlap, overlap[..., n_caps * n_sub :]], axis=-1)


def rasterize(scene: Scene, rays: TiledRays) -> Hits:
    """Nearest primitive along every ray of every frame: ``Hits`` of shape ``(F, n_tiles * P)``."""
    n_frames = scene.keypoints.shape[0]
    n_tiles, n_per = rays.directions.shape[2:4]
    n_caps = scene.capsules.radius.shape[0]
    f_idx, tile_idx, s_idx = np.nonzero(_cull(scene, rays))  # sorted by (frame, tile, primitive)
    depth = np.full((n_frames, n_tiles, n_per), np.inf)
    index = np.full((n_frames, n_tiles, n_per), -1)
    if f_idx.size:
        ray_f = f_idx if rays.directions.shape[1] > 1 else np.zeros_like(f_idx)
        t = np.empty((f_idx.size, n_per))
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
) -> Float[np.ndarray, "F R 3"]:
    """Lambertian color of every ray: the primitive hit, or the backdrop where none is."""
    n_frames = hits.index.shape[0]
    color = np.broadcast_to(background, (n_frames,) + background.shape[1:]).copy()
    frame, ray = np.nonzero(hits.index >= 0)
    if frame.size:
        directions = rays.flat()
        d = directions[frame if directions.shape[0] > 1 else 0, ray]
        prim = hits.index[frame, ray]
        points = rays.origin + hits.t[frame, ray, None] * d
        normals, texture = surface_shading(points, frame, prim, scene)
        albedo = np.concatenate([scene.capsules.albedo, scene.ellipsoids.albedo], axis=0)[prim]
        lambert = np.maximum(np.sum(normals * lighting.direction[frame], axis=-1), 0.0)
        color[frame, ray] = albedo * (texture * (lighting.ambient + lighting.diffuse * lambert))[:, None]
    return color * lighting.gain[:, None, None]


def downsample(grid: Float[np.ndarray, "F Hs Ws C"], supersample: int) -> Float[np.ndarray, "F H W C"]:
    """Mean over ``supersample x supersample`` blocks."""
    if supersample == 1:
        return grid
    f, hs, ws, c = grid.shape
    s = supersample
    return grid.reshape(f, hs // s, s, ws // s, s, c).mean(axis=(2, 4))


def render_tiles(
    scene: Scene,
    rays: TiledRays,
    lighting: Lighting,
    background: Float[np.ndarray, "F R 3"],
    supersample: int,
) -> Float[np.ndarray, "F H W 3"]:
    """Noise-free images in [0, ~1] of a batch of frames seen through ``rays``.

    Args:
        scene: F frames of primitives.
        rays: the view's tiled rays (shared by all frames or one set per frame).
        lighting: F frames of lighting.
        background: backdrop color of every ray, ``(1 or F, n_tiles * P, 3)``.
        supersample: subsamples per pixel side in ``rays``.
    """
    hits = rasterize(scene, rays)
    color = shade(scene, rays, hits, lighting, background)
    n_tiles, n_per = rays.directions.shape[2:4]
    grid = untile(color.reshape(color.shape[0], n_tiles, n_per, 3), rays)
    return downsample(grid, supersample)
