"""Run the published EKS package's multi-view smoother on a folder of prediction CSVs.

Runs inside the venv of `scripts/peer-eks.sh` (never this project's environment):

    python peer_eks_driver.py IN_DIR OUT_DIR --views top bot [--calibration rig.toml] [--no-inflate]

IN_DIR holds one Lightning Pose CSV per (member, view), the view a ``.``-delimited token of the name
(``m0.top.csv``). Without ``--calibration`` the package's linear (PCA) multi-camera EKS runs; with it,
its nonlinear EKS through the calibrated projection. The package writes
``OUT_DIR/multicam_<view>_results.csv``; the chosen s per keypoint goes to ``OUT_DIR/peer_s.json``.
"""

import argparse
import json
import os
import re
import time


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("input_dir")
    parser.add_argument("out_dir")
    parser.add_argument("--views", nargs="+", required=True)
    parser.add_argument("--calibration", default=None)
    parser.add_argument("--no-inflate", action="store_true")
    args = parser.parse_args()
    start = time.perf_counter()
    # timed: the package's import counts in the seconds this driver reports (`start` above)
    from eks.multicam_smoother import fit_eks_multicam

    files = sorted(f for f in os.listdir(args.input_dir) if f.endswith(".csv"))
    source = {
        v: [os.path.join(args.input_dir, f) for f in files if v in re.split(r"[._-]", f[:-4])] for v in args.views
    }
    _, s, _, bodyparts, _ = fit_eks_multicam(
        input_source=source,
        save_dir=args.out_dir,
        camera_names=args.views,
        inflate_vars=not args.no_inflate,
        calibration=args.calibration,
    )
    with open(os.path.join(args.out_dir, "peer_s.json"), "w") as fh:
        json.dump(
            {"s": [float(v) for v in s], "keypoints": list(bodyparts), "seconds": time.perf_counter() - start}, fh
        )


if __name__ == "__main__":
    main()
