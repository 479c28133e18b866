"""Synthetic ensembles with known ground truth for the post-processor tests: the package's generator
(`benchmark.synthetic.ensembles`), re-exported where the tests have always found it."""

from benchmark.synthetic.ensembles import (  # noqa: F401
    CASES,
    REPO_ROOT,
    Ensemble,
    Truth,
    coverage,
    make_ensemble,
    network_like_case,
    occlusion_episodes,
    pixel_error,
    ring_rig,
    simulated_truth,
    smooth_trajectories,
)
