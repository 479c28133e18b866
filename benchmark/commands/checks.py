"""What a verb refuses in its composed config before it computes or writes anything.

The folder settings (`benchmark.core.path_settings`) and the ``dataset:`` section, against
`benchmark.loaders.dataset_config.DatasetSection`. Each refusal is one line naming the key (for the dataset,
the dataset too), which `bench` prints before exiting 2. A synthetic dataset's ``synthetic:`` section is
checked against its own schema when the dataset is made or read (`benchmark.synthetic.presets.parse_config`).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from benchmark.core.path_settings import FOLDER_KEYS, check_folder_settings
from benchmark.loaders.dataset_config import dataset_section

__all__ = ["check_composed"]


def check_composed(cfg: Any, folder_keys: Iterable[str] = FOLDER_KEYS) -> None:
    """Refuse a composed config's bad folder settings (``folder_keys`` it sets) and a bad ``dataset:``.

    Raises:
        FolderSettingError: a folder setting that names a file, a dangling link or a place that cannot be made.
        DatasetConfigError: an unknown dataset key, a value of the wrong type or out of range, an unknown kind.
    """
    check_folder_settings(cfg, folder_keys)
    if cfg.get("dataset") is not None:
        dataset_section(cfg.dataset)
