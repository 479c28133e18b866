"""What a dataset on disk is: its content digest.

`dataset_digest` hashes what a run reads besides the images' pixels: the label and box CSVs, the
calibration TOMLs, and the count and sizes of the images. Run keys record it, so a dataset whose labels or
calibration changed never reuses runs made on the old files.

A synthetic dataset's generation record and its check live with the renderer (`benchmark.synthetic.record`).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from benchmark.core.file_digest import files_digest

__all__ = ["dataset_digest"]


def dataset_digest(ds) -> str:
    """16 hex digits over the dataset's label/box CSVs, calibration TOMLs, view and keypoint names, frame
    count and image sizes (``ds.image_hw``)."""
    root = Path(ds.root)
    files = sorted(root.glob("*.csv")) + sorted(root.glob("*.toml")) + sorted((root / "calibrations").glob("*.toml"))
    names = json.dumps([list(ds.view_names), list(ds.keypoint_names), len(ds)]).encode()
    return files_digest(files, extra=[names, np.ascontiguousarray(ds.image_hw, dtype=np.int64).tobytes()])
