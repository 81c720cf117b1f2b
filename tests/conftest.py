"""Fixtures shared by the whole suite: robots loaded once, a run builder, and a calibration
cache that lives in a temporary folder of the session (never the user's cache)."""

from __future__ import annotations

import os
from collections.abc import Iterator

import pytest
from factories import load_robot, make_run

from fdi.robot import Robot


@pytest.fixture(autouse=True, scope="session")
def _calibration_cache(tmp_path_factory: pytest.TempPathFactory) -> Iterator[None]:
    """Point ``FDI_CACHE_DIR`` at a session folder.

    Under pytest-xdist the workers of one session share it (the temporary folder all their
    own ones sit in): a fit one worker made is read by the others, and fits are written
    atomically (:class:`fdi.sim.fit.FitCache`).
    """
    old = os.environ.get("FDI_CACHE_DIR")
    if os.environ.get("PYTEST_XDIST_WORKER"):
        folder = tmp_path_factory.getbasetemp().parent / "fdi-cache"
        folder.mkdir(exist_ok=True)
    else:
        folder = tmp_path_factory.mktemp("fdi-cache")
    os.environ["FDI_CACHE_DIR"] = str(folder)
    yield
    if old is None:
        os.environ.pop("FDI_CACHE_DIR", None)
    else:
        os.environ["FDI_CACHE_DIR"] = old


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
