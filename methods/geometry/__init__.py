"""Camera geometry, written once: rigs, Anipose calibration files, projection, undistortion,
triangulation and reprojection error, for numpy, torch and JAX arrays alike (docs/design.md §4)."""

from methods.geometry.calibration import CalibrationError, read_calibration, write_calibration
from methods.geometry.camera import Camera, CameraRig
from methods.geometry.projection import (
    RigArrays,
    distort_normalized,
    pixels_to_normalized,
    project_points,
    rodrigues,
    undistort_points,
    world_to_camera,
)
from methods.geometry.triangulation import nanmedian, reprojection_error, triangulate_dlt, triangulate_pairwise

__all__ = [
    "CalibrationError",
    "Camera",
    "CameraRig",
    "RigArrays",
    "distort_normalized",
    "nanmedian",
    "pixels_to_normalized",
    "project_points",
    "read_calibration",
    "reprojection_error",
    "rodrigues",
    "triangulate_dlt",
    "triangulate_pairwise",
    "undistort_points",
    "world_to_camera",
    "write_calibration",
]
