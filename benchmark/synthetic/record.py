"""The check that a synthetic dataset on disk is the one asked for.

`check_synthetic_dataset` compares the generation record a synthetic dataset keeps (``dataset_summary.json``:
the parsed config and the seed, `synthetic_record`) with the requested config, and refuses a mismatch naming
both sides' differing keys.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

from benchmark.loaders.errors import DatasetError
from benchmark.synthetic.presets import parse_config

__all__ = ["DatasetMismatchError", "check_synthetic_dataset", "synthetic_record"]


class DatasetMismatchError(DatasetError):
    """The dataset on disk was generated with another config than the one asked for."""


def synthetic_record(dataset_cfg: Any, seed: int) -> dict:
    """The generation record a synthetic dataset of this config and seed would keep (JSON-normalised)."""
    record = {"config": dataclasses.asdict(parse_config(dataset_cfg)), "seed": int(seed)}
    record["config"].pop("name", None)  # the name is the folder's, not the data's
    return json.loads(json.dumps(record, default=list))


def _flat(node: Any, prefix: str = "") -> dict[str, Any]:
    if isinstance(node, dict):
        out = {}
        for key, value in node.items():
            out.update(_flat(value, f"{prefix}{key}."))
        return out
    return {prefix[:-1]: node}


def check_synthetic_dataset(dataset_cfg: Any, root: str | Path, seed: int) -> None:
    """Refuse a synthetic dataset at ``root`` whose recorded generation differs from ``dataset_cfg``/``seed``.

    Raises:
        DatasetMismatchError: one line naming the folder, each differing key with the recorded and the
            requested value, and the ways out.
    """
    root = Path(root)
    path = root / "dataset_summary.json"
    name = str(dataset_cfg.get("name"))
    way_out = f"use another data_root=, or regenerate it: bench data make dataset={name} --force"
    if not path.is_file():
        raise DatasetMismatchError(f"{root}: no dataset_summary.json, so not a dataset this suite generated; {way_out}")
    try:
        saved = json.loads(path.read_text())
        recorded = {"config": dict(saved["config"]), "seed": int(saved["seed"])}
    except (ValueError, KeyError, TypeError) as err:
        raise DatasetMismatchError(f"{path}: unreadable generation record ({err}); {way_out}") from None
    recorded["config"].pop("name", None)
    asked = synthetic_record(dataset_cfg, seed)
    recorded = json.loads(json.dumps(recorded, default=list))
    have = {**_flat(recorded["config"]), "seed": recorded["seed"]}
    want = {**_flat(asked["config"]), "seed": asked["seed"]}
    differ = sorted(k for k in set(have) | set(want) if have.get(k) != want.get(k))
    if differ == ["seed"]:  # the same data at another generation seed: say how to ask for what is there
        way_out = (
            f"add dataset.synthetic.seed={have['seed']} to use the dataset on disk, or use another data_root=, "
            f"or regenerate it: bench data make dataset={name} dataset.synthetic.seed={want['seed']} --force"
        )
    if differ:
        shown = ", ".join(f"{k}: on disk {have.get(k)!r}, asked {want.get(k)!r}" for k in differ[:8])
        more = f" (+{len(differ) - 8} more)" if len(differ) > 8 else ""
        raise DatasetMismatchError(
            f"{root}: dataset {name!r} differs from the config asked for: {shown}{more}; {way_out}"
        )
