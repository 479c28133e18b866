"""The one video frame iterator (`methods.video`): synchronized views, crops, stopping rules, errors."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from methods.video import iter_video_frames, video_frame_hw


def _write(path, frames):
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 30, (frames.shape[2], frames.shape[1]))
    for f in frames:
        writer.write(cv2.cvtColor(f, cv2.COLOR_RGB2BGR))
    writer.release()


@pytest.fixture
def videos(tmp_path):
    rng = np.random.default_rng(0)
    a = np.zeros((5, 24, 32, 3), np.uint8)
    for t in range(5):  # a bright block that moves, red in view a
        a[t, 4:12, 2 + 4 * t : 10 + 4 * t, 0] = 250
    b = rng.integers(0, 255, (3, 24, 32, 3), dtype=np.uint8)
    _write(tmp_path / "a.avi", a)
    _write(tmp_path / "b.avi", b)
    return tmp_path, a


def test_frames_are_rgb_synchronized_and_stop_at_the_shortest(videos):
    root, a = videos
    frames = list(iter_video_frames([root / "a.avi", root / "b.avi"]))
    assert len(frames) == 3 and all(len(f) == 2 for f in frames)
    for t, (fa, _) in enumerate(frames):
        assert fa.shape == (24, 32, 3) and fa.dtype == np.uint8
        assert np.abs(fa.astype(int) - a[t]).mean() < 6  # MJPG is lossy; RGB order (red stays in channel 0)
        assert fa[8, 6 + 4 * t, 0] > 200 and fa[8, 6 + 4 * t, 2] < 60
    assert len(list(iter_video_frames([root / "a.avi"], max_frames=2))) == 2
    assert video_frame_hw([root / "a.avi", root / "b.avi"]) == [(24, 32), (24, 32)]


def test_crops_cut_each_view_from_the_same_file(videos):
    root, _ = videos
    full = list(iter_video_frames([root / "a.avi"]))
    cut = list(iter_video_frames([root / "a.avi", root / "a.avi"], crops=[(0, 12, 0, 32), (12, 24, 5, 20)]))
    for (f,), (top, bot) in zip(full, cut):
        np.testing.assert_array_equal(top, f[:12])
        np.testing.assert_array_equal(bot, f[12:, 5:20])


def test_a_missing_video_is_named(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope.avi"):
        next(iter_video_frames([tmp_path / "nope.avi"]))
    with pytest.raises(FileNotFoundError, match="nope.avi"):
        video_frame_hw([tmp_path / "nope.avi"])
