"""Run aniposelib's ``CameraGroup.triangulate_optim`` on points saved by this project.

Runs inside the venv of `scripts/peer-anipose.sh` (never this project's environment):

    python peer_anipose_driver.py IN.npz OUT.npz

IN.npz holds ``points`` (views, frames, keypoints, 2) in pixels (NaN: unseen), ``calibration`` (the Anipose
TOML's text, cameras in the points' view order), ``constraints`` and ``constraints_weak`` ((C, 2) keypoint
indices) and ``settings`` (JSON: keyword arguments of ``triangulate_optim``).
OUT.npz gets ``points3d`` (frames, keypoints, 3), ``dlt`` (aniposelib's ``triangulate``, the start)
and ``seconds`` (the optimisation's time).
"""

import json
import sys
import tempfile
import time

import numpy as np
from aniposelib.cameras import CameraGroup


def main() -> None:
    src, dst = sys.argv[1], sys.argv[2]
    data = np.load(src, allow_pickle=False)
    with tempfile.NamedTemporaryFile("w", suffix=".toml", delete=False) as handle:
        handle.write(str(data["calibration"]))
    group = CameraGroup.load(handle.name)
    points = np.asarray(data["points"], dtype=np.float64)
    n_cams, n_frames, n_joints, _ = points.shape
    dlt = group.triangulate(points.reshape(n_cams, -1, 2)).reshape(n_frames, n_joints, 3)
    start = time.perf_counter()
    fitted = group.triangulate_optim(
        points,
        constraints=data["constraints"].astype(int).tolist(),
        constraints_weak=data["constraints_weak"].astype(int).tolist(),
        **json.loads(str(data["settings"])),
    )
    seconds = time.perf_counter() - start
    np.savez(dst, points3d=fitted, dlt=dlt, seconds=seconds)


if __name__ == "__main__":
    main()
