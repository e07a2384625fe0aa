"""Fixtures of the behaviors tests."""

from __future__ import annotations

import pytest

from behaviors.testing import ControllerRig


@pytest.fixture(scope="session")
def make_rig() -> type[ControllerRig]:
    """The kit's ControllerRig class (session scope, so hypothesis tests may build fresh rigs
    inside)."""
    return ControllerRig
