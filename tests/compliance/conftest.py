"""Fixtures of the FMI compliance suite: ONE suite, parametrized over the project's seven FMUs."""

import pytest

from fmi_harness import MODELS


@pytest.fixture(params=MODELS)
def model(request, fmu_models):
    """Each of the FMUs (extracted once per session)."""
    return fmu_models[request.param]
