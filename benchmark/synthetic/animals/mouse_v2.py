"""Mouse preset, version 2: the treadmill mouse of version 1 (`benchmark.synthetic.animals.mouse`) that
also walks along the belt and turns its body.

What changed from version 1, and why (issue 12): in version 1 the head stayed at one place and the body
swayed by about 2 mm, so predicting the average pose scored 6% of the image's short side. Here the whole
mouse drifts along the treadmill (std 14 mm) and sideways (std 3 mm) and turns about the vertical
(tanh-limited, up to 20°), slowly (a 1.2 s timescale), while the rim and the obstacle stay put. The
rim stands 2 mm higher (its top at 5 mm), so stance paws still hide behind it from the side camera often
enough for the occlusion rule (21-24% of keypoint-views occluded in one view and visible in the other,
over seeds 0-2; the side camera's 2° jitter alone moved it between 7% and 20% with the version-1 rim).
"""

from __future__ import annotations

import numpy as np

from benchmark.synthetic.animals import mouse
from benchmark.synthetic.animals.mouse import BACKGROUND, KEYPOINTS, LIGHTING, VIEWS, make_backdrop, make_rig
from benchmark.synthetic.presets import SynthConfig
from benchmark.synthetic.primitives import Scene

__all__ = ["VERSION", "KEYPOINTS", "VIEWS", "LIGHTING", "BACKGROUND", "make_rig", "make_backdrop", "make_scene"]

VERSION = 2
MOTION_DEFAULTS = {**mouse.MOTION_DEFAULTS, "roam_mm": 14.0, "roam_side_mm": 3.0, "turn_deg": 20.0, "rim_top": 5.0}


def make_scene(cfg: SynthConfig, rng: np.random.Generator, n_frames: int) -> Scene:
    """Primitives and keypoints of one session of ``n_frames`` frames."""
    return mouse.build_scene(cfg, rng, n_frames, MOTION_DEFAULTS, roam=True)
