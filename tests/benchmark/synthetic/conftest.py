"""Fixtures of the synthetic-dataset tests: one test per preset."""

import pytest

from tests.helpers.synth_configs import PRESET_NAMES


@pytest.fixture(params=PRESET_NAMES)
def preset_name(request) -> str:
    return request.param
