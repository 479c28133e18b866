"""Pixel rays of a calibrated camera, cut into tiles for culling.

A pixel's ray is its distorted pixel coordinate undistorted by the shared geometry
(`methods.geometry.undistort_points`), lifted to ``[x, y, 1]`` in the camera frame and rotated to the
world: ``d = normalize(R^T [x, y, 1])``, starting at the camera center ``C = -R^T t``. Rendering with
these rays and labelling with `methods.geometry.project_points` is the same camera model, so a label
sits on the pixel that shows its keypoint, also under strong distortion.

Pixel convention (OpenCV): pixel ``(row i, col j)`` has its center at ``(u, v) = (j, i)``. With
supersampling ``s`` the subsamples of pixel j sit at ``j + (k + 0.5) / s - 0.5``, k = 0..s-1.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from jaxtyping import Bool, Float

from methods.geometry import Camera, CameraRig, RigArrays, undistort_points

__all__ = ["TiledRays", "camera_rays", "grid_uv", "tile_rays", "untile", "UndistortLookup"]


def grid_uv(height: int, width: int, supersample: int = 1) -> Float[np.ndarray, "Hs Ws 2"]:
    """Subsample centers ``(u, v)`` of an image grid, in that image's pixel coordinates."""
    sub = (np.arange(supersample) + 0.5) / supersample - 0.5
    u = (np.arange(width)[:, None] + sub[None, :]).ravel()
    v = (np.arange(height)[:, None] + sub[None, :]).ravel()
    uu, vv = np.meshgrid(u, v)
    return np.stack([uu, vv], axis=-1)


def _single(camera: Camera) -> RigArrays:
    return RigArrays.from_rig(CameraRig((camera,)))


def normalized_to_world(camera: Camera, xy: Float[np.ndarray, "*B 2"]) -> Float[np.ndarray, "*B 3"]:
    """Unit world directions of undistorted normalized coordinates ``(x, y)``."""
    cam_dirs = np.concatenate([xy, np.ones(xy.shape[:-1] + (1,))], axis=-1)
    world = cam_dirs @ camera.rotation_matrix  # R^T d for row vectors
    return world / np.linalg.norm(world, axis=-1, keepdims=True)


def camera_rays(camera: Camera, uv: Float[np.ndarray, "*B 2"]) -> Float[np.ndarray, "*B 3"]:
    """Unit world directions of the rays through distorted pixel coordinates ``uv``."""
    xy = undistort_points(np.asarray(uv, dtype=np.float64)[..., None, :], _single(camera))[..., 0, :]
    return normalized_to_world(camera, xy)


class UndistortLookup(NamedTuple):
    """Undistorted normalized coordinates sampled on a fine pixel grid, for fast bilinear lookup.

    Used for crops, whose pixel grids change every frame: bilinear interpolation of the smooth
    undistortion map at a spacing of ``1 / density`` px is accurate to ~1e-4 px, far below a pixel.
    """

    xy: Float[np.ndarray, "Hl Wl 2"]
    density: int
    width: int
    height: int

    @classmethod
    def build(cls, camera: Camera, density: int = 2) -> UndistortLookup:
        width, height = camera.size
        u = np.arange((width - 1) * density + 1) / density
        v = np.arange((height - 1) * density + 1) / density
        uu, vv = np.meshgrid(u, v)
        uv = np.stack([uu, vv], axis=-1)
        xy = undistort_points(uv[..., None, :], _single(camera))[..., 0, :]
        return cls(xy, density, width, height)

    def __call__(self, uv: Float[np.ndarray, "*B 2"]) -> tuple[Float[np.ndarray, "*B 2"], Bool[np.ndarray, "*B"]]:
        """Normalized coordinates at ``uv`` and whether ``uv`` lies on the sensor (else clamped)."""
        inside = (uv[..., 0] >= -0.5) & (uv[..., 0] <= self.width - 0.5)
        inside &= (uv[..., 1] >= -0.5) & (uv[..., 1] <= self.height - 0.5)
        gx = np.clip(uv[..., 0] * self.density, 0, self.xy.shape[1] - 1.000001)
        gy = np.clip(uv[..., 1] * self.density, 0, self.xy.shape[0] - 1.000001)
        x0, y0 = np.floor(gx).astype(int), np.floor(gy).astype(int)
        fx, fy = (gx - x0)[..., None], (gy - y0)[..., None]
        g = self.xy
        top = g[y0, x0] * (1 - fx) + g[y0, x0 + 1] * fx
        bottom = g[y0 + 1, x0] * (1 - fx) + g[y0 + 1, x0 + 1] * fx
        return top * (1 - fy) + bottom * fy, inside


class TiledRays(NamedTuple):
    """Rays of an image grid cut into square tiles, with a bounding cone per tile.

    Attributes:
        origin: camera center (3,).
        directions: ``(3, F, n_tiles, tile * tile)``, components first (contiguous per component for the
            intersection arithmetic); F = 1 when every frame shares the rays.
        axis: ``(F, n_tiles, 3)`` unit cone axis per tile.
        half_angle: ``(F, n_tiles)`` angle (rad) from the axis that contains every ray of the tile.
        shape: the (supersampled) grid ``(Hs, Ws)`` before padding to whole tiles.
        tile: tile side in rays.
    """

    origin: Float[np.ndarray, "3"]
    directions: Float[np.ndarray, "3 F tiles P"]
    axis: Float[np.ndarray, "F tiles 3"]
    half_angle: Float[np.ndarray, "F tiles"]
    shape: tuple[int, int]
    tile: int

    def flat(self) -> Float[np.ndarray, "F R 3"]:
        """Directions as ``(F, n_tiles * P, 3)`` in tile order (the order of `Hits` from rasterizing)."""
        d = self.directions
        return np.moveaxis(d, 0, -1).reshape(d.shape[1], -1, 3)


def tile_rays(origin: np.ndarray, directions: Float[np.ndarray, "F Hs Ws 3"], tile: int = 8) -> TiledRays:
    """Cut a grid of rays into ``tile x tile`` tiles (edge rays repeated to fill the last tiles)."""
    n_frames, hs, ws, _ = directions.shape
    ph, pw = -hs % tile, -ws % tile
    padded = np.pad(directions, ((0, 0), (0, ph), (0, pw), (0, 0)), mode="edge")
    ty, tx = padded.shape[1] // tile, padded.shape[2] // tile
    tiles = padded.reshape(n_frames, ty, tile, tx, tile, 3).transpose(0, 1, 3, 2, 4, 5)
    tiles = tiles.reshape(n_frames, ty * tx, tile * tile, 3)
    axis = tiles.sum(axis=2)
    axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
    cos = np.clip(np.einsum("ftpi,fti->ftp", tiles, axis), -1.0, 1.0)
    half = np.arccos(cos.min(axis=-1)) + 1e-9
    soa = np.ascontiguousarray(np.moveaxis(tiles, -1, 0))
    return TiledRays(np.asarray(origin, dtype=np.float64), soa, axis, half, (hs, ws), tile)


def untile(values: np.ndarray, rays: TiledRays) -> np.ndarray:
    """``(F, n_tiles, P, ...)`` per-ray values back to the ``(F, Hs, Ws, ...)`` grid."""
    hs, ws = rays.shape
    tile = rays.tile
    ty, tx = -(-hs // tile), -(-ws // tile)
    rest = values.shape[3:]
    grid = values.reshape(values.shape[0], ty, tx, tile, tile, *rest)
    grid = np.moveaxis(grid, 3, 2).reshape(values.shape[0], ty * tile, tx * tile, *rest)
    return grid[:, :hs, :ws]
