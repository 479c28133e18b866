"""Re-key a shipped backbone after a change of the pretraining code that does not change what it makes.

    python scripts/rekey_shipped_backbone.py <overrides...> --verified "<what showed the weights are the same>"

A shipped folder (`benchmark/pretrained/<backbone>-<objective>-<key>/`) is found by its key, and the key hashes
the pretraining code (`benchmark.network_run.pretrain`). A refactor that leaves every weight the same (shown
by pretraining a few steps under both codes and comparing the tensors) would otherwise make the suite pretrain
again for an hour on CPU. This renames the folder to the key the current code asks for, rewrites the key in
the weights file's metadata (the tensors are copied unchanged) and in ``provenance.json``, and records the
re-keying there (``rekeyed``, newest last). It refuses when any part of the request other than the code differs
(the corpus, the schedule, the backbone): those change the weights, and only a new pretraining answers them.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from safetensors import safe_open  # noqa: E402
from safetensors.torch import load_file, save_file  # noqa: E402

from benchmark.core.config import compose  # noqa: E402
from benchmark.network_run.pretrain import (  # noqa: E402
    PROVENANCE_FILE,
    SHIPPED_DIR,
    WEIGHTS_FILE,
    PretrainRequest,
    pretrained_dir,
    read_provenance,
    request_digests,
    request_of,
)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("overrides", nargs="*", default=["profile=cpu", "dataset=synth-fly"])
    parser.add_argument("--verified", required=True, help="how the weights were shown to be unchanged")
    args = parser.parse_args()
    req = PretrainRequest.from_config(compose("train", list(args.overrides)))
    request = request_of(req)
    target = SHIPPED_DIR / pretrained_dir(req, request).name
    if (target / WEIGHTS_FILE).is_file():
        print(f"{target}: already shipped under the key this code asks for")
        return 0
    asked = request_digests(request)
    prefix = target.name.rsplit("-", 1)[0]
    for folder in sorted(SHIPPED_DIR.glob(f"{prefix}-*")):
        provenance = read_provenance(folder / WEIGHTS_FILE) or {}
        had = provenance.get("request_digests") or {}
        differs = sorted(k for k in asked if had.get(k) != asked[k])
        if (provenance.get("corpus") or {}).get("datasets") != request["pretrain"]["datasets"]:
            continue
        if differs != ["code"]:
            print(f"{folder}: differs in {differs}; only a change of the code alone can be re-keyed", file=sys.stderr)
            return 2
        sha = subprocess.run(["git", "rev-parse", "HEAD"], cwd=ROOT, capture_output=True, text=True).stdout.strip()
        record = {
            "from_key": provenance["key"],
            "to_key": target.name.rsplit("-", 1)[1],
            "at_git_sha": sha,
            "parts_that_differ": differs,
            "verified": args.verified,
        }
        earlier = provenance.get("rekeyed") or []
        provenance["rekeyed"] = (earlier if isinstance(earlier, list) else [earlier]) + [record]
        provenance.update(key=record["to_key"], request_digests=asked, code=request["code"])
        tensors = load_file(str(folder / WEIGHTS_FILE))
        with safe_open(str(folder / WEIGHTS_FILE), "pt") as f:
            metadata = dict(f.metadata() or {})
        metadata["key"] = record["to_key"]
        folder.rename(target)
        save_file(tensors, str(target / WEIGHTS_FILE), metadata=metadata)
        (target / PROVENANCE_FILE).write_text(json.dumps(provenance, indent=2))
        print(f"re-keyed {folder.name} -> {target.name}")
        return 0
    print(f"no shipped folder of {prefix} with corpus {request['pretrain']['datasets']}", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
