"""The synthetic multi-view renderer: the suite's embedded default datasets (issue 2, item 6).

Presets (``benchmark/conf/dataset/synth-*.yaml``) mirror the paper's setups: ``mouse`` (2 views, no
calibration), ``fly`` (6 calibrated views, mild distortion) and ``chickadee`` (6 calibrated views, strong
distortion, cropped labeled frames). Everything is a pure function of (config, seed).

- `make_dataset` renders a preset into the Lightning Pose multiview layout plus ground truth.
- `simulate` gives the same ground truth (3D, 2D, visibility) without images, fast.
"""

from benchmark.synthetic.presets import PRESETS, SynthConfig, parse_config
from benchmark.synthetic.simulate import Simulation, simulate
from benchmark.synthetic.writer import DatasetSummary, make_dataset, occluded_visible_elsewhere

__all__ = [
    "PRESETS",
    "DatasetSummary",
    "Simulation",
    "SynthConfig",
    "make_dataset",
    "occluded_visible_elsewhere",
    "parse_config",
    "simulate",
]
