"""Anipose's fit on the `eks` ablation's trained ensemble at several smoothness scales and reprojection
thresholds (issue 35): video error (px) against the renderer's truth, beside the ensemble and pairwise medians.

    python scripts/anipose_smoothing_scan.py [RUN_PARENT] > docs/results/eks@leave_target_out/anipose_smoothing_scan.txt

RUN_PARENT holds the members' run folders (``seed*``, each with ``predictions/video_<video>_<view>.csv``);
the dataset is ``datasets/synth-fly`` (its calibration and video ground truth).
"""

import sys
from pathlib import Path

import numpy as np

import methods.postprocess as pp
from benchmark.loaders.predictions import load_ensemble
from methods.geometry import RigArrays, project_points
from methods.geometry.calibration import read_calibration
from methods.postprocess.anipose import fit_anipose

RUNS = "results/networks/synth-fly/mvt_pp/vit_small_patch16_224.dino-pretrain-supervised-leave-target-out/n200"
VIEWS = ["Cam-A", "Cam-B", "Cam-C", "Cam-D", "Cam-E", "Cam-F"]


def main() -> None:
    base = Path(sys.argv[1] if len(sys.argv) > 1 else RUNS)
    rig = read_calibration("datasets/synth-fly/calibration.toml").subset(VIEWS)
    cams = RigArrays.from_rig(rig)
    for video in ("video0", "video1"):
        runs = sorted(s for s in base.iterdir() if s.name.startswith("seed"))
        members = {s.name: {v: s / "predictions" / f"video_{video}_{v}.csv" for v in VIEWS} for s in runs}
        preds, like, _, _ = load_ensemble(members, VIEWS)
        uv = np.load(f"datasets/synth-fly/ground_truth/videos/{video}.npz")["uv"]  # (T, V, K, 2)
        stats = pp.ensemble_stats(preds, like)
        median = np.swapaxes(stats.median, 1, 2)
        out = {"median": np.nanmean(np.linalg.norm(stats.median - uv, axis=-1))}
        out["pairwise"] = np.nanmean(
            np.linalg.norm(pp.pairwise_triangulation(preds, like, rig, stats).mean - uv, axis=-1)
        )
        for scale in (0.0, 0.5, 1.0, 4.0):
            for threshold in (15.0, 2.0):
                points, _ = fit_anipose(median, rig, scale_smooth=scale, reproj_error_threshold=threshold)
                reproj = np.swapaxes(np.asarray(project_points(points, cams)), 1, 2)
                out[f"anipose s={scale} t={threshold}"] = np.nanmean(np.linalg.norm(reproj - uv, axis=-1))
        print(video, {k: round(float(v), 3) for k, v in out.items()})


if __name__ == "__main__":
    main()
