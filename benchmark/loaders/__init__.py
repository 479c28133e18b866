"""Dataset readers and writers (Lightning Pose multiview layout, fused mirror frames) and seeded splits.

Entry points: `load_dataset(cfg)` for a dataset config, `load_lightning_pose(root)` for a folder,
`read_lp_csv` / `write_lp_csv` for one label CSV, `read_bboxes` / `write_bboxes` for one box CSV,
`write_labels` for the layout's label files, and `split_for_dataset` / `make_split` for the
train / val / test frame lists.

Layers, top down (each module imports only those below it): `dispatch` (config -> reader; beside it
`pseudo_labels`, `export`, `splits`) -> `lightning_pose`, `mirror_mouse` (format readers) -> `dataset`
(the `MultiViewDataset` container), `layout` / `layout_writer` (the folder's files) -> `lp_csv`, `boxes`
(one file format each) -> `errors`, `paths`, and `methods.fsutil` for atomic writes.
"""

from benchmark.loaders.boxes import read_bboxes, write_bboxes
from benchmark.loaders.dataset import MultiViewDataset, concat_datasets
from benchmark.loaders.dispatch import DATASET_KINDS, load_dataset
from benchmark.loaders.errors import DatasetError, DatasetFileNotFoundError, LabelCSVError
from benchmark.loaders.layout import image_path
from benchmark.loaders.layout_writer import write_labels
from benchmark.loaders.lightning_pose import load_lightning_pose
from benchmark.loaders.lp_csv import LabelTable, read_lp_csv, write_lp_csv
from benchmark.loaders.mirror_mouse import load_mirror_fused
from benchmark.loaders.splits import SPLIT_VERSION, Split, make_split, split_datasets, split_for_dataset

__all__ = [
    "DATASET_KINDS",
    "DatasetError",
    "DatasetFileNotFoundError",
    "LabelCSVError",
    "LabelTable",
    "MultiViewDataset",
    "SPLIT_VERSION",
    "Split",
    "concat_datasets",
    "image_path",
    "load_dataset",
    "load_lightning_pose",
    "load_mirror_fused",
    "make_split",
    "read_bboxes",
    "read_lp_csv",
    "split_datasets",
    "split_for_dataset",
    "write_bboxes",
    "write_labels",
    "write_lp_csv",
]
