"""Write any `MultiViewDataset` out as a Lightning Pose multiview layout.

The main use: turning fused mirror frames (the Treadmill Mouse data as published) into the
separate-views layout the ``mouse`` config reads::

    python -m benchmark.loaders.export --mirror-split-y 168 SRC_FOLDER datasets/mouse

Images are cut per view and written as ``labeled-data/<session>_<view>/<frame>.png``; the
session is the frame's folder (``labeled-data/<session>/img.png``), or ``session0``. Labels,
crop boxes and 3D ground truth go through `write_labels`. Everything is written to a temporary
folder beside the target and moved into place at the end (`methods.fsutil.atomic_dir`), so a failure
leaves nothing behind.
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path, PurePosixPath

import cv2

from benchmark.loaders.dataset import MultiViewDataset
from benchmark.loaders.layout import image_path
from benchmark.loaders.layout_writer import write_labels
from benchmark.loaders.lp_csv import LabelTable
from benchmark.loaders.mirror_mouse import load_mirror_fused
from methods.fsutil import atomic_dir

__all__ = ["export_layout"]


def _rel_paths(ds: MultiViewDataset, default_session: str) -> list[list[str]]:
    out = []
    for fid, session in zip(ds.frame_ids, ds.sessions):
        parts = PurePosixPath(fid).parts
        sess = session or (parts[-2] if len(parts) >= 3 else default_session)
        name = PurePosixPath(parts[-1]).with_suffix(".png").name
        out.append([image_path(sess, v, name) for v in ds.view_names])
    return out


def _write_rows(ds: MultiViewDataset, tmp: Path, default_session: str):
    rel = _rel_paths(ds, default_session)
    for i, row in enumerate(rel):
        for img, target in zip(ds.load_images(i), row):
            path = tmp / target
            path.parent.mkdir(parents=True, exist_ok=True)
            if not cv2.imwrite(str(path), cv2.cvtColor(img, cv2.COLOR_RGB2BGR)):
                raise OSError(f"{path}: cv2.imwrite failed")
    tables = [
        LabelTable(
            index=[r[v] for r in rel],
            keypoints=ds.keypoint_names,
            xy=ds.labels[:, v],
            visible=None if ds.visible is None else ds.visible[:, v],
        )
        for v in range(len(ds.view_names))
    ]
    boxes = None if ds.bboxes is None else [ds.bboxes[:, v] for v in range(len(ds.view_names))]
    return tables, boxes


def export_layout(ds: MultiViewDataset, dst: str | Path, *, session: str = "session0") -> Path:
    """Write ``ds`` (and ``ds.test`` as ``_new`` files) as a Lightning Pose layout at ``dst``.

    Args:
        ds: any multi-view dataset (e.g. from `load_mirror_fused`).
        dst: target folder; must not exist yet.
        session: session name for frames whose path names none.

    Returns:
        ``dst``. Calibration files are copied when the source root has them; videos are not
        written (fused videos would need cutting per view, which distillation does on the fly).
    """
    dst = Path(dst)
    if dst.exists():
        raise FileExistsError(f"{dst}: already exists; export writes a new folder")
    with atomic_dir(dst) as tmp:
        tables, boxes = _write_rows(ds, tmp, session)
        new_tables = new_boxes = None
        if ds.test is not None:
            new_tables, new_boxes = _write_rows(ds.test, tmp, session)
        write_labels(
            tmp,
            ds.view_names,
            tables,
            new_tables=new_tables,
            bboxes=boxes,
            bboxes_new=new_boxes,
            points3d=ds.points3d,
            points3d_new=None if ds.test is None else ds.test.points3d,
        )
        for name in ("calibration.toml", "calibrations"):
            src = ds.root / name
            if src.is_file():
                shutil.copy2(src, tmp / name)
            elif src.is_dir():
                shutil.copytree(src, tmp / name)
    return dst


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("src", help="fused mirror dataset folder (CollectedData.csv + labeled-data/)")
    parser.add_argument("dst", help="new Lightning Pose multiview layout folder")
    parser.add_argument("--mirror-split-y", type=int, default=168, help="row of the mirror line")
    parser.add_argument("--views", nargs="+", default=["top", "bot"])
    parser.add_argument("--drop-prefix", default="obs")
    args = parser.parse_args(argv)
    ds = load_mirror_fused(
        args.src, {"split_y": args.mirror_split_y, "views": args.views, "drop_prefix": args.drop_prefix}
    )
    out = export_layout(ds, args.dst)
    print(f"wrote {len(ds)} frames (+{0 if ds.test is None else len(ds.test)} test) x {ds.view_names} to {out}")


if __name__ == "__main__":
    main()
