"""SLEAP sessions through sleap-io: a multi-camera ``.slp`` (its recording session names the cameras and holds
the rig), a single-camera ``.slp`` or analysis ``.h5``, and sleap-anipose's folder (``<camera>/<name>.slp`` or
``<camera>/<name>.analysis.h5`` beside a ``calibration.toml``).

User instances become labels and predicted instances a member's predictions (likelihood: the point's score).
One individual is taken: ``individual=<track name>``, or the only track (or untracked instances, one per
frame). Points are taken as SLEAP stores them, in pixels; sleap-anipose triangulates them through OpenCV's
model unshifted, and so does the suite. A camera of the session's rig keeps SLEAP's matrix, distortion,
Rodrigues vector and translation as they are (both are world-to-camera, OpenCV's convention).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import sleap_io

from benchmark.convert.session import ConvertInputError, Session, ViewTable, rig_for_views
from methods.geometry import Camera, CameraRig

__all__ = ["SLEAP_SUFFIXES", "load_labels", "read_sleap", "rig_from_session", "write_smoothed_slp"]

SLEAP_SUFFIXES = (".slp", ".h5")


def load_labels(path: Path):
    """A ``.slp`` or SLEAP analysis ``.h5`` as sleap-io ``Labels``; an unreadable file is one line naming it."""
    try:
        if path.suffix.lower() == ".slp":
            return sleap_io.load_slp(str(path), open_videos=False)
        return sleap_io.load_analysis_h5(str(path))
    except FileNotFoundError:
        raise ConvertInputError(f"{path}: no such file") from None
    except Exception as err:  # h5py, sleap-io and json raise many kinds on a damaged file
        kind = "SLEAP .slp" if path.suffix.lower() == ".slp" else "SLEAP analysis .h5"
        reason = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise ConvertInputError(f"{path}: not a {kind} file sleap-io can read ({reason})") from None


def rig_from_session(recording, views: Sequence[str]) -> CameraRig:
    """The rig of a sleap-io ``RecordingSession``'s camera group, in ``views`` order."""
    cameras = {}
    for cam in recording.camera_group.cameras:
        cameras[cam.name] = Camera(
            name=cam.name,
            size=tuple(int(s) for s in cam.size),
            matrix=np.asarray(cam.matrix, dtype=np.float64),
            dist=np.asarray(cam.dist, dtype=np.float64).ravel(),
            rvec=np.asarray(cam.rvec, dtype=np.float64).ravel(),
            tvec=np.asarray(cam.tvec, dtype=np.float64).ravel(),
        )
    return CameraRig(tuple(cameras[v] for v in views), {"source": "sleap-io camera group"})


def _video_file(filename: str, near: Path) -> Path | None:
    """A video named by another machine's path, found by its file name beside the input (or in videos/)."""
    name = Path(str(filename).replace("\\", "/")).name
    for folder in (near, near / "videos", near.parent / "videos"):
        if (folder / name).is_file():
            return folder / name
    return None


def _pick_track(labels, individual: str | None, path: Path):
    names = [t.name for t in labels.tracks]
    if individual is not None:
        if individual not in names:
            raise ConvertInputError(f"{path}: individual={individual!r} is not a track; its tracks are {names}")
        return individual
    if len(names) > 1:
        raise ConvertInputError(f"{path}: {len(names)} tracks {names}; pick one with individual=<name>")
    return names[0] if names else None


def _points(instances, track: str | None, keypoints: list[str], where: str, path: Path):
    """The instance of ``track`` among ``instances`` as ``(K, 2)`` points and ``(K,)`` scores, or None."""
    if track is not None:
        chosen = [i for i in instances if i.track is not None and i.track.name == track]
    else:
        chosen = list(instances)
    if not chosen:
        return None
    if len(chosen) > 1:
        raise ConvertInputError(
            f"{path}: {where}: {len(chosen)} instances of {track or 'an untracked animal'}; "
            "give the tracks names and pick one with individual=<name>"
        )
    inst = chosen[0]
    names = list(inst.skeleton.node_names)
    order = [names.index(k) for k in keypoints]
    has_scores = hasattr(inst, "score")
    values = inst.numpy(scores=True) if has_scores else inst.numpy()
    xy = np.asarray(values[order, :2], dtype=np.float64)
    score = np.asarray(values[order, 2], dtype=np.float64) if has_scores else None
    return xy, score


def _tables(labels, video_by_view: dict, track, keypoints: list[str], path: Path) -> tuple[dict, dict]:
    """The chosen track's user and predicted points of one ``Labels``: ``{(view, frame): (xy, scores)}`` each."""
    # lazy: a sleap_io name loads its model classes and h5py; `bench smooth` runs without
    from sleap_io import PredictedInstance

    user: dict[tuple[str, int], tuple] = {}
    pred: dict[tuple[str, int], tuple] = {}
    for lf in labels.labeled_frames:
        view = video_by_view.get(id(lf.video))
        if view is None:
            continue
        where = f"video {Path(str(lf.video.filename)).name} frame {lf.frame_idx}"
        users = [i for i in lf.instances if not isinstance(i, PredictedInstance)]
        preds = [i for i in lf.instances if isinstance(i, PredictedInstance)]
        got = _points(users, track, keypoints, where, path)
        if got is not None:
            user[(view, int(lf.frame_idx))] = got
        got = _points(preds, track, keypoints, where, path)
        if got is not None:
            pred[(view, int(lf.frame_idx))] = got
    return user, pred


def _assemble(
    name: str,
    views: list[str],
    keypoints: list[str],
    user: dict,
    pred: dict,
    *,
    member: str,
    path: Path,
) -> Session:
    """The `Session` of the chosen track's ``user`` labels and ``pred`` predictions (``{(view, frame): (xy,
    scores)}``, `_tables`) over every frame either holds: the predictions are ``member``'s, their scores clipped
    to [0, 1] (and the clipping noted); ``path`` names the input in the error for no instances at all."""
    frames = sorted({f for _, f in user} | {f for _, f in pred})
    row = {f: i for i, f in enumerate(frames)}
    T, K = len(frames), len(keypoints)

    def fill(points: dict, with_scores: bool) -> dict[str, ViewTable]:
        out = {}
        for view in views:
            xy = np.full((T, K, 2), np.nan)
            like = np.full((T, K), np.nan) if with_scores else None
            for (v, f), (p, s) in points.items():
                if v == view:
                    xy[row[f]] = p
                    if with_scores:
                        like[row[f]] = s if s is not None else 1.0
            out[view] = ViewTable(xy=xy, likelihood=like)
        return out

    session = Session(name=name, views=views, keypoints=keypoints, frames=frames)
    if user:
        session.labels = fill(user, with_scores=False)
    if pred:
        tables = fill(pred, with_scores=True)
        over = sum(int(np.sum(t.likelihood > 1.0)) for t in tables.values())
        under = sum(int(np.sum(t.likelihood < 0.0)) for t in tables.values())
        for table in tables.values():  # a confidence map's peak can pass 1 a little; likelihoods are in [0, 1]
            table.likelihood = np.clip(table.likelihood, 0.0, 1.0)
        if over or under:
            session.taken.append(f"point scores outside [0, 1] clipped to it: {over} above 1, {under} below 0")
        session.members = {member: tables}
    if not frames:
        raise ConvertInputError(f"{path}: no instances of the chosen individual in any frame of {views}")
    return session


def _keypoints(labels, path: Path) -> tuple[list[str], list[tuple[int, int]]]:
    if len(labels.skeletons) != 1:
        raise ConvertInputError(f"{path}: {len(labels.skeletons)} skeletons; one session has one skeleton")
    skeleton = labels.skeletons[0]
    return list(skeleton.node_names), [tuple(map(int, e)) for e in skeleton.edge_inds]


def read_sleap(
    path: Path,
    views: Sequence[str] | None = None,
    individual: str | None = None,
    calibration: Path | None = None,
) -> Session:
    """A SLEAP input: sleap-anipose's folder (`_read_camera_folders`) or one file. A file with a recording session
    has that session's cameras as its views and its camera group as the rig (``calibration=`` replaces it); one
    without is one view named by ``views=[<name>]`` or by its video's file name."""
    if path.is_dir():
        return _read_camera_folders(path, _camera_folders(path, views), individual, calibration)
    labels = load_labels(path)
    keypoints, edges = _keypoints(labels, path)
    track = _pick_track(labels, individual, path)
    sessions = list(getattr(labels, "sessions", []) or [])
    if len(sessions) > 1:
        raise ConvertInputError(f"{path}: {len(sessions)} recording sessions; convert one file per session")
    if sessions:
        recording = sessions[0]
        video_by_view = {}
        for video in labels.videos:
            camera = recording.get_camera(video)
            if camera is not None:
                video_by_view[id(video)] = camera.name
        order = [c.name for c in recording.camera_group.cameras if c.name in video_by_view.values()]
        rig = rig_from_session(recording, order)
    else:
        if len(labels.videos) != 1:
            raise ConvertInputError(
                f"{path}: {len(labels.videos)} videos and no recording session naming their cameras; "
                "give one file per camera in a folder (sleap-anipose's layout)"
            )
        view = views[0] if views else Path(str(labels.videos[0].filename).replace("\\", "/")).stem
        video_by_view, order, rig = {id(labels.videos[0]): view}, [view], None
    user, pred = _tables(labels, video_by_view, track, keypoints, path)
    session = _assemble(path.stem, order, keypoints, user, pred, member=path.stem, path=path)
    session.edges = edges
    session.rig = rig
    if calibration is not None:
        session.rig = rig_for_views(Path(calibration), order)
    for video in labels.videos:
        view = video_by_view.get(id(video))
        found = _video_file(str(video.filename), path.parent) if view else None
        if found is not None:
            session.videos[view] = found
    _describe(session, labels, track, user, pred, path)
    return session.select_views(list(views), path) if views and sessions else session


def _camera_folders(folder: Path, views: Sequence[str] | None) -> list[Path]:
    """The camera folders of sleap-anipose's layout: those named by ``views``, in that order, else every visible
    sub-folder, sorted."""
    cams = sorted(p for p in folder.iterdir() if p.is_dir() and not p.name.startswith("."))
    if views:
        missing = [v for v in views if not (folder / v).is_dir()]
        if missing:
            raise ConvertInputError(f"{folder}: no camera folder for views {missing}; it has {[c.name for c in cams]}")
        cams = [folder / v for v in views]
    return cams


def _read_camera_folders(folder: Path, cams: list[Path], individual: str | None, calibration: Path | None) -> Session:
    """sleap-anipose's layout: one sub-folder per camera (``cams``), each with one ``.slp`` or ``.analysis.h5`` of
    the same skeleton, and ``calibration.toml`` beside them (or ``calibration=``); a camera folder without a SLEAP
    file is left out."""
    user, pred, keypoints, edges, order = {}, {}, None, [], []
    member = None
    for cam in cams:
        files = sorted(p for p in cam.iterdir() if p.suffix.lower() in SLEAP_SUFFIXES and p.is_file())
        if not files:
            continue
        if len(files) > 1:
            raise ConvertInputError(f"{cam}: {len(files)} SLEAP files {[p.name for p in files]}; one per camera")
        labels = load_labels(files[0])
        kp, e = _keypoints(labels, files[0])
        if keypoints is None:
            keypoints, edges = kp, e
        elif kp != keypoints:
            raise ConvertInputError(f"{files[0]}: its skeleton's nodes {kp} differ from the other cameras' {keypoints}")
        track = _pick_track(labels, individual, files[0])
        if len(labels.videos) != 1:
            raise ConvertInputError(f"{files[0]}: {len(labels.videos)} videos; one camera folder holds one video")
        u, p = _tables(labels, {id(labels.videos[0]): cam.name}, track, keypoints, files[0])
        user.update(u)
        pred.update(p)
        member = member or files[0].name.split(".")[0]
        order.append(cam.name)
    if not order:
        raise ConvertInputError(f"{folder}: no camera folder holds a .slp or .analysis.h5 file")
    session = _assemble(folder.name, order, keypoints, user, pred, member=member, path=folder)
    session.edges = edges
    toml = calibration or (folder / "calibration.toml")
    if Path(toml).is_file():
        session.rig = rig_for_views(Path(toml), order)
    else:
        session.dropped.append(f"no calibration: {toml} not found")
    session.taken.append(f"{len(order)} camera folders {order}")
    return session


def _describe(session: Session, labels, track, user: dict, pred: dict, path: Path) -> None:
    tracks = [t.name for t in labels.tracks]
    session.taken.append(
        f"{len(session.views)} cameras, {len(session.frames)} frames, {len(session.keypoints)} keypoints; "
        f"individual {track!r}: {len(user)} labeled and {len(pred)} predicted (camera, frame) instances"
    )
    others = [t for t in tracks if t != track]
    if others:
        session.dropped.append(f"other individuals {others}")
    if not session.videos:
        session.dropped.append(f"videos: none found beside {path} by file name")


def write_smoothed_slp(
    out: Path,
    sources: dict[str, Path],
    keypoints: list[str],
    frames: list[str],
    xy: np.ndarray,
    score: np.ndarray,
    *,
    track_name: str | None,
) -> Path:
    """Write a smoother's output back as a SLEAP ``.slp``: one predicted instance per frame and view.

    Args:
        out: the file to write.
        sources: per view, the ``.slp`` its members came from (its video, and the camera group of a
            multi-camera file, are kept).
        keypoints: the keypoints of ``xy``, in its order (the source skeleton's node names).
        frames: frame numbers (the rows of ``xy``).
        xy: ``(T, V, K, 2)`` smoothed points; ``score``: ``(T, V, K)`` point scores.
        track_name: the track the instances get (the ``individual`` smoothed), or untracked.
    """
    loaded = {p: load_labels(p) for p in dict.fromkeys(sources.values())}
    first = loaded[next(iter(loaded))]
    skeleton = first.skeletons[0]
    if list(skeleton.node_names) != list(keypoints):
        order = [list(skeleton.node_names).index(k) for k in keypoints]
        inverse = np.argsort(order)
        xy, score = xy[..., inverse, :], score[..., inverse]
    track = sleap_io.Track(name=track_name) if track_name else None
    videos, sessions = {}, []
    for view, path in sources.items():
        labels = loaded[path]
        if getattr(labels, "sessions", None):
            recording = labels.sessions[0]
            if recording not in sessions:
                sessions.append(recording)
            videos[view] = next(
                v for v in labels.videos if (c := recording.get_camera(v)) is not None and c.name == view
            )
        else:
            videos[view] = labels.videos[0]
    frames_out = []
    for t, frame in enumerate(frames):
        for v, view in enumerate(sources):
            if not np.isfinite(xy[t, v]).any():
                continue
            inst = sleap_io.PredictedInstance.from_numpy(
                xy[t, v], skeleton=skeleton, point_scores=score[t, v], score=float(np.nanmean(score[t, v])), track=track
            )
            frames_out.append(sleap_io.LabeledFrame(video=videos[view], frame_idx=int(frame), instances=[inst]))
    labels = sleap_io.Labels(
        labeled_frames=frames_out,
        videos=list(dict.fromkeys(videos.values())),
        skeletons=[skeleton],
        tracks=[track] if track else [],
        sessions=sessions,
    )
    sleap_io.save_slp(labels, str(out), embed=False, verbose=False)
    return out
