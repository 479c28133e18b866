"""`bench convert` (issue 35): other tools' sessions into the suite's layout, checked against known rigs and
against the tools' own readers.

- DANNCE's ``label3d_dannce.mat`` (6 cameras with skew): triangulating the converted 2D labels through the
  converted calibration gives its 3D labels back, and projecting the 3D labels gives the 2D labels.
- SLEAP's minimal session (8 cameras, two mice): the converted labels and predictions equal sleap-io's reading
  point for point, and the rig of its ``calibration.toml`` equals the one embedded in the ``.slp``;
  `bench smooth` runs Anipose's fit and the nonlinear EKS on the converted predictions and on the ``.slp``
  files themselves.
- A DeepLabCut multi-animal CSV written here, end to end, and a malformed ``.slp``: one line, exit 2, nothing
  written.
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pandas as pd
import pytest
import scipy.io

from benchmark.commands.cli import main
from benchmark.convert import read_session
from benchmark.convert.sleap import rig_from_session
from benchmark.loaders.lp_csv import read_lp_csv
from benchmark.loaders.points3d import read_points3d
from methods.geometry import Camera, CameraRig, RigArrays, triangulate_dlt, triangulate_pairwise
from methods.geometry.calibration import read_calibration, write_calibration

SAMPLE = Path(__file__).resolve().parents[2] / "benchmark" / "sample_data"
DANNCE = SAMPLE / "dannce-markerless_mouse_1" / "label3d_dannce.mat"
SLEAP = SAMPLE / "sleap-minimal-session"
SLEAP_VIEWS = ["back", "backL", "mid", "midL", "side", "sideL", "top", "topL"]


def _one_line_error(argv: list[str], capsys) -> str:
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    return err


@pytest.fixture(scope="module")
def dannce(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("dannce") / "session"
    main(["convert", f"input={DANNCE}", f"out_dir={out}", "image_size=[1152,1024]"])
    return out


def test_dannce_converts_exactly_skew_included(dannce):
    rig = read_calibration(dannce / "calibration.toml")
    frames, keypoints, xyz, _ = read_points3d(dannce / "labels3d.csv")
    uv = np.stack([read_lp_csv(dannce / f"CollectedData_{v}.csv").xy for v in rig.names], axis=2)  # (T, K, V, 2)
    assert uv.shape == (81, 22, 6, 2) and xyz.shape == (81, 22, 3) and rig.names == [f"Camera{i}" for i in range(1, 7)]
    # the rig as MATLAB stores it: K transposed (skew kept), r transposed, principal point moved to OpenCV's origin
    mat = scipy.io.loadmat(str(DANNCE))
    raw = mat["params"][0, 0][0, 0]
    K = np.asarray(raw["K"], dtype=float)
    np.testing.assert_allclose(rig[0].matrix[0, 1], K[1, 0], rtol=0, atol=0)  # skew, about -5.8 px
    assert abs(rig[0].matrix[0, 1]) > 1.0
    np.testing.assert_allclose(rig[0].matrix[:2, 2], K[2, :2] - 1.0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(rig[0].rotation_matrix, np.asarray(raw["r"]).T, atol=1e-12)
    assert rig[0].size == (1152, 1024)
    ok = np.isfinite(xyz[..., 0])
    extent = np.linalg.norm(np.nanmax(xyz.reshape(-1, 3), 0) - np.nanmin(xyz.reshape(-1, 3), 0))
    # 3D labels -> 2D labels through the written rig: to 1e-6 px
    projected = rig.project(xyz)
    assert np.nanmax(np.abs(projected - uv)) < 1e-6
    assert np.array_equal(np.isfinite(uv[..., 0, 0]), ok)
    # 2D labels -> 3D labels: to 1e-6 of the rig's extent, by the all-view DLT and by the pairwise median
    cams = RigArrays.from_rig(rig)
    for method in (triangulate_dlt, triangulate_pairwise):
        back = np.asarray(method(uv, cams))
        assert np.nanmax(np.linalg.norm(back - xyz, axis=-1)[ok]) < 1e-6 * extent
    report = json.loads((dannce / "convert.json").read_text())
    assert [str(f) for f in report["frames"]] == frames and report["frames"] == sorted(report["frames"])
    assert any("sync" in line for line in report["dropped"])


def test_dannce_labels_are_matlab_ones_minus_one(dannce):
    mat = scipy.io.loadmat(str(DANNCE))
    raw = mat["labelData"][2, 0][0, 0]
    order = np.argsort(np.asarray(raw["data_frame"]).ravel(), kind="stable")
    want = np.asarray(raw["data_2d"], dtype=float).reshape(-1, 22, 2)[order] - 1.0
    got = read_lp_csv(dannce / "CollectedData_Camera3.csv").xy
    np.testing.assert_array_equal(got, want)


def _sleap_points(path: Path, track: str, predicted: bool) -> dict:
    """sleap-io's own reading: ``{(camera, frame): (K, 2)}`` of the track's user or predicted instances."""
    import sleap_io

    labels = sleap_io.load_slp(str(path), open_videos=False)
    session = labels.sessions[0]
    out = {}
    for lf in labels.labeled_frames:
        camera = session.get_camera(lf.video).name
        for inst in lf.instances:
            if isinstance(inst, sleap_io.PredictedInstance) == predicted and inst.track.name == track:
                out[(camera, lf.frame_idx)] = inst.numpy()
    return out


@pytest.fixture(scope="module")
def sleap_session(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("sleap") / "session"
    main(["convert", f"input={SLEAP / 'min_session_user_labeled.slp'}", f"out_dir={out}", "individual=track_1"])
    return out


def test_sleap_labels_and_predictions_equal_sleap_io_point_for_point(sleap_session):
    source = SLEAP / "min_session_user_labeled.slp"
    for predicted, name in (
        (False, "CollectedData_{view}.csv"),
        (True, "predictions/min_session_user_labeled_{view}.csv"),
    ):
        want = _sleap_points(source, "track_1", predicted)
        seen = 0
        for view in SLEAP_VIEWS:
            path = sleap_session / name.format(view=view)
            if not path.exists():
                assert not any(cam == view for cam, _ in want)
                continue
            table = read_lp_csv(path)
            for row, xy in zip(table.index, table.xy):
                frame = int(row.rsplit("img", 1)[-1].split(".")[0]) if "/" in row else int(row)
                if (view, frame) in want:
                    np.testing.assert_array_equal(xy, want[(view, frame)])
                    seen += 1
                else:
                    assert np.isnan(xy).all()
        assert seen == len(want) > 0
        if predicted:
            like = read_lp_csv(sleap_session / name.format(view="top")).likelihood
            assert np.nanmin(like) >= 0 and np.nanmax(like) <= 1


def test_sleap_rig_from_calibration_toml_equals_the_one_embedded_in_the_slp():
    import sleap_io

    labels = sleap_io.load_slp(str(SLEAP / "min_session.slp"), open_videos=False)
    embedded = rig_from_session(labels.sessions[0], SLEAP_VIEWS)
    from_toml = read_calibration(SLEAP / "calibration.toml").subset(SLEAP_VIEWS)
    assert from_toml.equals(embedded, atol=1e-9)
    converted = read_session(SLEAP / "min_session.slp", individual="track_0").rig
    assert converted.subset(SLEAP_VIEWS).equals(from_toml, atol=1e-9)


def test_a_calibration_without_a_views_camera_is_one_line(tmp_path, capsys):
    toml = SLEAP / "calibration.toml"
    err = _one_line_error(["convert", f"input={toml}", "views=[back,nope]", f"out_dir={tmp_path / 'o'}"], capsys)
    assert str(toml) in err and "['nope']" in err and not (tmp_path / "o").exists()


def test_several_tracks_without_individual_are_one_line(tmp_path, capsys):
    err = _one_line_error(["convert", f"input={SLEAP / 'min_session.slp'}", f"out_dir={tmp_path / 'o'}"], capsys)
    assert "min_session.slp" in err and "individual=" in err
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("method", ["anipose", "eks_nonlinear"])
def test_bench_smooth_runs_on_the_sleap_sessions_predictions(tmp_path, capsys, method):
    sleap_session = tmp_path / "session"  # track_0: the mouse every camera sees
    main(
        ["convert", f"input={SLEAP / 'min_session_user_labeled.slp'}", f"out_dir={sleap_session}", "individual=track_0"]
    )
    views = f"views=[{','.join(SLEAP_VIEWS)}]"
    calib = f"calibration={sleap_session / 'calibration.toml'}"
    out = tmp_path / "converted"
    main(
        [
            "smooth",
            f"input_dir={sleap_session / 'predictions'}",
            views,
            f"postprocess={method}",
            calib,
            f"out_dir={out}",
        ]
    )
    frames, keypoints, xyz, _ = read_points3d(out / "3d.csv")
    assert len(frames) == 3 and len(keypoints) == 15
    assert np.isfinite(xyz).mean() > 0.7  # TailTip and Tail_2 are never predicted
    assert "median reprojection error" in capsys.readouterr().out
    # the .slp files straight in (two members: the same predictions twice), the track matched by name
    direct = tmp_path / "slp-in"
    direct.mkdir()
    for m in ("m0", "m1"):
        (direct / f"{m}.slp").write_bytes((SLEAP / "min_session_user_labeled.slp").read_bytes())
    out2 = tmp_path / "direct"
    main(
        [
            "smooth",
            f"input_dir={direct}",
            views,
            f"postprocess={method}",
            calib,
            f"out_dir={out2}",
            "individual=track_0",
        ]
    )
    _, _, xyz2, _ = read_points3d(out2 / "3d.csv")
    assert np.nanmax(np.abs(xyz2 - xyz)) < 1e-6 * np.nanmax(np.abs(xyz))  # identical members: the same ensemble
    err = _one_line_error(
        [
            "smooth",
            f"input_dir={direct}",
            views,
            f"postprocess={method}",
            calib,
            f"out_dir={tmp_path / 'x'}",
            "individual=track_9",
        ],
        capsys,
    )
    assert "m0.slp" in err and "track_9" in err and not (tmp_path / "x").exists()
    if method == "anipose":  # the smoothed points written back through sleap-io, point for point
        import sleap_io

        out3 = tmp_path / "slp-out"
        main(
            [
                "smooth",
                f"input_dir={direct}",
                views,
                "postprocess=anipose",
                calib,
                f"out_dir={out3}",
                "individual=track_0",
                "slp_out=true",
            ]
        )
        back = sleap_io.load_slp(str(out3 / "smoothed.slp"), open_videos=False)
        assert [t.name for t in back.tracks] == ["track_0"] and len(back.sessions) == 1
        for lf in back.labeled_frames:
            view = back.sessions[0].get_camera(lf.video).name
            table = read_lp_csv(out3 / f"{view}.csv")
            row = table.index.index(str(lf.frame_idx))
            np.testing.assert_allclose(lf.instances[0].numpy(), table.xy[row], rtol=1e-6)
        assert len(back.labeled_frames) == 24
        err = _one_line_error(
            [
                "smooth",
                f"input_dir={sleap_session / 'predictions'}",
                views,
                "postprocess=anipose",
                calib,
                f"out_dir={tmp_path / 'y'}",
                "slp_out=true",
            ],
            capsys,
        )
        assert "slp_out=true" in err


def _write_dlc_multi(path: Path, frames, individuals, bodyparts, xy: dict, like: dict) -> None:
    columns = pd.MultiIndex.from_tuples(
        [("dlc", a, b, c) for a in individuals for b in bodyparts for c in ("x", "y", "likelihood")],
        names=["scorer", "individuals", "bodyparts", "coords"],
    )
    data = np.concatenate(
        [
            np.stack([xy[a][:, k, 0], xy[a][:, k, 1], like[a][:, k]], -1)
            for a in individuals
            for k in range(len(bodyparts))
        ],
        axis=1,
    )
    pd.DataFrame(data, index=frames, columns=columns).to_csv(path)


def _ring(n: int) -> CameraRig:
    cams = []
    for i in range(n):
        angle = 2 * np.pi * i / n
        R = np.array([[np.cos(angle), 0, -np.sin(angle)], [0, 1, 0], [np.sin(angle), 0, np.cos(angle)]])
        cams.append(
            Camera(
                f"cam{i}",
                (640, 480),
                [[800, 0, 320], [0, 800, 240], [0, 0, 1]],
                [-0.05, 0.01, 0, 0, 0],
                cv2.Rodrigues(R)[0].ravel(),
                [0, 0, 500],
            )
        )
    return CameraRig(tuple(cams))


def test_a_deeplabcut_multi_animal_csv_end_to_end(tmp_path, capsys):
    rig = _ring(3)
    rng = np.random.default_rng(3)
    T, bodyparts = 40, ["snout", "ear", "tail"]
    truth = {a: 20 * rng.normal(size=(1, 3, 3)) + np.cumsum(rng.normal(size=(T, 1, 3)), 0) for a in ("m1", "m2")}
    folder = tmp_path / "dlc"
    folder.mkdir()
    frames = np.arange(100, 100 + T)
    for v, cam in enumerate(rig.names):
        xy = {a: rig.project(p)[:, :, v] for a, p in truth.items()}
        like = {a: rng.uniform(0.5, 1.0, size=(T, 3)) for a in truth}
        xy["m2"][5, 1] = np.nan  # one missing point
        _write_dlc_multi(folder / f"sess1-{cam}DLC_resnet50.csv", frames, ["m1", "m2"], bodyparts, xy, like)
    out = tmp_path / "out"
    main(["convert", f"input={folder}", f"out_dir={out}", f"views=[{','.join(rig.names)}]", "individual=m2"])
    assert "other individuals ['m1']" in capsys.readouterr().out
    table = read_lp_csv(out / "predictions" / "sess1_DLC_resnet50_cam1.csv")
    assert table.index == [str(f) for f in frames] and table.keypoints == bodyparts
    want = rig.project(truth["m2"])[:, :, 1]
    want[5, 1] = np.nan
    np.testing.assert_allclose(table.xy, want, atol=1e-9)
    write_calibration(rig, tmp_path / "calibration.toml")
    main(
        [
            "smooth",
            f"input_dir={out / 'predictions'}",
            f"views=[{','.join(rig.names)}]",
            "postprocess=triangulate",
            f"calibration={tmp_path / 'calibration.toml'}",
            f"out_dir={tmp_path / 'smooth'}",
        ]
    )
    _, _, xyz, _ = read_points3d(tmp_path / "smooth" / "3d.csv")
    assert np.nanmax(np.linalg.norm(xyz - truth["m2"], axis=-1)) < 1e-6
    # without individual= the two animals are refused in one line naming the file
    err = _one_line_error(
        ["convert", f"input={folder}", f"out_dir={tmp_path / 'o2'}", f"views=[{','.join(rig.names)}]"], capsys
    )
    assert "DLC_resnet50.csv" in err and "individual=" in err


def test_a_single_animal_deeplabcut_h5_is_one_camera(tmp_path):
    rng = np.random.default_rng(4)
    columns = pd.MultiIndex.from_product(
        [["dlc"], ["nose", "tail"], ["x", "y", "likelihood"]], names=["scorer", "bodyparts", "coords"]
    )
    values = rng.uniform(0, 1, size=(7, 6)) * [640, 480, 1, 640, 480, 1]
    path = tmp_path / "vid-topDLC_resnet50_shuffle1.h5"
    pd.DataFrame(values, index=np.arange(7), columns=columns).to_hdf(path, key="df_with_missing")
    session = read_session(path, views=["top"])
    assert list(session.members) == ["vid_DLC_resnet50_shuffle1"]  # the view token taken out of the name
    table = session.members["vid_DLC_resnet50_shuffle1"]["top"]
    np.testing.assert_array_equal(table.xy, values.reshape(7, 2, 3)[..., :2])
    np.testing.assert_array_equal(table.likelihood, values.reshape(7, 2, 3)[..., 2])
    assert session.frames == list(range(7)) and session.keypoints == ["nose", "tail"]


def test_a_malformed_slp_is_one_line_and_writes_nothing(tmp_path, capsys):
    bad = tmp_path / "broken.slp"
    bad.write_bytes(b"\x89HDF\r\n not really" * 10)
    out = tmp_path / "out"
    err = _one_line_error(["convert", f"input={bad}", f"out_dir={out}"], capsys)
    assert str(bad) in err and "SLEAP" in err
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["broken.slp"]


def test_bench_convert_names_its_formats(capsys):
    main(["convert", "--help"])
    text = capsys.readouterr().out
    for fmt in ("slp", "sleap_h5", "dlc", "dannce", "anipose"):
        assert f"``{fmt}``" in text


def test_a_sleap_anipose_folder_is_the_same_session_as_the_multi_camera_file(tmp_path):
    """sleap-anipose's layout (``<camera>/<name>.slp`` or ``.analysis.h5`` beside ``calibration.toml``), made here
    from the shipped multi-camera file one camera at a time through sleap-io, converts to the same points."""
    import shutil

    import sleap_io

    source = SLEAP / "min_session.slp"
    whole = read_session(source, individual="track_0")
    labels = sleap_io.load_slp(str(source), open_videos=False)
    recording = labels.sessions[0]
    for kind in ("slp", "analysis.h5"):
        folder = tmp_path / kind
        for video in labels.videos:
            camera = recording.get_camera(video).name
            frames = [lf for lf in labels.labeled_frames if lf.video is video]
            one = sleap_io.Labels(
                labeled_frames=frames, videos=[video], skeletons=labels.skeletons, tracks=labels.tracks
            )
            (folder / camera).mkdir(parents=True)
            if kind == "slp":
                sleap_io.save_slp(one, str(folder / camera / "take1.slp"), embed=False, verbose=False)
            else:
                sleap_io.save_analysis_h5(one, str(folder / camera / "take1.analysis.h5"))
        shutil.copy(SLEAP / "calibration.toml", folder / "calibration.toml")
        session = read_session(folder, individual="track_0")
        assert sorted(session.views) == sorted(whole.views) and session.keypoints == whole.keypoints
        assert session.rig is not None and session.rig.equals(whole.rig.subset(session.views), atol=1e-9)
        got, want = next(iter(session.members.values())), next(iter(whole.members.values()))
        for view in whole.views:
            np.testing.assert_allclose(got[view].xy, want[view].xy, rtol=0, atol=1e-4)  # analysis h5 stores float32
            np.testing.assert_allclose(got[view].likelihood, want[view].likelihood, rtol=0, atol=1e-6)


def test_deeplabcut_labels_with_three_index_columns(tmp_path):
    """DeepLabCut's own label files name a row by three columns (labeled-data, video, image): the frame number is
    the image name's, and a file without likelihood columns is labels."""
    text = (
        "scorer,,,me,me,me,me\n"
        "bodyparts,,,nose,nose,tail,tail\n"
        "coords,,,x,y,x,y\n"
        "labeled-data,vid1-camA,img0007.png,10.5,20.25,,\n"
        "labeled-data,vid1-camA,img0003.png,1.0,2.0,3.0,4.0\n"
    )
    (tmp_path / "CollectedData_me-camA.csv").write_text(text)
    session = read_session(tmp_path / "CollectedData_me-camA.csv", views=["camA"])
    assert session.frames == [3, 7] and not session.members
    np.testing.assert_array_equal(
        session.labels["camA"].xy, [[[1.0, 2.0], [3.0, 4.0]], [[10.5, 20.25], [np.nan, np.nan]]]
    )
