"""Dataset readers and writers (Lightning Pose multiview layout, fused mirror frames) and seeded splits.

Entry points: `load_dataset(cfg)` for a dataset config, `load_lightning_pose(root)` for a folder,
`read_lp_csv` / `write_lp_csv` for one CSV, `write_labels` for the layout's label files, and
`split_for_dataset` / `make_split` for the train / val / test frame lists.
"""

from benchmark.loaders.dataset import DATASET_KINDS, MultiViewDataset, concat_datasets, load_dataset
from benchmark.loaders.errors import DatasetError, DatasetFileNotFoundError, LabelCSVError
from benchmark.loaders.layout import image_path, write_bboxes, write_labels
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
    "read_lp_csv",
    "split_datasets",
    "split_for_dataset",
    "write_bboxes",
    "write_labels",
    "write_lp_csv",
]
