"""`bench convert`: another tool's multi-camera session into the Lightning Pose multi-view layout.

    bench convert input=<file|folder> out_dir=<dir> [format=auto|slp|sleap_h5|dlc|dannce|anipose]
                  [views=[...]] [individual=<track>] [calibration=<toml>] [keypoints=[...]] [image_size=[W,H]]

Formats (``format=auto`` reads the suffix, and an ``.h5``'s contents):

- ``slp``: a SLEAP ``.slp`` (labels and predictions, read by sleap-io); a multi-camera file's recording
  session names the cameras and holds the rig. A folder of ``<camera>/<name>.slp`` beside a
  ``calibration.toml`` (sleap-anipose's layout) is one session.
- ``sleap_h5``: a SLEAP analysis ``.h5`` (one camera), or the same folder layout with ``.analysis.h5`` files.
- ``dlc``: DeepLabCut CSV or ``.h5``, single- or multi-animal (``individual=`` picks one), one file per camera
  in a folder (``views=`` names the cameras as they appear in the file names).
- ``dannce``: DANNCE's ``label3d_dannce.mat``: the rig converted exactly from MATLAB's convention, skew
  included, with the 2D and 3D labels.
- ``anipose``: an Anipose ``calibration.toml``, checked and written back.

The layout written is `benchmark.convert.session`'s; ``<out_dir>/predictions`` is `bench smooth`'s
``input_dir`` as it stands. docs/calibration.md says what each format stores.
"""

from __future__ import annotations

import time
from pathlib import Path

from omegaconf import DictConfig, OmegaConf

from benchmark.convert import FORMATS, read_session
from benchmark.convert.session import ConvertInputError, write_session


def _list(cfg: DictConfig, key: str) -> list | None:
    value = cfg.get(key)
    if value is None:
        return None
    if isinstance(value, str):
        return [value]
    return [v for v in OmegaConf.to_container(value)]


def main(cfg: DictConfig) -> None:
    """Entry point of `bench convert` (see the module docstring)."""
    start = time.perf_counter()
    for key in ("input", "out_dir"):
        if OmegaConf.is_missing(cfg, key) or cfg.get(key) is None:
            raise ConvertInputError(
                f"{key}=... is required (formats: {', '.join(FORMATS)}; see `bench convert --help`)"
            )
    size = _list(cfg, "image_size")
    if size is not None and (len(size) != 2 or not all(isinstance(s, int) and s > 0 for s in size)):
        raise ConvertInputError(f"image_size={size}: two positive integers [W, H]")
    source = Path(str(cfg.input)).expanduser()
    session = read_session(
        source,
        str(cfg.format),
        views=[str(v) for v in _list(cfg, "views") or []] or None,
        individual=None if cfg.get("individual") is None else str(cfg.individual),
        calibration=None if cfg.get("calibration") is None else Path(str(cfg.calibration)).expanduser(),
        keypoints=[str(k) for k in _list(cfg, "keypoints") or []] or None,
        image_size=tuple(size) if size else None,
    )
    out = Path(str(cfg.out_dir)).expanduser()
    written = [str(p.relative_to(out)) for p in write_session(session, out, source, bool(cfg.get("overwrite", False)))]
    print(
        f"bench convert: {source} -> {cfg.out_dir}: {len(session.views)} views, {len(session.frames)} frames, "
        f"{len(session.keypoints)} keypoints, {len(session.members)} member(s), {time.perf_counter() - start:.2f} s"
    )
    for line in session.taken:
        print(f"  took: {line}")
    for line in session.dropped:
        print(f"  dropped: {line}")
    print(f"  wrote {len(written)} files: " + ", ".join(written[:8]) + (" ..." if len(written) > 8 else ""))
