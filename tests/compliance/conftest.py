"""Fixtures of the FMI compliance suite: ONE suite, parametrized over the four FMUs."""

import pytest

from fmi_harness import MODELS


@pytest.fixture(params=MODELS)
def model(request, fmu_models):
    """Each of the four FMUs (extracted once per session)."""
    return fmu_models[request.param]
