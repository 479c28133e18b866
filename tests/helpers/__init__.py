"""Shared test helpers, imported as ``tests.helpers.<module>`` (the repository root is on the test
path through pyproject's ``[tool.pytest.ini_options] pythonpath``).

* :mod:`tests.helpers.rigs`: known camera rigs (ring of cameras looking at the origin) and points.
* :mod:`tests.helpers.netdata`: tiny multi-view samples with a colored disk at every keypoint.
* :mod:`tests.helpers.synthetic_ensembles`: ensembles with known ground truth for the post-processors.
* :mod:`tests.helpers.synth_configs`: the synth-* dataset configs, shrunk for fast tests.
"""
