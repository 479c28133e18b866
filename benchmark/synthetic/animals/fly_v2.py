"""Fly preset, version 2: the fly of version 1 (`benchmark.synthetic.animals.fly`) with legs that sweep the
arcs a walking Drosophila's legs sweep, filling most of the frame.

What changed from version 1, and why (issue 12): in version 1 the legs moved about 0.35 mm along x and the
cameras framed a 3.9 mm field, so predicting the average pose scored 2.5% of the image side and no network
had to look at the image. Here each foot swings on an arc about its coxa (half-arcs of 65° front, 55° middle, 50° hind,
reach changing through the step; feet lift 0.7 mm), a stopped fly keeps its legs mid-step, front-leg
grooming rubs 2.5x wider, the fly walks 85% of the time and the cameras frame 2.9 mm. The knees keep
their side of the leg from frame to frame (`two_link_ik`'s ``memory``): with the wider sweeps, the femur-tibia
line passes through version 1's bend direction, where the knee would flip within a frame.
"""

from __future__ import annotations

import numpy as np

from benchmark.synthetic.animals import fly
from benchmark.synthetic.animals.fly import BACKGROUND, KEYPOINTS, LIGHTING, VIEWS, make_backdrop
from benchmark.synthetic.presets import SynthConfig
from benchmark.synthetic.primitives import Scene

__all__ = ["VERSION", "KEYPOINTS", "VIEWS", "LIGHTING", "BACKGROUND", "make_rig", "make_backdrop", "make_scene"]

VERSION = 2
RIG_DEFAULTS = {**fly.RIG_DEFAULTS, "extent": 2.9}
MOTION_DEFAULTS = {
    **fly.MOTION_DEFAULTS,
    "sweep_deg": [65.0, 55.0, 50.0],  # half the arc each foot sweeps about its coxa (legs 1, 2, 3)
    "lift": 0.7,
    "groom_amp": 2.5,
    "p_walk": 0.85,
}


def make_rig(cfg: SynthConfig, rng: np.random.Generator) -> list:
    """Version 1's ring of cameras, zoomed in (``rig.extent`` 2.9 mm across the shorter image side)."""
    return fly.make_rig(cfg, rng, RIG_DEFAULTS)


def make_scene(cfg: SynthConfig, rng: np.random.Generator, n_frames: int) -> Scene:
    """Primitives and keypoints of one session of ``n_frames`` frames."""
    return fly.build_scene(cfg, rng, n_frames, MOTION_DEFAULTS, arcs=True)
