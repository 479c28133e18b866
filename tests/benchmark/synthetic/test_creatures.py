"""The generic pretraining corpus (`benchmark.synthetic.animals.creature`): a new creature every session,
a new rig every dataset seed, every keypoint slot on the body and in view, and motion worth learning."""

from __future__ import annotations

import numpy as np

from benchmark.network_run.pretrain import target_animal
from benchmark.synthetic import simulate
from tests.benchmark.synthetic.test_presets_v2 import mean_pose_share
from tests.helpers.synth_configs import load_config


def _legs(points3d: np.ndarray, names: list[str]) -> int:
    """Limb slots whose tip touches the ground (a foot: z near 2 mm at some frame); appendages never do."""
    tips = [k for k, n in enumerate(names) if n.endswith("_tip") and n.startswith("limb")]
    return int(sum(points3d[:, k, 2].min() < 3.0 for k in tips))


def test_every_session_draws_another_creature_with_two_to_six_legs():
    cfg = load_config("synth-creatures", tiny=False)
    sims = [simulate(cfg, 1000, 200, session=f"train{i}") for i in range(12)]
    names = sims[0].keypoint_names
    assert len(names) == 18 and len(set(names)) == 18
    legs = [_legs(s.points3d, names) for s in sims]
    assert set(legs) <= {2, 4, 6} and len(set(legs)) >= 2, legs
    front, back = names.index("body_front"), names.index("body_back")
    bodies = [np.linalg.norm(s.points3d[0, front] - s.points3d[0, back]) for s in sims]
    assert np.ptp(bodies) > 0.3 * np.mean(bodies), bodies  # body lengths of 30-90 mm
    for s in sims:
        assert np.isfinite(s.points3d).all()  # every slot is on the body in every frame
        assert s.in_frame.mean() > 0.95  # and the cameras see it


def test_each_dataset_seed_is_another_rig_and_the_pose_moves():
    cfg = load_config("synth-creatures", tiny=False)
    a, b = simulate(cfg, 1000, 10, session="train0"), simulate(cfg, 1001, 10, session="train0")
    centres = [np.stack([c.center for c in sim.rig]) for sim in (a, b)]
    assert np.linalg.norm(centres[0] - centres[1], axis=1).min() > 50.0  # mm: every camera moved
    assert mean_pose_share(cfg) >= 0.10  # the average pose is a poor guess (as for the benchmark presets)
    assert target_animal(cfg) == "creature" and target_animal(load_config("synth-fly", tiny=False)) == "fly"
