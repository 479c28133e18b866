"""`bench pretrain`: make the profile's small backbone pretrained, once, and cache it by what made it.

    bench pretrain [profile=cpu] [backbone=...] [dataset=<target>] [pretrain.objective=supervised|mae]
                   [pretrain.leave_out_target=true|false] [pretrain.datasets=[...]] [pretrain.ship=true]

Writes ``backbone.safetensors`` and its ``provenance.json`` (the corpus's presets and seeds, whether labels
were used, how many labeled instants and views) under ``<pretrain.cache_dir>/<backbone>-<objective>-<key>/``;
the same request reuses it. The arms, the corpus and the key: `benchmark.network_run.pretrain`.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from benchmark.network_run.pretrain import (
    BENCH_PRETRAIN,
    PROVENANCE_FILE,
    PretrainRequest,
    ensure_pretrained,
)


def main(cfg: Any) -> Path:
    """Entry point of `bench pretrain` (composed from ``benchmark/conf/train.yaml``)."""
    weights = ensure_pretrained(PretrainRequest.from_config(cfg))
    provenance = json.loads((weights.parent / PROVENANCE_FILE).read_text())
    print(
        f"[bench pretrain] {weights} ({provenance['objective']}, {provenance['train']['n_parameters']} parameters, "
        f"{sum(c['images'] for c in provenance['corpora'])} corpus images); use it with "
        f"backbone.weights={BENCH_PRETRAIN} (profile=cpu's default)"
    )
    return weights
