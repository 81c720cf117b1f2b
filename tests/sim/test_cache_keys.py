"""The disk caches' keys hold the source digest: entries of other code are not served."""

from __future__ import annotations

import pytest

from fdi.robot import Robot
from fdi.sim.reference_cache import reference_key


def test_a_planned_reference_of_other_code_has_another_key(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    robot = Robot.load("arm2dof")
    parts = ("ellipse", 0.001, 4000)
    here = reference_key(robot, parts)
    assert here == reference_key(robot, parts)  # stable within a build
    monkeypatch.setattr("fdi.sim.reference_cache.source_digest", lambda: "0" * 12)
    assert reference_key(robot, parts) != here
