"""The pretraining code's fingerprint: sha256 of the weights after 20 steps of profile=cpu's ViT on fixed corpora.

    python scripts/pretrain_fingerprint.py <checkout>      # e.g. a worktree of the old commit, then this one

Three runs: supervised single-view, supervised with half the steps multi-view, and MAE. Equal digests under two
checkouts mean a change of the pretraining code left what it makes unchanged, so a shipped backbone can be
re-keyed (`scripts/rekey_shipped_backbone.py`) instead of pretrained again.
"""

import hashlib
import sys
from pathlib import Path

ROOT = str(Path(sys.argv[1]).resolve())
sys.path.insert(0, ROOT)
import numpy as np  # noqa: E402
import torch  # noqa: E402

torch.set_num_threads(1)
import methods.networks.pretrain as mp  # noqa: E402
from methods.networks.backbones import BackboneSpec  # noqa: E402
from methods.networks.pretrain import Corpus, PretrainOptions, pretrain_backbone  # noqa: E402

assert mp.__file__.startswith(ROOT), f"{mp.__file__} is not under {ROOT}"
rng = np.random.default_rng(0)
corpora = [
    Corpus("a", rng.integers(0, 255, (24, 64, 96, 3), dtype=np.uint8), rng.uniform(0, 60, (24, 7, 2)), views=2),
    Corpus("b", rng.integers(0, 255, (36, 64, 64, 3), dtype=np.uint8), rng.uniform(0, 60, (36, 18, 2)), views=6),
]
spec = BackboneSpec.from_config(
    {
        "name": "vit_small_patch16_224.dino",
        "pretrained": False,
        "weights": None,
        "kwargs": {"embed_dim": 128, "depth": 4, "num_heads": 4, "patch_size": 8},
    }
)
for objective, frac in (("supervised", 0.0), ("supervised", 0.5), ("mae", 0.0)):
    opts = PretrainOptions(objective=objective, iterations=20, batch_size=12, multiview_fraction=frac)
    r = pretrain_backbone(spec, corpora, opts, seed=0)
    h = hashlib.sha256()
    for k in sorted(r.state_dict):
        h.update(k.encode() + r.state_dict[k].numpy().tobytes())
    print(objective, frac, h.hexdigest(), r.log[-1])
