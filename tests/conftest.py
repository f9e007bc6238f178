"""Fixtures shared by the task and stack tests."""

import pytest

from wbc_twmm import load_robot
from wbc_twmm.tasks import load_panda


@pytest.fixture(scope="module")
def robot():
    """The two-wheel robot (Table VII)."""
    return load_robot()


@pytest.fixture(scope="module")
def panda():
    """The Panda of example-robot-data."""
    return load_panda()
