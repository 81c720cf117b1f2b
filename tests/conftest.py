"""Fixtures shared by the whole suite: robots loaded once, and a run builder."""

from __future__ import annotations

import pytest
from factories import load_robot, make_run

from fdi.robot import Robot


@pytest.fixture(scope="session")
def arm2dof() -> Robot:
    """The seed's 2-DOF arm (``urdf/arm2dof.urdf``)."""
    return load_robot("arm2dof")


@pytest.fixture(scope="session")
def ur5() -> Robot:
    """The example-robot-data UR5."""
    return load_robot("ur5")


@pytest.fixture(name="make_run")
def make_run_fixture():  # noqa: ANN201
    """:func:`factories.make_run`, the builder of hand-made runs."""
    return make_run
