"""The labeled instants of a synthetic dataset and their images, shared by `writer` and `full_frames`.

A labeled split (``train`` pool or ``test``) deals its ``n_total`` frames over ``n_sessions`` sessions
(`split_counts`); session ``<kind><s>`` is simulated for ``session_frames`` frames and labeled at
`stratified_frames` of them. Both the dataset writer (crops or full frames) and the detector's full-frame
renderer iterate `labeled_sessions`, so they see the very same instants, and render them with one
`RigRenderer`. Everything is a pure function of (config, seed): each draw comes from its own named stream
(`presets.rng_for`).
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import NamedTuple

import cv2
import numpy as np
from jaxtyping import Bool, Float, Int, UInt8

from benchmark.loaders.layout import image_path
from benchmark.loaders.lp_csv import LabelTable
from benchmark.synthetic.imaging import ViewRenderer, to_uint8
from benchmark.synthetic.presets import SynthConfig, keypoint_names, preset_module, rng_for
from benchmark.synthetic.primitives import Scene, take_frames
from benchmark.synthetic.render import Lighting, take_lighting
from benchmark.synthetic.simulate import make_rig, session_lighting, session_scene

__all__ = [
    "SCORER",
    "split_counts",
    "stratified_frames",
    "LabeledSession",
    "labeled_sessions",
    "RigRenderer",
    "write_images",
    "label_tables",
]

SCORER = "synthetic"  # the label CSVs' scorer
RENDER_BATCH = 2  # frames rendered at once (bounds the ray-casting memory)


def split_counts(total: int, parts: int) -> list[int]:
    """``total`` frames dealt over ``parts`` sessions as evenly as possible (the first ones get one more)."""
    return [total // parts + (i < total % parts) for i in range(parts)]


def stratified_frames(rng: np.random.Generator, n_frames: int, k: int) -> Int[np.ndarray, " k"]:
    """k distinct sorted frames spread over the session: one uniformly drawn inside each of k integer bins."""
    edges = np.round(np.linspace(0, n_frames, k + 1)).astype(int)
    return edges[:-1] + rng.integers(0, np.maximum(np.diff(edges), 1))


class LabeledSession(NamedTuple):
    """One session of a labeled split, restricted to its labeled frames."""

    name: str  # train0, test1, ...
    frames: Int[np.ndarray, " n"]  # frame numbers within the simulated session
    scene: Scene  # n frames
    lighting: Lighting  # n frames


def labeled_sessions(cfg: SynthConfig, seed: int, kind: str, n_sessions: int, n_total: int) -> Iterator[LabeledSession]:
    """The sessions ``<kind>0, <kind>1, ...`` of a labeled split (sessions dealt no frame are skipped)."""
    for s, count in enumerate(split_counts(n_total, n_sessions)):
        if count == 0:
            continue
        session = f"{kind}{s}"
        frames = stratified_frames(rng_for(seed, cfg, "frames", session), cfg.session_frames, count)
        scene = take_frames(session_scene(cfg, seed, session, cfg.session_frames), frames)
        lighting = take_lighting(session_lighting(cfg, seed, session, cfg.session_frames), frames)
        yield LabeledSession(session, frames, scene, lighting)


class RigRenderer:
    """A synthetic dataset's cameras (`simulate.make_rig`) and one `ViewRenderer` per camera.

    Attributes:
        cfg: the config.
        rig: the V cameras.
        views: their renderers (the preset's backdrop seen through each).
        keypoints: the K keypoint names.
    """

    def __init__(self, cfg: SynthConfig, seed: int):
        self.cfg = cfg
        self.rig = make_rig(cfg, seed)
        backdrop = preset_module(cfg).make_backdrop(cfg, rng_for(seed, cfg, "backdrop"))
        self.views = [ViewRenderer(cam, backdrop, cfg.supersample, with_lookup=cfg.cropped) for cam in self.rig]
        self.keypoints = keypoint_names(cfg)

    def render(
        self,
        scene: Scene,
        lighting: Lighting,
        view: int,
        boxes: Float[np.ndarray, "frames 4"] | None,
        noise: np.random.Generator,
    ) -> UInt8[np.ndarray, "frames H W 3"]:
        """RGB images of every frame of ``scene`` in one view: full frames, or crops at ``boxes`` (``x, y, h, w``)
        of the config's ``image_size``; sensor noise drawn from ``noise``, in frame order."""
        renderer, out = self.views[view], []
        for start in range(0, scene.keypoints.shape[0], RENDER_BATCH):
            sl = slice(start, start + RENDER_BATCH)
            part, light = take_frames(scene, sl), take_lighting(lighting, sl)
            if boxes is None:
                images = renderer.full(part, light)
            else:
                images = renderer.crops(part, light, boxes[sl], self.cfg.image_size)
            out.append(to_uint8(images, self.cfg.noise_std, noise))
        return np.concatenate(out, axis=0)


def write_images(
    root: Path, session: str, view: str, frames: Int[np.ndarray, " n"], images: UInt8[np.ndarray, "n H W 3"]
) -> list[str]:
    """Write RGB ``images`` as ``root/labeled-data/<session>_<view>/img%06d.png``; returns the label-CSV index."""
    folder = Path(root) / "labeled-data" / f"{session}_{view}"
    folder.mkdir(parents=True, exist_ok=True)
    index = []
    for frame, image in zip(frames, images):
        name = f"img{frame:06d}.png"
        if not cv2.imwrite(str(folder / name), image[..., ::-1]):
            raise OSError(f"{folder / name}: could not write the image")
        index.append(image_path(session, view, name))
    return index


def label_tables(
    views: list[str] | tuple[str, ...],
    index: dict[str, list[str]],
    keypoints: list[str],
    xy: Float[np.ndarray, "n views keypoints 2"],
    visible: Bool[np.ndarray, "n views keypoints"],
) -> list[LabelTable]:
    """The label table of every view: ``index[view]`` rows, true 2D ``xy`` (NaN out of frame), ``visible``."""
    return [
        LabelTable(index=index[view], keypoints=keypoints, xy=xy[:, v], visible=visible[:, v], scorer=SCORER)
        for v, view in enumerate(views)
    ]
