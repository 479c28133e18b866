"""Reading synchronized videos: the one frame iterator (OpenCV; numpy only, no torch, no JAX)."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from pathlib import Path

import cv2
import numpy as np

__all__ = ["iter_video_frames", "video_frame_hw"]


def video_frame_hw(paths: Sequence[str | Path]) -> list[tuple[int, int]]:
    """(height, width) of each video's frames.

    Raises:
        FileNotFoundError: a video that cannot be opened (named).
    """
    out = []
    for p in paths:
        cap = cv2.VideoCapture(str(p))
        try:
            if not cap.isOpened():
                raise FileNotFoundError(f"video {p}: cannot be opened")
            out.append((int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)), int(cap.get(cv2.CAP_PROP_FRAME_WIDTH))))
        finally:
            cap.release()
    return out


def iter_video_frames(
    paths: Sequence[str | Path],
    max_frames: int | None = None,
    crops: Sequence[tuple[int, int, int, int] | None] | None = None,
) -> Iterator[list[np.ndarray]]:
    """RGB frames of V synchronized videos, one list of V ``(H, W, 3)`` uint8 arrays per instant.

    Args:
        paths: one video per view (the same file may serve several views with ``crops``).
        max_frames: stop after this many instants (None: at the shortest video's end).
        crops: per view a ``(y0, y1, x0, x1)`` window of the frame (fused mirror videos), or None.

    Raises:
        FileNotFoundError: a video that cannot be opened (named).
    """
    crops = list(crops) if crops is not None else [None] * len(paths)
    captures = []
    try:
        for p in paths:
            cap = cv2.VideoCapture(str(p))
            if not cap.isOpened():
                raise FileNotFoundError(f"video {p}: cannot be opened")
            captures.append(cap)
        count = 0
        while max_frames is None or count < max_frames:
            reads = [c.read() for c in captures]
            if not all(ok for ok, _ in reads):
                return
            views = []
            for (_, frame), crop in zip(reads, crops):
                if crop is not None:
                    y0, y1, x0, x1 = crop
                    frame = frame[y0:y1, x0:x1]
                views.append(cv2.cvtColor(frame, cv2.COLOR_BGR2RGB))
            yield views
            count += 1
    finally:
        for c in captures:
            c.release()
