"""Fig. 3f's ordering re-measured with Anipose's own fit (issue 35): the nonlinear EKS against Anipose's
triangulation (and the pairwise median and the ensemble median) on the network-like synthetic ensembles of
`benchmark.synthetic.ensembles.CASES` (the four accuracy cases, 3 seeds each; 600 frames, 8 keypoints,
3 members, occlusions, outliers and swaps), scored against the known 2D and 3D truth.

    python scripts/anipose_vs_eks.py [out_dir=docs/results/anipose_vs_eks]

Writes ``scores.csv`` (one row per case, seed and method) and ``paired.csv`` (nonlinear EKS - Anipose and
Anipose - pairwise, per metric: mean over the 12 case-seeds, 95% t interval). These are synthetic ensembles
with known truth, not network members: the `eks` ablation's Anipose row uses the same post-processor.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import scipy.stats

from benchmark.core.config import compose
from benchmark.smooth import run_postprocessor
from benchmark.synthetic.ensembles import CASES, network_like_case, scores

METHODS = {
    "ensemble median": ["postprocess=ensemble_median"],
    "triangulation (pairwise median)": ["postprocess=triangulate"],
    "Anipose": ["postprocess=anipose"],
    "nonlinear EKS": ["postprocess=eks_nonlinear", "postprocess.inflate=false"],
    "nonlinear EKS + inflation": ["postprocess=eks_nonlinear", "postprocess.inflate=true"],
}
PAIRS = [
    ("nonlinear EKS", "Anipose"),
    ("nonlinear EKS + inflation", "Anipose"),
    ("Anipose", "triangulation (pairwise median)"),
]
SEED_OFFSETS = (0, 100, 200)


def main(argv: list[str]) -> None:
    out = Path(dict(a.split("=", 1) for a in argv).get("out_dir", "docs/results/anipose_vs_eks"))
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for case, (_, _, case_seed, role) in CASES.items():
        if role == "speed":
            continue
        for offset in SEED_OFFSETS:
            truth, ens = network_like_case(case, seed=case_seed + offset)
            for label, overrides in METHODS.items():
                pp = compose("smooth", overrides).postprocess
                start = time.perf_counter()
                result = run_postprocessor(pp, ens.preds, ens.likelihood, truth.rig)
                seconds = time.perf_counter() - start
                row = {"case": case, "seed": case_seed + offset, "method": label, "seconds": seconds}
                row.update(scores(result.mean, None, truth))
                if result.points3d is not None:
                    row["error_3d"] = float(np.nanmean(np.linalg.norm(result.points3d - truth.points3d, axis=-1)))
                rows.append(row)
                print(f"{case} seed {row['seed']} {label}: {row['error']:.3f} px ({seconds:.1f} s)", flush=True)
    table = pd.DataFrame(rows)
    table.to_csv(out / "scores.csv", index=False)
    paired = []
    for a, b in PAIRS:
        for metric in ("error", "error_visible", "error_occluded", "p99", "error_3d"):
            wide = table.pivot_table(index=["case", "seed"], columns="method", values=metric)
            if a not in wide or b not in wide:
                continue
            diff = (wide[a] - wide[b]).dropna()
            half = scipy.stats.t.ppf(0.975, len(diff) - 1) * diff.std(ddof=1) / np.sqrt(len(diff))
            paired.append(
                {
                    "a": a,
                    "b": b,
                    "metric": metric,
                    "n": len(diff),
                    "mean_a": wide[a].mean(),
                    "mean_b": wide[b].mean(),
                    "diff": diff.mean(),
                    "ci95_low": diff.mean() - half,
                    "ci95_high": diff.mean() + half,
                    "a_better_in": int((diff < 0).sum()),
                }
            )
    pd.DataFrame(paired).to_csv(out / "paired.csv", index=False)
    print(pd.DataFrame(paired).to_string(index=False))


if __name__ == "__main__":
    main(sys.argv[1:])
