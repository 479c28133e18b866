"""Other tools' multi-camera sessions (SLEAP, DeepLabCut, DANNCE, Anipose) read into one `Session` and
written in the suite's layout. `bench convert` (`benchmark.commands.convert`) has the verb's page."""

from __future__ import annotations

from pathlib import Path

from benchmark.convert.dlc import DLC_SUFFIXES, read_dlc
from benchmark.convert.session import ConvertInputError, Session, rig_for_views
from benchmark.convert.sleap import SLEAP_SUFFIXES, read_sleap
from methods.geometry.calibration import read_calibration

__all__ = ["FORMATS", "ConvertInputError", "Session", "detect_format", "read_session"]

FORMATS = ("slp", "sleap_h5", "dlc", "dannce", "anipose")


def _h5_kind(path: Path) -> str:
    # lazy: h5py, only to tell .h5 formats apart; `bench smooth` imports this package without it
    import h5py

    try:
        with h5py.File(path, "r") as handle:
            keys = set(handle.keys())
    except OSError as err:
        raise ConvertInputError(f"{path}: not an HDF5 file h5py can open ({err})") from None
    if "tracks" in keys and "node_names" in keys:
        return "sleap_h5"
    if any(k.startswith("df") for k in keys):  # pandas' table key: DeepLabCut writes df_with_missing
        return "dlc"
    raise ConvertInputError(
        f"{path}: an HDF5 file that is neither a SLEAP analysis file nor a DeepLabCut table (keys {sorted(keys)})"
    )


def detect_format(path: Path) -> str:
    """The format of ``path`` from its suffix (and an ``.h5``'s keys); a folder from what it holds."""
    if path.is_file():
        suffix = path.suffix.lower()
        kinds = {".slp": "slp", ".mat": "dannce", ".csv": "dlc", ".toml": "anipose"}
        if suffix in kinds:
            return kinds[suffix]
        if suffix == ".h5":
            return _h5_kind(path)
        raise ConvertInputError(f"{path}: suffix {suffix!r} is none of .slp, .h5, .csv, .mat, .toml (or give format=)")
    if not path.is_dir():
        raise ConvertInputError(f"{path}: no such file or folder")
    for sub in sorted(p for p in path.iterdir() if p.is_dir()):
        for f in sorted(sub.iterdir()):
            if f.suffix.lower() == ".slp":
                return "slp"
            if f.suffix.lower() == ".h5" and f.is_file():
                return _h5_kind(f)
    files = [p for p in path.iterdir() if p.is_file() and p.suffix.lower() in DLC_SUFFIXES + SLEAP_SUFFIXES]
    if any(p.suffix.lower() == ".csv" for p in files) or any(_h5_kind(p) == "dlc" for p in files if p.suffix == ".h5"):
        return "dlc"
    raise ConvertInputError(
        f"{path}: a folder with neither camera sub-folders of .slp/.analysis.h5 files nor DeepLabCut files"
    )


def read_session(
    path: Path,
    fmt: str = "auto",
    *,
    views: list[str] | None = None,
    individual: str | None = None,
    calibration: Path | None = None,
    keypoints: list[str] | None = None,
    image_size: tuple[int, int] | None = None,
) -> Session:
    """Read any supported input into a `Session` (see the module docstring)."""
    if fmt not in ("auto",) + FORMATS:
        raise ConvertInputError(f"format={fmt}: not one of auto, {', '.join(FORMATS)}")
    if not path.exists():
        raise ConvertInputError(f"{path}: no such file or folder")
    fmt = detect_format(path) if fmt == "auto" else fmt
    if calibration is not None and not Path(calibration).is_file():
        raise ConvertInputError(f"calibration={calibration}: no such file")
    if fmt in ("slp", "sleap_h5"):
        return read_sleap(path, views, individual, calibration)
    if fmt == "dlc":
        session = read_dlc(path, views, individual)
        toml = calibration or (path / "calibration.toml" if path.is_dir() else None)
        if toml is not None and Path(toml).is_file():
            session.rig = rig_for_views(Path(toml), session.views)
        return session
    if fmt == "dannce":
        # lazy: the DANNCE reader brings scipy.io (~scipy), only for this format
        from benchmark.convert.dannce import read_dannce

        session = read_dannce(path, keypoints, image_size)
        return session.select_views(list(views), path) if views else session
    rig = rig_for_views(path, list(views)) if views else read_calibration(path)
    session = Session(name=path.stem, views=rig.names, keypoints=[], frames=[], rig=rig)
    session.taken.append(f"{len(rig)} cameras {rig.names}")
    return session
