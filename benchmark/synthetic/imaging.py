"""Images of a session from one camera: full frames (videos, uncropped labeled frames) and crops.

A `ViewRenderer` holds what is fixed per camera: the tiled rays of the full frame, the room backdrop
seen through them, and an undistortion lookup for crop grids. Crops (the chickadee's labeled frames)
are rendered directly at the crop's resolution from the camera's rays through the crop's pixels, as if
cropped from the camera's full-resolution image: crop pixel ``(u_c, v_c)`` of box ``(x, y, h, w)`` is the
full-frame point ``(x + u_c w / W_c, y + v_c h / H_c)`` (`methods.contracts.crop_to_full`, the suite's one
statement of the Lightning Pose bbox convention), and a crop label is its inverse, `full_to_crop`.
"""

from __future__ import annotations

import numpy as np
from jaxtyping import Float, UInt8

from benchmark.synthetic.primitives import Scene
from benchmark.synthetic.rays import UndistortLookup, camera_rays, grid_uv, normalized_to_world, tile_rays, to_tiles
from benchmark.synthetic.render import Backdrop, Lighting, backdrop_color, render_tiles
from methods.contracts import crop_to_full
from methods.geometry import Camera

__all__ = ["ViewRenderer", "to_uint8"]

TILE = 4  # tile side in output pixels


def to_uint8(
    images: Float[np.ndarray, "F H W 3"], noise_std: float, rng: np.random.Generator
) -> UInt8[np.ndarray, "F H W 3"]:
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
        self.rays = tile_rays(self.origin, directions[None], TILE, supersample)
        self.background = backdrop_color(backdrop, self.origin, self.rays.flat()).astype(np.float32)
        self.lookup = self._lookup() if with_lookup else None

    def _lookup(self) -> UndistortLookup:
        return UndistortLookup.build(self.camera, 2, extra=lambda d: backdrop_color(self.backdrop, self.origin, d))

    def full(self, scene: Scene, lighting: Lighting) -> Float[np.ndarray, "F H W 3"]:
        """Full frames (before noise) of every frame of ``scene``."""
        return render_tiles(scene, self.rays, lighting, self.background)

    def crops(
        self, scene: Scene, lighting: Lighting, boxes: Float[np.ndarray, "F 4"], crop_hw: tuple[int, int]
    ) -> Float[np.ndarray, "F Hc Wc 3"]:
        """Crops (before noise) of box ``x, y, h, w`` (full-frame pixels) per frame, at ``crop_hw`` pixels.

        Crop pixels outside the sensor are black, as in a padded crop. The rays and the backdrop behind the
        animal come from the camera's lookup table (bilinear), not from per-pixel undistortion.
        """
        if self.lookup is None:
            self.lookup = self._lookup()
        grid = grid_uv(crop_hw[0], crop_hw[1], self.supersample)  # (Hs, Ws, 2) crop pixel coordinates
        full = crop_to_full(grid[None], boxes[:, None, None, :], crop_hw)  # (F, Hs, Ws, 2)
        values, inside = self.lookup(full)
        rays = tile_rays(self.origin, normalized_to_world(self.camera, values[..., :2]), TILE, self.supersample)
        background = to_tiles(values[..., 2:5], TILE, self.supersample).reshape(values.shape[0], -1, 3)
        background = background.astype(np.float32)
        images = render_tiles(scene, rays, lighting, background)
        mask = inside.reshape(inside.shape[0], crop_hw[0], self.supersample, crop_hw[1], self.supersample)
        return images * mask.mean(axis=(2, 4))[..., None]
