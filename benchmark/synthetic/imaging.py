"""Images of a session from one camera: full frames (videos, uncropped labeled frames) and crops.

A `ViewRenderer` holds what is fixed per camera: the tiled rays of the full frame, the room backdrop
seen through them, and an undistortion lookup for crop grids. Crops (the chickadee's labeled frames)
are rendered directly at the crop's resolution from the camera's rays through the crop's pixels, as if
cropped from the camera's full-resolution image: crop pixel ``(u_c, v_c)`` of box ``(x, y, w, h)`` is the
full-frame point ``(x + u_c w / W_c, y + v_c h / H_c)`` (Lightning Pose's bbox convention), and a crop
label is ``((u - x) W_c / w, (v - y) H_c / h)``.
"""

from __future__ import annotations

import numpy as np
from jaxtyping import Float, UInt8

from benchmark.synthetic.primitives import Scene
from benchmark.synthetic.rays import UndistortLookup, camera_rays, grid_uv, normalized_to_world, tile_rays
from benchmark.synthetic.render import Backdrop, Lighting, backdrop_color, render_tiles
from methods.geometry import Camera

__all__ = ["ViewRenderer", "to_uint8", "crop_to_full", "full_to_crop"]

TILE = 8


def crop_to_full(uv_crop: np.ndarray, boxes: np.ndarray, crop_hw: tuple[int, int]) -> np.ndarray:
    """Crop pixel coordinates ``(..., 2)`` to full-frame pixels; ``boxes`` ``(..., 4)`` = x, y, w, h."""
    scale = np.stack([boxes[..., 2] / crop_hw[1], boxes[..., 3] / crop_hw[0]], axis=-1)
    return boxes[..., :2] + uv_crop * scale


def full_to_crop(uv: np.ndarray, boxes: np.ndarray, crop_hw: tuple[int, int]) -> np.ndarray:
    """Inverse of `crop_to_full`."""
    scale = np.stack([boxes[..., 2] / crop_hw[1], boxes[..., 3] / crop_hw[0]], axis=-1)
    return (uv - boxes[..., :2]) / scale


def to_uint8(images: Float[np.ndarray, "F H W 3"], noise_std: float, rng: np.random.Generator) -> UInt8[np.ndarray, "F H W 3"]:
    """Add sensor noise (mostly luminance, a little per channel) and quantize to 8 bits."""
    if noise_std > 0:
        luma = rng.standard_normal(images.shape[:-1] + (1,))
        chroma = rng.standard_normal(images.shape)
        images = images + noise_std * (0.85 * luma + 0.35 * chroma)
    return np.clip(np.rint(images * 255.0), 0, 255).astype(np.uint8)


class ViewRenderer:
    """Renders batches of frames of one camera."""

    def __init__(self, camera: Camera, backdrop: Backdrop, supersample: int, with_lookup: bool = False):
        self.camera = camera
        self.backdrop = backdrop
        self.supersample = supersample
        width, height = camera.size
        self.origin = camera.center
        directions = camera_rays(camera, grid_uv(height, width, supersample))
        self.rays = tile_rays(self.origin, directions[None], TILE)
        self.background = backdrop_color(backdrop, self.origin, self.rays.flat())
        self.lookup = UndistortLookup.build(camera, density=4) if with_lookup else None

    def full(self, scene: Scene, lighting: Lighting) -> Float[np.ndarray, "F H W 3"]:
        """Full frames (before noise) of every frame of ``scene``."""
        return render_tiles(scene, self.rays, lighting, self.background, self.supersample)

    def crops(
        self, scene: Scene, lighting: Lighting, boxes: Float[np.ndarray, "F 4"], crop_hw: tuple[int, int]
    ) -> Float[np.ndarray, "F Hc Wc 3"]:
        """Crops (before noise) of box ``x, y, w, h`` (full-frame pixels) per frame, at ``crop_hw`` pixels.

        Crop pixels outside the sensor are black, as in a padded crop.
        """
        if self.lookup is None:
            self.lookup = UndistortLookup.build(self.camera, density=4)
        grid = grid_uv(crop_hw[0], crop_hw[1], self.supersample)  # (Hs, Ws, 2) crop pixel coordinates
        full = crop_to_full(grid[None], boxes[:, None, None, :], crop_hw)  # (F, Hs, Ws, 2)
        xy, inside = self.lookup(full)
        directions = normalized_to_world(self.camera, xy)
        rays = tile_rays(self.origin, directions, TILE)
        background = backdrop_color(self.backdrop, self.origin, rays.flat())
        images = render_tiles(scene, rays, lighting, background, self.supersample)
        mask = inside.reshape(inside.shape[0], crop_hw[0], self.supersample, crop_hw[1], self.supersample)
        return images * mask.mean(axis=(2, 4))[..., None]
