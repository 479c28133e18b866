"""aniposelib's ``triangulate_optim`` on this project's inputs, run in its own venv (`scripts/peer-anipose.sh`).

aniposelib needs opencv-contrib-python, which cannot share an environment with this project's
opencv-python-headless, so the comparison crosses a process boundary: the points and the rig go to an
``.npz``, the driver (`scripts/peer_anipose_driver.py`) fits them with aniposelib's defaults, and the 3D
points come back. Used by the slow oracle test (tests/methods/postprocess/test_anipose_optim.py) and
`bench perf` (the ``anipose_peer`` case).
"""

from __future__ import annotations

import json
import subprocess
import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import tomli_w

from benchmark.compare_eks import REPO_ROOT, peer_venv
from methods.geometry import CameraRig
from methods.geometry.calibration import calibration_data

__all__ = ["PEER_SCRIPT", "peer_available", "peer_python", "run_peer_anipose"]

PEER_SCRIPT = REPO_ROOT / "scripts" / "peer-anipose.sh"


def peer_python() -> Path:
    """Where `scripts/peer-anipose.sh` keeps the venv's python (``PEER_ANIPOSE_VENV``, else the XDG cache)."""
    return peer_venv("peer-anipose", "PEER_ANIPOSE_VENV") / "bin" / "python"


def peer_available() -> bool:
    """Whether the venv is built (building it needs the package index: `scripts/peer-anipose.sh setup`)."""
    if not peer_python().is_file():
        return False
    done = subprocess.run([str(peer_python()), "-c", "import aniposelib"], capture_output=True)
    return done.returncode == 0


def run_peer_anipose(
    uv: np.ndarray,
    rig: CameraRig,
    constraints: Sequence[Sequence[int]] = (),
    constraints_weak: Sequence[Sequence[int]] = (),
    settings: dict | None = None,
) -> dict:
    """aniposelib's fit of ``uv (T, K, V, 2)`` (pixels, NaN unseen) through ``rig``, with ``settings``
    (``scale_smooth``, ``reproj_error_threshold``, ...; none: aniposelib's defaults) passed to it.

    Returns:
        ``{"points3d": (T, K, 3), "dlt": (T, K, 3), "seconds": float}`` (the optimisation's own time).

    Raises:
        RuntimeError: the driver failed (its stderr's last lines).
    """
    toml = tomli_w.dumps({k: v for k, v in calibration_data(rig).items() if k != "metadata"})
    with tempfile.TemporaryDirectory() as tmp:
        src, dst = Path(tmp) / "in.npz", Path(tmp) / "out.npz"
        np.savez(
            src,
            points=np.ascontiguousarray(np.transpose(uv, (2, 0, 1, 3))),
            calibration=np.array(toml),
            constraints=np.asarray(constraints, dtype=int).reshape(-1, 2),
            constraints_weak=np.asarray(constraints_weak, dtype=int).reshape(-1, 2),
            settings=np.array(json.dumps(settings or {})),
        )
        done = subprocess.run(["bash", str(PEER_SCRIPT), "run", str(src), str(dst)], capture_output=True, text=True)
        if done.returncode != 0:
            tail = "\n".join(done.stderr.strip().splitlines()[-5:])
            raise RuntimeError(f"{PEER_SCRIPT} run failed ({done.returncode}):\n{tail}")
        with np.load(dst) as out:
            return {"points3d": out["points3d"], "dlt": out["dlt"], "seconds": float(out["seconds"])}
