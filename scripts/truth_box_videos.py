"""A cropped synthetic dataset's test videos through truth boxes instead of the detector's: what the detector
costs the top-down video error, apart from the crop network (README, synth-chickadee).

    python scripts/truth_box_videos.py [--dataset synth-chickadee] [--profile cpu] [--detector] [--rig] svt mvt ...

For every finished run ``results/networks/<dataset>/<method>/*/n200/seed<s>`` (seeds 0-2) each video frame is
cut at boxes built by the labeled crops' own rule (the dataset's crop margin and least side) around the
renderer's true in-frame keypoints, predicted, mapped back to full-frame pixels and scored against the truth
beside the in-box mean pose (`benchmark.network_run.scoring.video_entries`). ``--detector`` also prints
the detector's own keypoint error on the videos. ``--rig`` also predicts every run's videos through the
detector's boxes at each ``detector.rig`` mode (`benchmark.network_run.topdown.predict_dataset_videos`, the
run's own code path; the other box settings as configured), so the modes are compared on the same runs.
Nothing is written outside a temporary folder.
"""

import argparse
import glob
import tempfile
from pathlib import Path

import numpy as np
import torch
from omegaconf import OmegaConf

from benchmark.core.config import compose
from benchmark.core.run_layout import RunFolder
from benchmark.evaluation.entries import floor_summary, video_truth_path
from benchmark.loaders.predictions import write_predictions
from benchmark.loaders.splits import split_datasets
from benchmark.network_run.scoring import video_entries
from benchmark.network_run.shared import load_or_make_dataset, mean_pose_of, split_for_run
from benchmark.network_run.spec import RunSpec
from benchmark.network_run.topdown import (
    RIG_MODES,
    box_rule,
    predict_dataset_videos,
    train_or_reuse_detector,
    write_video_boxes,
)
from methods.contracts import crop_to_full
from methods.networks import load_module, predict_videos
from methods.networks.predict import predict_batches
from methods.networks.topdown import iter_crop_batches, keypoint_boxes, smooth_boxes
from methods.video import video_frame_hw


def scored(ds, method: str, seed: int, mean, run_dir: str, what: str) -> None:
    """Print the video error of the predictions in ``run_dir/predictions`` beside the in-box mean pose."""
    summary = {"run_dir": run_dir, "n_train": 200}
    _, p, truth, floor = video_entries(RunSpec(method, seed, 200, ()), ds, summary, mean)
    err = float(np.nanmean(np.linalg.norm(p - truth, axis=-1)))
    base = float(np.nanmean(np.linalg.norm(floor - truth, axis=-1)))
    slopes = list(floor_summary(p, truth, floor, ds.view_names)["pose_slope"].values())
    print(
        f"{method} seed {seed}: {what} {err:.2f} px, in-box mean pose {base:.2f} px "
        f"({err / base:.3f}x), slopes {min(slopes):.2f}-{max(slopes):.2f}",
        flush=True,
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("methods", nargs="*", default=["svt", "mvt"])
    parser.add_argument("--dataset", default="synth-chickadee")
    parser.add_argument("--profile", default="cpu")
    parser.add_argument("--detector", action="store_true", help="also score the detector's keypoints on the videos")
    parser.add_argument("--rig", action="store_true", help="also score the detector's boxes at each detector.rig")
    args = parser.parse_args()
    torch.set_num_threads(2)
    cfg = compose("train", [f"dataset={args.dataset}", f"profile={args.profile}"])
    ds = load_or_make_dataset(cfg.dataset)
    if ds.bboxes is None or not ds.videos:
        raise SystemExit(f"dataset {ds.name!r} is not cropped or has no videos: there is no detector to leave out")
    margin, min_size = box_rule(cfg.dataset, {"margin": None, "min_size": None})
    crop_hw = tuple(int(s) for s in ds.image_hw[0, 0])
    truth_boxes, truths = {}, {}
    for session, views in sorted(ds.videos.items()):
        with np.load(video_truth_path(ds.root, session)) as gt:
            uv, in_frame = np.asarray(gt["uv"], float), np.asarray(gt["in_frame"], bool)
        truths[session] = (uv, in_frame)
        raw = keypoint_boxes(np.where(in_frame[..., None], uv, np.nan), margin=margin, min_size=min_size)
        truth_boxes[session] = smooth_boxes(raw, video_frame_hw([views[v] for v in ds.view_names]), window=1)
    sides = np.concatenate([b[..., 2].ravel() for b in truth_boxes.values()])
    print(f"truth boxes: margin {margin}, least side {min_size} px, median side {np.median(sides):.1f} px", flush=True)
    if args.detector:
        detector = load_module(train_or_reuse_detector(cfg, ds))
        errors = []
        for session, views in sorted(ds.videos.items()):
            found = predict_videos(detector, [views[v] for v in ds.view_names], batch_size=32)
            uv, in_frame = truths[session]
            t = min(len(found.xy), len(uv))
            errors.append(np.linalg.norm(found.xy[:t] - uv[:t], axis=-1)[in_frame[:t]])
        e = np.concatenate(errors)
        print(f"detector keypoints on the videos: mean {np.nanmean(e):.2f} px, median {np.nanmedian(e):.2f} px")
    for method in args.methods:
        for seed in (0, 1, 2):
            runs = glob.glob(f"{cfg.results_dir}/networks/{ds.name}/{method}/*/n200/seed{seed}-*/best.ckpt")
            if not runs:
                continue
            module = load_module(Path(runs[0]))
            mean = mean_pose_of(split_datasets(ds, split_for_run(ds, cfg, seed, 200))[0])

            for mode in RIG_MODES if args.rig else ():
                with tempfile.TemporaryDirectory() as tmp:
                    RunFolder(tmp).predictions.mkdir()
                    moded = OmegaConf.merge(cfg, {"detector": {"rig": mode}})
                    info = predict_dataset_videos(moded, ds, module, RunFolder(tmp), batch_size=32)
                    cover = info.get("video_box_coverage", {})
                    scored(
                        ds,
                        method,
                        seed,
                        mean,
                        tmp,
                        f"detector boxes, rig {mode} (coverage {cover.get('frames', float('nan')):.2f}):",
                    )
            with tempfile.TemporaryDirectory() as tmp:
                folder = RunFolder(tmp)
                folder.predictions.mkdir()
                for session, views in sorted(ds.videos.items()):
                    boxes = truth_boxes[session]
                    paths = [views[v] for v in ds.view_names]
                    batches = iter_crop_batches(paths, boxes, crop_hw, module.network_spec.image_size, 32)
                    pred = predict_batches(module, batches)
                    xy = crop_to_full(pred.xy, boxes[: len(pred.xy), :, None, :], crop_hw)
                    names = [str(t) for t in range(len(xy))]
                    for v, view in enumerate(ds.view_names):
                        write_video_boxes(folder.video_boxes(session, view), boxes[: len(xy), v])
                        out = folder.video_prediction(session, view)
                        write_predictions(out, names, ds.keypoint_names, xy[:, v], pred.confidence[:, v])
                scored(ds, method, seed, mean, tmp, "truth boxes")


if __name__ == "__main__":
    main()
