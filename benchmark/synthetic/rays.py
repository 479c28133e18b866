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

__all__ = [
    "TiledRays",
    "UndistortLookup",
    "camera_rays",
    "grid_uv",
    "normalized_to_world",
    "tile_rays",
    "to_tiles",
    "untile",
]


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
    """Per-pixel values of a camera sampled on a fine pixel grid, for fast bilinear lookup.

    Channels 0-1 are the undistorted normalized coordinates ``(x, y)`` of the pixel position; further
    channels may hold anything smooth over the image (the room backdrop's color). Used for crops, whose
    pixel grids change every frame: bilinear interpolation of the smooth undistortion map at a spacing of
    ``1 / density`` px is accurate to ~1e-4 px, far below a pixel.
    """

    table: Float[np.ndarray, "cells C"]
    grid_hw: tuple[int, int]
    density: int
    width: int
    height: int

    @classmethod
    def build(cls, camera: Camera, density: int = 2, extra=None) -> UndistortLookup:
        """Sample the camera; ``extra(directions (..., 3)) -> (..., C')`` adds channels from the world rays."""
        width, height = camera.size
        u = np.arange((width - 1) * density + 1) / density
        v = np.arange((height - 1) * density + 1) / density
        uu, vv = np.meshgrid(u, v)
        uv = np.stack([uu, vv], axis=-1)
        xy = undistort_points(uv[..., None, :], _single(camera))[..., 0, :]
        channels = [xy]
        if extra is not None:
            channels.append(extra(normalized_to_world(camera, xy)))
        table = np.concatenate(channels, axis=-1)
        return cls(table.reshape(-1, table.shape[-1]), table.shape[:2], density, width, height)

    def __call__(self, uv: Float[np.ndarray, "*B 2"]) -> tuple[Float[np.ndarray, "*B C"], Bool[np.ndarray, "*B"]]:
        """Interpolated channels at ``uv`` and whether ``uv`` lies on the sensor (else clamped to its edge)."""
        inside = (uv[..., 0] >= -0.5) & (uv[..., 0] <= self.width - 0.5)
        inside &= (uv[..., 1] >= -0.5) & (uv[..., 1] <= self.height - 0.5)
        rows, cols = self.grid_hw
        gx = np.clip(uv[..., 0] * self.density, 0, cols - 1.000001)
        gy = np.clip(uv[..., 1] * self.density, 0, rows - 1.000001)
        x0, y0 = gx.astype(np.int64), gy.astype(np.int64)
        fx, fy = (gx - x0)[..., None], (gy - y0)[..., None]
        idx = y0 * cols + x0
        t = self.table
        top = np.take(t, idx, axis=0) * (1 - fx) + np.take(t, idx + 1, axis=0) * fx
        bottom = np.take(t, idx + cols, axis=0) * (1 - fx) + np.take(t, idx + cols + 1, axis=0) * fx
        return top * (1 - fy) + bottom * fy, inside


class TiledRays(NamedTuple):
    """Rays of a supersampled image grid cut into square tiles of pixels, with a bounding cone per tile.

    Inside a tile the rays are ordered (pixel row, pixel column, subsample row, subsample column), so the
    ``supersample**2`` subsamples of each output pixel are contiguous: ``P = tile**2 * supersample**2``.

    Attributes:
        origin: camera center (3,), float64.
        directions: ``(3, F, n_tiles, P)`` float32, components first (contiguous per component for the
            intersection arithmetic); F = 1 when every frame shares the rays.
        axis: ``(F, n_tiles, 3)`` unit cone axis per tile.
        half_angle: ``(F, n_tiles)`` angle (rad) from the axis that contains every ray of the tile.
        shape: the output image ``(H, W)`` in pixels, before padding to whole tiles.
        tile: tile side in output pixels.
        supersample: subsamples per pixel side.
    """

    origin: Float[np.ndarray, "3"]
    directions: Float[np.ndarray, "3 F tiles P"]
    axis: Float[np.ndarray, "F tiles 3"]
    half_angle: Float[np.ndarray, "F tiles"]
    shape: tuple[int, int]
    tile: int
    supersample: int

    def flat(self) -> Float[np.ndarray, "F R 3"]:
        """Directions as ``(F, n_tiles * P, 3)`` in tile order (the order of `Hits` from rasterizing)."""
        d = self.directions
        return np.moveaxis(d, 0, -1).reshape(d.shape[1], -1, 3)


def to_tiles(grid: Float[np.ndarray, "F Hs Ws C"], tile: int, supersample: int) -> Float[np.ndarray, "F tiles P C"]:
    """Per-subsample values of a supersampled grid in tile order (see `TiledRays`); edges repeated to fill."""
    n_frames, hs, ws, n_ch = grid.shape
    s = supersample
    ph, pw = -(hs // s) % tile, -(ws // s) % tile
    padded = np.pad(grid, ((0, 0), (0, ph * s), (0, pw * s), (0, 0)), mode="edge")
    ty, tx = padded.shape[1] // (tile * s), padded.shape[2] // (tile * s)
    tiles = padded.reshape(n_frames, ty, tile, s, tx, tile, s, n_ch).transpose(0, 1, 4, 2, 5, 3, 6, 7)
    return tiles.reshape(n_frames, ty * tx, tile * tile * s * s, n_ch)


def tile_rays(origin: np.ndarray, directions: Float[np.ndarray, "F Hs Ws 3"], tile: int, supersample: int) -> TiledRays:
    """Cut a supersampled grid of rays (``Hs = H * supersample``) into tiles of ``tile x tile`` pixels.

    Edge rays are repeated to fill the last tiles; `untile` drops them again.
    """
    hs, ws = directions.shape[1:3]
    tiles = to_tiles(directions, tile, supersample)
    axis = tiles.sum(axis=2)
    axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
    cos = np.clip(np.einsum("ftpi,fti->ftp", tiles, axis), -1.0, 1.0)
    half = np.arccos(cos.min(axis=-1)) + 1e-6
    soa = np.ascontiguousarray(np.moveaxis(tiles, -1, 0), dtype=np.float32)
    shape = (hs // supersample, ws // supersample)
    return TiledRays(np.asarray(origin, dtype=np.float64), soa, axis, half, shape, tile, supersample)


def untile(values: np.ndarray, rays: TiledRays) -> np.ndarray:
    """``(F, n_tiles, tile**2, ...)`` per-pixel values back to the ``(F, H, W, ...)`` image."""
    height, width = rays.shape
    tile = rays.tile
    ty, tx = -(-height // tile), -(-width // tile)
    rest = values.shape[3:]
    grid = values.reshape(values.shape[0], ty, tx, tile, tile, *rest)
    grid = np.moveaxis(grid, 3, 2).reshape(values.shape[0], ty * tile, tx * tile, *rest)
    return grid[:, :height, :width]
